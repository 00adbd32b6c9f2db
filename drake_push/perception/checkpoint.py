"""The CPM checkpoint: a folder with `cle.pt`, `cte.pt` and the `model.json` sidecar.

    MODEL_DIR/
      cle.pt      torch state_dict of the Contact Location Estimator
      cle_1.pt …  a deep ensemble's further CLEs (cle_1 … cle_{K-1}; none without an ensemble)
      cte.pt      torch state_dict of the Contact Type Estimator
      model.json  format, architecture, the sha256 of every .pt file, class names, scalers,
                  descriptor (DescriptorConfig fields, S, window, kind, feature; a folder
                  without the feature reads the norms), uncertainty (method,
                  members, σ floor, σ scale), data (file, sha256, counts), training settings and
                  history, validation metrics

A model without uncertainty is written as "drake-push cpm v1", exactly as before the
uncertainty methods existed; one with uncertainty as "drake-push cpm v2", which adds the
`uncertainty` object ({method, members, sigma_floor_m, sigma_scale, sigma_scale_by_type}; a
folder written before `sigma_scale` existed loads with 1, one without `sigma_scale_by_type`
with none) and, for an ensemble, the files `cle_1` …; the
heteroscedastic CLE's head has `architecture.cle_outputs` = 2. Both load;
a v1 folder gives a model whose σ_l is NaN.

Every file is written atomically, the two state_dicts first and model.json last, so a folder
with a model.json is complete. `load_cpm` reads the state_dicts with
`torch.load(..., weights_only=True)`, checks their sha256 against model.json and, when given the
system's descriptor, refuses a model whose descriptor differs (`DescriptorMismatchError`, a
ValueError, naming the field and both values). Any missing, truncated or corrupt file is one
`CheckpointError` (a ValueError) naming the file.
"""

import hashlib
import json
import math
import zipfile
from pathlib import Path

import numpy as np

from drake_push.io import atomic_path, write_text_atomic
from drake_push.validation import is_real
from drake_push.perception.models import (
    CLASS_NAMES,
    SCALED_TYPES,
    UNCERTAINTY_METHODS,
    ContactLocationEstimator,
    ContactTypeEstimator,
    CpmModel,
    DescriptorMismatchError,
    DescriptorSpec,
    HeteroscedasticCLE,
    MinMaxScaler,
    descriptor_mismatch,
)

import torch  # noqa: E402  (after pydrake, which drake_push imports)

FORMAT = "drake-push cpm v1"
FORMAT_UNCERTAINTY = "drake-push cpm v2"
FORMATS = (FORMAT, FORMAT_UNCERTAINTY)
MODEL_JSON = "model.json"
CLE_FILE = "cle.pt"
CTE_FILE = "cte.pt"


def member_file(i: int) -> str:
    """File of the ensemble's CLE number i >= 1 (the first is CLE_FILE)."""
    return f"cle_{i}.pt"


class CheckpointError(ValueError):
    """A CPM folder that cannot be loaded; the message names the file and the problem."""


def sha256_file(path) -> str:
    """Hex sha256 of a file's bytes."""
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _json_safe(value):
    """`value` with NaN / inf floats replaced by None and numpy scalars by Python ones."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _save_state(net, path: Path) -> str:
    with atomic_path(path) as tmp:
        torch.save(net.state_dict(), tmp)
        digest = sha256_file(tmp)
    return digest


def save_cpm(model: CpmModel, model_dir) -> Path:
    """Writes `model` into the folder `model_dir` (created if needed); returns model.json's path."""
    model_dir = Path(model_dir)
    model_dir.mkdir(parents=True, exist_ok=True)
    files = {"cle": {"path": CLE_FILE, "sha256": _save_state(model.cle, model_dir / CLE_FILE)}}
    for i, member in enumerate(model.cle_members, start=1):
        files[f"cle_{i}"] = {"path": member_file(i),
                             "sha256": _save_state(member, model_dir / member_file(i))}
    files["cte"] = {"path": CTE_FILE, "sha256": _save_state(model.cte, model_dir / CTE_FILE)}
    lstm = model.cle.lstm
    uncertain = model.uncertainty != "none"
    sidecar = {
        "format": FORMAT_UNCERTAINTY if uncertain else FORMAT,
        "files": files,
        "architecture": {"cell": "LSTM", "input_size": lstm.input_size,
                         "hidden_size": lstm.hidden_size, "num_layers": lstm.num_layers,
                         "readout": "last step -> Linear",
                         "cle_outputs": model.cle.head.out_features,
                         "cte_outputs": len(model.class_names)},
        **({"uncertainty": {"method": model.uncertainty, "members": len(model.cles),
                            "sigma_floor_m": float(model.sigma_floor),
                            "sigma_scale": float(model.sigma_scale),
                            "sigma_scale_by_type": {name: float(factor) for name, factor
                                                    in model.sigma_scale_by_type.items()}}}
           if uncertain else {}),
        "class_names": list(model.class_names),
        "descriptor": model.descriptor.to_dict(),
        "scalers": {"input": model.input_scaler.to_dict(), "l": model.l_scaler.to_dict()},
        **{key: model.metadata.get(key, {}) for key in ("data", "training", "metrics")},
    }
    path = model_dir / MODEL_JSON
    write_text_atomic(path, json.dumps(_json_safe(sidecar), indent=1, sort_keys=True,
                                       allow_nan=False) + "\n")
    return path


