"""Calibrating σ_l after training: one factor on the networks' σ, fitted on validation windows.

A CLE trained with the Gaussian NLL (or an ensemble's spread) gives a σ_l whose *ranking* is
useful but whose size need not be: the shipped `cpm_dagger_sigma` covered its validation
errors 84 % of the time within 1σ (nominal 68.3 %) and 95 % within 2σ, because the errors are
heavier-tailed than a Gaussian (models/README.md, "Uncertainty"). `recalibrate` keeps the
networks and fits one factor s, σ_l = sqrt((s σ_net)² + floor²) (`CpmModel.sigma_scale`), on
the validation windows with true contact: the s whose 1σ and 2σ coverage are both nearest
nominal (`calibration.sigma_scale_for_coverage`). It is post-hoc temperature scaling of σ;
l̂, the type and the CTE are untouched.

With `by_type` it also fits a factor for each contact type the CTE estimates, on the windows
it reads as that type (`CpmModel.sigma_scale_by_type`): the errors of a point and of a line
estimate differ in shape as well as in size (a line's are heavier-tailed), so that one factor
leaves one type over-confident and the other too wide (models/README.md, "In the loop of
validation pushes, and a factor per contact type").

So that the validation figure of the calibrated σ is not judged on the windows it was fitted
on, the fit is also made on the validation trials of even index and judged on the odd ones,
and the other way round ("cross_fit"); the shipped factor is the one fitted on all of them.

    drake-push calibrate --model runs/pdagger_het --data runs/pdagger/windows.npz \\
        --out models/cpm_dagger_sigma

A system whose stop rule uses σ (`rps.uncertainty`) keeps its behaviour across a
recalibration when its σ thresholds are multiplied by s and k_sigma divided by it; with
factors by type, each type's settings by its own factor (a point's in `rps.uncertainty.point`,
as `systems/lidar_sigma.yaml` does).
"""

import copy
import dataclasses
import shutil
from pathlib import Path

import numpy as np

from drake_push.perception.calibration import (
    LEVELS,
    calibration_report,
    calibration_summary,
    plot_reliability,
    reliability_curve,
    sigma_scale_for_coverage,
)
from drake_push.perception.checkpoint import load_cpm, save_cpm
from drake_push.perception.dataset import load_dataset
from drake_push.perception.models import (
    CLASS_NAMES,
    SCALED_TYPES,
    CpmModel,
    predict_with_uncertainty,
    require_uncertainty,
    sigma_scales,
)
from drake_push.perception.dataset import parse_series_key, series_key
from drake_push.perception.training import descriptor_key, resolve_dataset, validation_objects

FIGURE = "calibration.png"
"""The reliability figure `calibrate_model_dir` writes into the model folder."""


def _summary(error, sigma) -> dict:
    return calibration_summary(error, sigma, np.zeros(len(error)))


MIN_TYPE_WINDOWS = 100
"""Fewest windows of an estimated type that `recalibrate(by_type=True)` fits a factor on; a
type with fewer keeps the one factor."""


def factors_label(scale: float, typed: dict) -> str:
    """'σ × 0.750', or with factors by type 'σ × 0.846 point, 0.558 line, else 0.638'."""
    if not typed:
        return f"σ × {scale:.3f}"
    return ("σ × " + ", ".join(f"{factor:.3f} {name}" for name, factor in typed.items())
            + f", else {scale:.3f}")


def _fit(error, sigma_net, estimated, floor, by_type: bool) -> tuple[float, dict]:
    """(one factor on all the windows, {type name: factor on the windows of that estimated
    type} when `by_type`, for each type of SCALED_TYPES with MIN_TYPE_WINDOWS or more)."""
    scale = sigma_scale_for_coverage(error, sigma_net, floor)
    if not by_type:
        return scale, {}
    typed = {}
    for name in SCALED_TYPES:
        mine = estimated == CLASS_NAMES.index(name)
        if np.count_nonzero(mine) >= MIN_TYPE_WINDOWS:
            typed[name] = sigma_scale_for_coverage(error[mine], sigma_net[mine], floor)
    return scale, typed


