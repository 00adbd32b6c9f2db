"""Training the Contact Perception Module: both LSTMs on windows of descriptors.

    result = train_cpm(X_train, l_train, type_train, X_val, l_val, type_val, TrainingConfig())
    save_cpm(result.model, "models/lidar")          # drake_push.perception.checkpoint

Inputs are the arrays of `drake_push.perception.dataset` (X (N, 20, S) float32 m, l (N,) m,
type (N,) int). As in the paper (docs/paper.md §3): inputs and l are min-max scaled with scalers
fitted on the training split, Adam with lr 1e-3, 200 epochs of shuffled mini-batches, MSE on the
scaled l for the CLE and cross-entropy for the CTE, and each network keeps the weights of its
epoch with the lowest validation loss.

The CLE is fitted on the windows *with* contact only (`cle_windows="contact"`, the default;
inferred, the paper is silent): without contact l = 0 is a convention, not a location, and the
CPM outputs l = 0 whenever the CTE says "none", so the CLE never has to predict it. Use
`cle_windows="all"` to fit it on every window.

`TrainingConfig.uncertainty` adds σ_l (`drake_push.perception.uncertainty`: a deep ensemble of
CLEs or a heteroscedastic CLE); the model's validation metrics then hold its calibration
(`metrics["calibration"]`, `drake_push.perception.calibration`).

Runs are bit-for-bit reproducible for a seed and a thread count: each network is initialised
after `torch.manual_seed(seed)`, batches are shuffled by `numpy.random.default_rng(seed)`, and
`torch.use_deterministic_algorithms(True)` is on while training (all restored afterwards).
The loop and its settings are `drake_push.perception.fitting` (re-exported here).
"""

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_push.perception.background_fit import BackgroundFit
from drake_push.perception.calibration import calibration_report, evaluate_calibration
from drake_push.perception.checkpoint import save_cpm, sha256_file
from drake_push.perception.dataset import load_dataset, parse_series_key, series_key
from drake_push.perception.fitting import (  # noqa: F401  (CLE_WINDOWS, fit_network re-exported)
    CLE_WINDOWS,
    NetworkHistory,
    TrainingConfig,
    enter_torch,
    exit_torch,
    fit_network,
    history_from_dict,
    per_network_config,
)
from drake_push.perception.models import (
    CLASS_NAMES,
    ContactTypeEstimator,
    CpmModel,
    DescriptorSpec,
    MinMaxScaler,
    predict_with_uncertainty,
    scale_windows,
)
from drake_push.perception.uncertainty import model_is_gaussian, train_cle

import torch  # noqa: E402  (after pydrake, which drake_push.perception.models imports)
from torch import nn  # noqa: E402
from drake_push.perception.cpm_metrics import (
    check_split,
    cle_errors_by_flicker,
    cle_errors_by_group,
    cle_mask,
    evaluate_cpm,
    plot_training_curves,
)
from drake_push.sensing.descriptor import DescriptorConfig

SUMMARY_METRICS = ("cle_rmse_m", "cte_accuracy", "presence_accuracy", "windows")
"""The validation metrics reported per descriptor in `metrics["by_descriptor"]`."""



@dataclass
class TrainingResult:
    """A trained model, both networks' loss histories, the validation metrics, the run time."""

    model: CpmModel
    cle_history: NetworkHistory
    cte_history: NetworkHistory
    metrics: dict
    wall_time: float
    cle_member_histories: list = field(default_factory=list)
    """An ensemble's further CLEs' histories, in member order (empty otherwise)."""