def _field(sidecar: dict, path: Path, *keys):
    value = sidecar
    for i, key in enumerate(keys):
        if not isinstance(value, dict) or key not in value:
            raise CheckpointError(f"{path}: missing field {'.'.join(keys[:i + 1])!r}")
        value = value[key]
    return value


def read_sidecar(model_dir) -> dict:
    """The parsed model.json of a CPM folder (CheckpointError naming the file if unusable)."""
    model_dir = Path(model_dir)
    if not model_dir.is_dir():
        raise CheckpointError(f"CPM model folder {str(model_dir)!r} does not exist")
    path = model_dir / MODEL_JSON
    if not path.is_file():
        raise CheckpointError(f"{path} is missing: {model_dir} is not a CPM model folder "
                              f"(expected {MODEL_JSON}, {CLE_FILE} and {CTE_FILE}; write one "
                              f"with `drake-push train`)")
    try:
        sidecar = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointError(f"{path} is corrupt or truncated: not valid JSON ({error})") \
            from None
    if not isinstance(sidecar, dict):
        raise CheckpointError(f"{path} is corrupt: expected a JSON object, got "
                              f"{type(sidecar).__name__}")
    if sidecar.get("format") not in FORMATS:
        raise CheckpointError(f"{path}: format is {sidecar.get('format')!r}, expected "
                              f"{FORMAT!r} or {FORMAT_UNCERTAINTY!r} (with uncertainty)")
    return sidecar


def _load_state(net, model_dir: Path, sidecar: dict, name: str, json_path: Path):
    file_name = _field(sidecar, json_path, "files", name, "path")
    expected = _field(sidecar, json_path, "files", name, "sha256")
    path = model_dir / file_name
    if not path.is_file():
        raise CheckpointError(f"{path} is missing (model.json lists it as the {name.upper()} "
                              f"weights)")
    actual = sha256_file(path)
    if actual != expected:
        raise CheckpointError(f"{path} is corrupt, truncated or from another model: its sha256 "
                              f"{actual[:12]}… differs from {expected[:12]}… in {MODEL_JSON}")
    if not zipfile.is_zipfile(path):
        raise CheckpointError(f"{path} cannot be read as a torch state_dict: it is not a torch "
                              f"checkpoint (zip archive); the file is corrupt")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises several unrelated types for a bad file
        text = str(error).strip()
        if "Weights only load failed" in text:
            reason = ("it holds objects other than tensors, which torch.load(weights_only=True) "
                      "refuses to unpickle")
        else:
            reason = text.splitlines()[0] if text else type(error).__name__
        raise CheckpointError(f"{path} cannot be read as a torch state_dict: {reason}") from None
    if not isinstance(state, dict):
        raise CheckpointError(f"{path} does not hold a state_dict (got {type(state).__name__})")
    try:
        net.load_state_dict(state)
    except (RuntimeError, KeyError, TypeError) as error:
        first = str(error).strip().splitlines()[0]
        raise CheckpointError(f"{path} does not fit the architecture in {MODEL_JSON}: "
                              f"{first}") from None