def recalibrate(model: CpmModel, X, l, kind, trial, groups=None,
                by_type: bool = False) -> tuple[CpmModel, dict]:
    """(the model with its `sigma_scale` fitted, the report) on validation windows X (N, T, S)
    (m) with labels l (m), type and trial index (N,) each; `groups` names each window's object.
    With `by_type`, also a factor for the windows of each contact type the CTE estimates
    (`sigma_scale_by_type`; the one factor stays for the others, e.g. where it reads none).
    The report: "sigma_scale", "sigma_scale_by_type", "fitted_on" (windows, trials), "before"
    (with the model's own factors, 1 as trained) and "calibrated" (`calibration_summary` on
    every contact window), "cross_fit" (the factors fitted on the even / odd trials and the
    summary on the others) and the two reliability curves. The returned model's
    metrics["calibration"] is recomputed with the factors."""
    require_uncertainty(model)
    kind, trial = np.asarray(kind), np.asarray(trial)
    if not len(X) == len(l) == len(kind) == len(trial):
        raise ValueError(f"recalibrate: X, l, type and trial differ in length ({len(X)}, "
                         f"{len(l)}, {len(kind)}, {len(trial)})")
    touching = kind > 0
    if not touching.any():
        raise ValueError("recalibrate: no validation window has true contact")
    bare = dataclasses.replace(model, sigma_scale=1.0, sigma_floor=0.0, sigma_scale_by_type={})
    contact, _, l_hat, net_all = predict_with_uncertainty(bare, X)
    estimated_all = np.rint(contact[:, 0]).astype(int)
    floor = model.sigma_floor

    def sigma_at(scale, typed, net, estimated):  # what predict_with_uncertainty gives
        return np.sqrt((sigma_scales(estimated, scale, typed) * net) ** 2 + floor ** 2)

    error = (l_hat - np.asarray(l, dtype=np.float64))[touching]
    sigma_net, trials = net_all[touching], trial[touching]
    estimated = estimated_all[touching]
    cross_fit = []
    for parity, name in ((0, "even"), (1, "odd")):
        fit = trials % 2 == parity
        if fit.all() or not fit.any():
            continue
        scale, typed = _fit(error[fit], sigma_net[fit], estimated[fit], floor, by_type)
        cross_fit.append({"fitted_on": f"{name} trials", "sigma_scale": scale,
                          "sigma_scale_by_type": typed,
                          "judged_on_the_others": _summary(
                              error[~fit], sigma_at(scale, typed, sigma_net[~fit],
                                                    estimated[~fit]))})
    scale, typed = _fit(error, sigma_net, estimated, floor, by_type)
    before = sigma_at(model.sigma_scale, model.sigma_scale_by_type, sigma_net, estimated)
    after = sigma_at(scale, typed, sigma_net, estimated)
    report = {"sigma_scale": scale, "sigma_scale_by_type": typed,
              "fitted_on": {"windows": int(error.size), "trials": int(len(np.unique(trials)))},
              "before": _summary(error, before), "calibrated": _summary(error, after),
              "cross_fit": cross_fit,
              "reliability": {"levels": list(LEVELS),
                              "before": reliability_curve(error, before).tolist(),
                              "calibrated": reliability_curve(error, after).tolist()}}
    calibrated = dataclasses.replace(model, sigma_scale=scale, sigma_scale_by_type=typed,
                                     metadata=copy.deepcopy(model.metadata))
    metrics = calibrated.metadata.setdefault("metrics", {})
    metrics["calibration"] = {"method": calibrated.uncertainty, **calibration_report(
        l_hat, sigma_at(scale, typed, net_all, estimated_all), l, kind, groups)}
    metrics["sigma_calibration"] = report
    return calibrated, report


def calibrate_model_dir(model_dir, data, out_dir, descriptor: str = "lidar",
                        figure: bool = True, by_type: bool = False) -> dict:
    """Loads the model of `model_dir`, `recalibrate`s it on the `descriptor` validation windows
    of the dataset `data` (a file or a folder holding one) and writes it to `out_dir` (may be
    `model_dir`; its training_curves.png is copied along), with the reliability figure FIGURE
    unless `figure` is False; `by_type` as in `recalibrate`. Returns the report. A model
    without σ_l is a ValueError naming its folder."""
    model = require_uncertainty(load_cpm(model_dir), f"the CPM in {model_dir}")
    path = resolve_dataset(data)
    key = descriptor_key(descriptor)
    kind, feature = parse_series_key(key)
    if feature != model.descriptor.feature:
        raise ValueError(f"the CPM in {model_dir} reads the feature "
                         f"{model.descriptor.feature!r}, the {key!r} windows hold {feature!r}: "
                         f"pass --descriptor {series_key(kind, model.descriptor.feature)}")
    arrays, metadata = load_dataset(path)
    names = [f"{key}/{name}_val" for name in ("X", "l", "type", "trial")]
    missing = [name for name in names if name not in arrays]
    if missing:
        raise ValueError(f"dataset {path} has no {key!r} validation windows to calibrate on "
                         f"(missing {', '.join(missing)})")
    X, l, kind, trial = (arrays[name] for name in names)
    groups = validation_objects(arrays, metadata, key)
    calibrated, report = recalibrate(model, X, l, kind, trial, groups, by_type=by_type)
    report["data"] = {"file": str(path), "key": key}
    save_cpm(calibrated, out_dir)
    curves = Path(model_dir) / "training_curves.png"
    if curves.is_file() and Path(out_dir).resolve() != Path(model_dir).resolve():
        shutil.copyfile(curves, Path(out_dir) / curves.name)
    if figure:
        levels = report["reliability"]["levels"]
        plot_reliability({"validation windows": {
            f"{factors_label(model.sigma_scale, model.sigma_scale_by_type)} (before)":
                (levels, report["reliability"]["before"]),
            factors_label(report["sigma_scale"], report["sigma_scale_by_type"]):
                (levels, report["reliability"]["calibrated"])}},
            Path(out_dir) / FIGURE, title="σ_l before and after calibration")
    return report