def train_cpm(X_train, l_train, type_train, X_val, l_val, type_val,
              config: TrainingConfig | None = None, descriptor: DescriptorSpec | None = None,
              data: dict | None = None, cte_from: CpmModel | None = None) -> TrainingResult:
    """Trains the CLE(s) and the CTE on the training windows, selecting each network's epoch on
    the validation windows, and returns the model with its validation metrics.

    `descriptor` describes what the windows are (default: `DescriptorConfig()`, lidar, window =
    the windows' length; its S must match); `data` is provenance stored in `model.metadata`.
    `cte_from`: a model trained on the same training windows whose CTE is reused instead of
    training one (e.g. for a second uncertainty method); its input scaler must equal the one
    fitted here, else ValueError.
    """
    config = dataclasses.replace(config) if config is not None else TrainingConfig()
    config.validate()
    X_train, l_train, type_train = check_split(X_train, l_train, type_train, "training split")
    S, window = X_train.shape[2], X_train.shape[1]
    X_val, l_val, type_val = check_split(X_val, l_val, type_val, "validation split", S)
    if X_val.shape[1] != window:
        raise ValueError(f"validation split: windows of {X_val.shape[1]} steps, training "
                         f"windows of {window}")
    if descriptor is None:
        descriptor = DescriptorSpec.from_config(DescriptorConfig(), "lidar", window)
    if descriptor.S != S or descriptor.window != window:
        raise ValueError(f"the windows are (T={window}, S={S}) but the descriptor spec says "
                         f"(window={descriptor.window}, S={descriptor.S})")
    train_mask = cle_mask(type_train, config.cle_windows)
    val_mask = cle_mask(type_val, config.cle_windows)
    for split, mask in (("training", train_mask), ("validation", val_mask)):
        if not mask.any():
            raise ValueError(f"the {split} split has no windows with contact, which the CLE "
                             f"is fitted on (cle_windows='contact'); record pushes with contact "
                             f"or use cle_windows='all'")

    input_scaler = MinMaxScaler.fit(X_train)
    l_scaler = MinMaxScaler.fit(l_train[train_mask])

    def tensor(x):
        return torch.from_numpy(np.ascontiguousarray(x, dtype=np.float32))

    xs_train = torch.from_numpy(scale_windows(X_train, input_scaler))
    xs_val = torch.from_numpy(scale_windows(X_val, input_scaler))
    ls_train = tensor(l_scaler.transform(l_train[train_mask]))[:, None]
    ls_val = tensor(l_scaler.transform(l_val[val_mask]))[:, None]

    if cte_from is not None and cte_from.input_scaler != input_scaler:
        raise ValueError("cte_from: that model's input scaler differs from the one fitted on "
                         "these training windows; its CTE was trained on other data")

    start = time.perf_counter()
    per_network = per_network_config(config) if cte_from is None else None
    fit_config = per_network or config  # each network's threads
    saved = enter_torch(fit_config)
    background = None
    try:
        if cte_from is None:
            torch.manual_seed(config.seed)
            cte = ContactTypeEstimator(S, config.hidden_size, config.num_layers)
            cte_args = (cte, nn.CrossEntropyLoss(), xs_train, torch.from_numpy(type_train),
                        xs_val, torch.from_numpy(type_val), fit_config, "CTE")
            if per_network is not None:
                background = BackgroundFit(*cte_args)
        fit = train_cle(fit_config, S, xs_train[torch.from_numpy(train_mask)],
                        ls_train, xs_val[torch.from_numpy(val_mask)], ls_val)
        if cte_from is None:
            cte_history = background.result() if background else fit_network(*cte_args)
            background = None
        else:
            cte = cte_from.cte
            cte_history = history_from_dict(cte_from.metadata.get("training", {}).get(
                "history", {}).get("cte", {"train_loss": [], "val_loss": [], "best_epoch": -1}))
    finally:
        if background is not None:
            background.cancel()
        exit_torch(saved)
    wall_time = time.perf_counter() - start
    cle_history = fit.history

    settings = {"epochs": config.epochs, "lr": config.lr, "batch_size": config.batch_size,
                "epoch_subsample": config.epoch_subsample, "seed": config.seed,
                "num_threads": config.num_threads,
                "network_processes": 1 if per_network is None else 2,
                "hidden_size": config.hidden_size, "num_layers": config.num_layers,
                "cle_windows": config.cle_windows, "optimizer": "Adam",
                "cle_loss": "MSE on min-max scaled l", "cte_loss": "cross-entropy",
                "selection": "lowest validation loss per network",
                "torch_version": torch.__version__, "wall_time_s": wall_time}
    if config.uncertainty != "none":
        settings.update(uncertainty=config.uncertainty, patience=config.patience,
                        sigma_floor_m=config.sigma_floor, cte_reused=cte_from is not None)
        if config.uncertainty == "ensemble":
            settings.update(ensemble_size=config.ensemble_size, bootstrap=config.bootstrap,
                            ensemble_member=config.ensemble_member)
        if model_is_gaussian(config):
            settings.update(nll_beta=config.nll_beta,
                            cle_loss="Gaussian NLL (mean, log variance) on min-max scaled l")
    elif config.patience:
        settings["patience"] = config.patience
    if config.precision != "float32":
        settings["precision"] = config.precision
    if config.lr_schedule != "constant":
        settings.update(lr_schedule=config.lr_schedule,
                        lr_final_fraction=config.lr_final_fraction)
    model = CpmModel(cle=fit.cle, cte=cte, input_scaler=input_scaler, l_scaler=l_scaler,
                     descriptor=descriptor, cle_members=fit.members,
                     sigma_floor=float(config.sigma_floor))
    metrics = evaluate_cpm(model, X_val, l_val, type_val)
    if model.uncertainty != "none":
        metrics["calibration"] = evaluate_calibration(model, X_val, l_val, type_val)
    metrics["cle_best_epoch"] = cle_history.best_epoch
    metrics["cte_best_epoch"] = cte_history.best_epoch
    metrics["cle_val_loss"] = cle_history.best_val_loss
    metrics["cte_val_loss"] = cte_history.best_val_loss
    counts = {split: {"windows": int(len(k)),
                      "by_type": {name: int(np.sum(k == i)) for i, name in enumerate(CLASS_NAMES)}}
              for split, k in (("train", type_train), ("val", type_val))}
    model.metadata = {
        "data": {**(data or {}), "counts": counts},
        "training": {**settings, "history": {
            "cle": cle_history.to_dict(), "cte": cte_history.to_dict(),
            **({"cle_members": [h.to_dict() for h in fit.histories[1:]]}
               if fit.members else {})}},
        "metrics": metrics,
    }
    return TrainingResult(model=model, cle_history=cle_history, cte_history=cte_history,
                          metrics=metrics, wall_time=wall_time,
                          cle_member_histories=list(fit.histories[1:]))