def _uncertainty(sidecar: dict, json_path: Path) -> tuple[str, int, float, float, type, dict]:
    """(method, CLE networks, σ floor (m), σ scale, CLE class, σ scales by type) of a sidecar;
    v1 has no uncertainty."""
    outputs = sidecar.get("architecture", {}).get("cle_outputs", 1)
    if outputs not in (1, 2):
        raise CheckpointError(f"{json_path}: architecture.cle_outputs is {outputs!r}, expected "
                              f"1 (l) or 2 (l and its log-variance)")
    net = HeteroscedasticCLE if outputs == 2 else ContactLocationEstimator
    if sidecar["format"] == FORMAT:
        return "none", 1, 0.0, 1.0, net, {}
    entry = _field(sidecar, json_path, "uncertainty")
    method, members, floor = (entry.get(key) if isinstance(entry, dict) else None
                              for key in ("method", "members", "sigma_floor_m"))
    if method not in UNCERTAINTY_METHODS[1:]:
        raise CheckpointError(f"{json_path}: uncertainty.method is {method!r}, expected one of "
                              f"{UNCERTAINTY_METHODS[1:]}")
    least = 2 if method == "ensemble" else 1
    if isinstance(members, bool) or not isinstance(members, int) or members < least \
            or (method == "heteroscedastic" and members != 1):
        raise CheckpointError(f"{json_path}: uncertainty.members is {members!r}, expected "
                              f"{'an integer >= 2' if least == 2 else '1'} for {method!r}")
    if isinstance(floor, bool) or not isinstance(floor, (int, float)) \
            or not math.isfinite(floor) or floor < 0:
        raise CheckpointError(f"{json_path}: uncertainty.sigma_floor_m is {floor!r}, expected "
                              f"a finite number >= 0 (m)")
    scale = entry.get("sigma_scale", 1.0)
    if not (is_real(scale) and math.isfinite(scale) and scale > 0):
        raise CheckpointError(f"{json_path}: uncertainty.sigma_scale is {scale!r}, expected "
                              f"a finite number > 0")
    by_type = entry.get("sigma_scale_by_type", {})
    if not isinstance(by_type, dict) or any(
            name not in SCALED_TYPES or not (is_real(f) and math.isfinite(f) and f > 0)
            for name, f in by_type.items()):
        raise CheckpointError(f"{json_path}: uncertainty.sigma_scale_by_type is {by_type!r}, "
                              f"expected an object of finite numbers > 0 keyed by "
                              f"{' / '.join(SCALED_TYPES)}")
    if method == "heteroscedastic" and outputs != 2:
        raise CheckpointError(f"{json_path}: a heteroscedastic CLE has "
                              f"architecture.cle_outputs 2, got {outputs!r}")
    return method, members, float(floor), float(scale), net, \
        {name: float(f) for name, f in by_type.items()}


def load_cpm(model_dir, descriptor_config=None, descriptor_kind: str | None = None,
             window: int | None = None) -> CpmModel:
    """Loads the CPM of `model_dir`.

    With `descriptor_config` (the system's `DescriptorConfig`), `descriptor_kind` ('lidar' /
    'rgbd') or `window`, a model trained on a different descriptor is refused with a ValueError
    naming the first differing field and both values. The kind is only checked when given: the
    paper runs its LiDAR-trained CPM on the RGB-D descriptor without retraining. A folder
    without uncertainty (v1, e.g. the shipped model) gives a model whose σ_l is NaN; a missing
    ensemble member or variance head is a CheckpointError naming the file.
    """
    model_dir = Path(model_dir)
    sidecar = read_sidecar(model_dir)
    json_path = model_dir / MODEL_JSON
    try:
        d = _field(sidecar, json_path, "descriptor")
        descriptor = DescriptorSpec(config=dict(_field(sidecar, json_path, "descriptor", "config")),
                                    S=int(d["S"]), window=int(d["window"]),
                                    kind=str(d["kind"]),
                                    feature=str(d.get("feature", "norm"))).validate()
        input_scaler = MinMaxScaler.from_dict(_field(sidecar, json_path, "scalers", "input"))
        l_scaler = MinMaxScaler.from_dict(_field(sidecar, json_path, "scalers", "l"))
        arch = _field(sidecar, json_path, "architecture")
        class_names = tuple(_field(sidecar, json_path, "class_names"))
        sizes = {key: int(arch[key]) for key in ("input_size", "hidden_size", "num_layers")}
    except CheckpointError:
        raise
    except (KeyError, TypeError, ValueError) as error:
        raise CheckpointError(f"{json_path} is corrupt: {error}") from None
    if class_names != CLASS_NAMES:
        raise CheckpointError(f"{json_path}: class_names are {list(class_names)}, expected "
                              f"{list(CLASS_NAMES)}")
    problem = descriptor_mismatch(descriptor, descriptor_config, descriptor_kind, window)
    if problem is not None:
        raise DescriptorMismatchError(f"the CPM in {model_dir} does not fit this system: "
                                      f"{problem}")
    _, members, floor, scale, cle_class, by_type = _uncertainty(sidecar, json_path)
    try:
        cles = [cle_class(**sizes) for _ in range(members)]
        cte = ContactTypeEstimator(**sizes)
    except ValueError as error:
        raise CheckpointError(f"{json_path}: bad architecture: {error}") from None
    for i, cle in enumerate(cles):
        _load_state(cle, model_dir, sidecar, f"cle_{i}" if i else "cle", json_path)
    _load_state(cte, model_dir, sidecar, "cte", json_path)
    metadata = {key: sidecar.get(key, {}) for key in ("data", "training", "metrics")}
    try:
        return CpmModel(cle=cles[0], cte=cte, input_scaler=input_scaler, l_scaler=l_scaler,
                        descriptor=descriptor, class_names=class_names, metadata=metadata,
                        cle_members=tuple(cles[1:]), sigma_floor=floor, sigma_scale=scale,
                        sigma_scale_by_type=by_type)
    except ValueError as error:
        raise CheckpointError(f"{json_path} is inconsistent: {error}") from None