def resolve_dataset(path) -> Path:
    """The dataset file of `path`: the file itself, or the only .npz file in a folder."""
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob("*.npz"))
        if len(files) != 1:
            found = ": " + ", ".join(f.name for f in files) if files else ""
            raise ValueError(f"dataset folder {str(path)!r} must hold exactly one .npz file, "
                             f"found {len(files)}{found}")
        return files[0]
    if not path.is_file():
        raise ValueError(f"dataset {str(path)!r} does not exist (expected a .npz file written by "
                         f"`drake-push dataset`, or a folder holding one)")
    return path


def descriptor_key(kind: str) -> str:
    """Dataset key of a descriptor kind: 'lidar' -> 'lidar_descriptor'; a key ('rgbd_descriptor',
    'lidar_end_x') is kept; anything else is a ValueError (`parse_series_key`)."""
    return series_key(*parse_series_key(kind))


def validation_objects(arrays: dict, metadata: dict, key: str) -> np.ndarray | None:
    """The object of each `key` validation window of a dataset (`load_dataset`'s arrays and
    metadata), from its trial's source; None when the dataset does not name them."""
    sources = metadata.get("sources", {}).get("val", [])
    if f"{key}/trial_val" not in arrays or not sources:
        return None
    objects = [source.get("object") or source.get("name", " ?").split()[1] for source in sources]
    return np.asarray(objects)[arrays[f"{key}/trial_val"]]


def train_from_dataset(data, model_dir, descriptor: str = "lidar",
                       config: TrainingConfig | None = None,
                       descriptor_config: DescriptorConfig | None = None,
                       curves: bool = True, cte_from: CpmModel | None = None) -> TrainingResult:
    """Trains a CPM on the `descriptor` windows of a dataset file (or a folder holding one) and
    writes it to `model_dir` (cle.pt, cte.pt, model.json and, with `curves`,
    training_curves.png). `descriptor_config` is the ROI / grid the dataset's descriptors were
    computed with (default `DescriptorConfig()`); its S must match the data. `cte_from`: see
    `train_cpm`. With an uncertainty method, `metrics["calibration"]` is split by object."""
    path = resolve_dataset(data)
    key = descriptor_key(descriptor)
    kind, feature = parse_series_key(key)
    arrays, metadata = load_dataset(path)
    missing = [f"{key}/{name}_{split}" for split in ("train", "val")
               for name in ("X", "l", "type") if f"{key}/{name}_{split}" not in arrays]
    if missing:
        keys = metadata.get("descriptor_keys", [])
        raise ValueError(f"dataset {path} has no {key!r} windows (missing {', '.join(missing)}; "
                         f"its descriptor keys: {', '.join(keys) or 'none'})")
    descriptor_config = descriptor_config if descriptor_config is not None else DescriptorConfig()
    window = int(metadata.get("window", arrays[f"{key}/X_train"].shape[1]))
    spec = DescriptorSpec.from_config(descriptor_config, kind, window, feature)
    S = arrays[f"{key}/X_train"].shape[2]
    if S != spec.S:
        raise ValueError(f"dataset {path}: {key!r} windows have S = {S} columns, the "
                         f"descriptor configuration gives S = {spec.S}")
    provenance = {"file": str(path.resolve()), "sha256": sha256_file(path), "key": key,
                  "format": metadata.get("format"), "window": window,
                  "trials": {split: len(metadata.get("sources", {}).get(split, []))
                             for split in ("train", "val")}}
    result = train_cpm(*(arrays[f"{key}/{name}_{split}"] for split in ("train", "val")
                         for name in ("X", "l", "type")),
                       config=config, descriptor=spec, data=provenance, cte_from=cte_from)
    # The same model on the validation windows of the dataset's other descriptors (the paper
    # puts the LiDAR-trained CPM behind the RGB-D descriptor without retraining).
    by_descriptor = {kind: {k: result.metrics[k] for k in SUMMARY_METRICS}}
    for other in metadata.get("descriptor_keys", []):
        other_kind, other_feature = parse_series_key(other)
        if other != key and other_feature == feature and f"{other}/X_val" in arrays \
                and other_kind not in by_descriptor \
                and arrays[f"{other}/X_val"].shape[1:] == arrays[f"{key}/X_val"].shape[1:]:
            metrics = evaluate_cpm(result.model, *(arrays[f"{other}/{name}_val"]
                                                   for name in ("X", "l", "type")))
            by_descriptor[other_kind] = {k: metrics[k] for k in SUMMARY_METRICS}
    result.metrics["by_descriptor"] = by_descriptor
    groups = validation_objects(arrays, metadata, key)
    if groups is not None:
        X_val = arrays[f"{key}/X_val"]
        _, _, l_raw, sigma = predict_with_uncertainty(result.model, X_val)
        result.metrics["by_object"] = cle_errors_by_group(
            l_raw, arrays[f"{key}/l_val"], arrays[f"{key}/type_val"], groups)
        if result.model.uncertainty != "none":
            result.metrics["calibration"] = {"method": result.model.uncertainty,
                                             **calibration_report(
                                                 l_raw, sigma, arrays[f"{key}/l_val"],
                                                 arrays[f"{key}/type_val"], groups)}
        result.metrics["label_flicker"] = cle_errors_by_flicker(
            l_raw, arrays[f"{key}/l_val"], arrays[f"{key}/type_val"],
            arrays[f"{key}/trial_val"])
    save_cpm(result.model, model_dir)
    if curves:
        plot_training_curves(result.cle_history, result.cte_history,
                             Path(model_dir) / "training_curves.png")
    return result
