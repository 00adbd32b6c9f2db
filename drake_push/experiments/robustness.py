"""Sensor-fault sweep: the CPM-driven robot's success as its sensor degrades.

    drake-push robustness --out DIR [--noise-cm 0,1,2,3] [--dropout 0,10,30]
        [--rgbd-holes 0,10,30] [--objects box,cylinder,nonuniform_box] [--frictions mu1,mu2]
        [--targets nt] [--model DIR] [--workers N]

Each LiDAR setting is the `lidar` system with `sensors.lidar.range_noise` = σ (m) and
`sensors.lidar.dropout_probability` = the frame dropout (a lost frame holds the previous cloud,
`dropout_mode: hold`); each RGB-D setting is the `rgbd` system with
`sensors.rgbd.hole_probability` = the share of depth blocks lost to stereo holes. Every
setting is one `evaluate` folder (DIR/<setting>, resumable, with evaluation.json) on the same
trials (default: the paper-nt targets, all objects and frictions). DIR/robustness.md tables the
success rates (the paper's verdict and by the true contact point) and DIR/robustness.png plots
them. The CPM is the same throughout; the table names it (folder and cle.pt sha256, from each
setting's evaluation.json).
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_push.experiments.evaluate import (
    EVALUATION_FILE,
    evaluate,
    read_evaluation_info,
    write_json,
)
from drake_push.experiments.executors import make_executor
from drake_push.experiments.paper import NT_TARGETS, PAPER_FRICTIONS, PAPER_OBJECTS
from drake_push.experiments.spec import grid_specs
from drake_push.experiments.store import TrialStore
from drake_push.experiments.summary import paper_success, true_success
from drake_push.io import save_figure, write_text_atomic

NOISE_CM = (0.0, 1.0, 2.0, 3.0)
DROPOUT_PERCENT = (0.0, 10.0, 30.0)
HOLES_PERCENT = (0.0, 10.0, 30.0)
GOAL = {"noise_cm": 2.0, "dropout_percent": 10.0, "success_rate": 0.90}
"""The issue's goal: >= 90 % LiDAR-CPM success at σ = 2 cm with 10 % frame dropout."""


@dataclass(frozen=True)
class FaultSetting:
    """One sensor condition: the system, its name, its folder and the overrides it sets."""

    system: str
    label: str
    slug: str
    overrides: tuple
    noise_cm: float = float("nan")
    dropout_percent: float = float("nan")
    holes_percent: float = float("nan")


def _check_values(name: str, values, high: float) -> tuple:
    values = tuple(float(v) for v in values)
    for value in values:
        if not np.isfinite(value) or not 0 <= value <= high:
            raise ValueError(f"{name} values must be in [0, {high:g}], got {value!r}")
    return values


def fault_settings(noise_cm=NOISE_CM, dropout_percent=DROPOUT_PERCENT,
                   holes_percent=HOLES_PERCENT) -> list[FaultSetting]:
    """The LiDAR σ × dropout grid, then the RGB-D hole settings (an empty `noise_cm` or
    `dropout_percent` skips the LiDAR, an empty `holes_percent` the RGB-D)."""
    noise_cm = _check_values("--noise-cm", noise_cm, 100.0)
    dropout_percent = _check_values("--dropout", dropout_percent, 100.0)
    holes_percent = _check_values("--rgbd-holes", holes_percent, 100.0)
    settings = [
        FaultSetting("lidar", f"LiDAR σ {sigma:g} cm, dropout {drop:g} %",
                     f"lidar-noise{sigma:g}cm-dropout{drop:g}",
                     (("sensors.lidar.range_noise", sigma / 100.0),
                      ("sensors.lidar.dropout_probability", drop / 100.0)),
                     noise_cm=sigma, dropout_percent=drop)
        for sigma in noise_cm for drop in dropout_percent]
    settings += [
        FaultSetting("rgbd", f"RGB-D holes {holes:g} %", f"rgbd-holes{holes:g}",
                     (("sensors.rgbd.hole_probability", holes / 100.0),), holes_percent=holes)
        for holes in holes_percent]
    return settings


def sweep_trials(objects=PAPER_OBJECTS, frictions=PAPER_FRICTIONS, targets=NT_TARGETS):
    """(object, friction, target) triples of every setting (default: the paper-nt grid)."""
    return [(o, f, tuple(t)) for o in objects for f in frictions for t in targets]


def run_sweep(out, settings, trials, model_dir=None, executor_factory=None,
              progress: bool = True) -> list[dict]:
    """Runs every setting on `trials` into out/<setting.slug> (resuming), then writes
    out/robustness.json, .md and .png of every setting folder in `out` (`sweep_rows`).
    Returns those rows (one dict per setting)."""
    out = Path(out)
    if not settings:
        raise ValueError("no fault settings to run (every value list is empty)")
    if not trials:
        raise ValueError("no trials to run (no objects, frictions or targets)")
    executor_factory = executor_factory or make_executor
    for setting in settings:
        if progress:
            print(f"robustness: {setting.label}", flush=True)
        specs = [spec for o, f, t in trials
                 for spec in grid_specs(setting.system, (o,), (f,), (t,),
                                        overrides=setting.overrides)]
        evaluate(setting.system, "paper-nt", out / setting.slug, model_dir,
                 executor_factory(), progress, specs=specs, condition=setting.label)
    rows = sweep_rows(out, settings)
    write_sweep(out, rows)
    return rows


def sweep_rows(out, settings=()) -> list[dict]:
    """The rows of every setting folder in `out`: the default grid's settings (in its order)
    and `settings`, where their folder holds a finished evaluation; so a sweep run in parts
    (e.g. the LiDAR, then the RGB-D) tables all of them."""
    out = Path(out)
    known, rows = set(), []
    for setting in [*fault_settings(), *settings]:
        if setting.slug in known or not (out / setting.slug / EVALUATION_FILE).is_file():
            continue
        known.add(setting.slug)
        rows.append(setting_row(setting, out / setting.slug))
    return sorted(rows, key=lambda r: (r["system"] != "lidar", r["noise_cm"],
                                       r["dropout_percent"], r["holes_percent"]))


def setting_row(setting: FaultSetting, folder) -> dict:
    """The success counts and estimate quality of one finished setting folder."""
    summaries = [r.summary for r in TrialStore(folder).records().values()]
    n = len(summaries)
    paper = sum(paper_success(s) for s in summaries)
    true = sum(true_success(s) for s in summaries)
    rmse = [s.l_rmse for s in summaries if s.l_rmse == s.l_rmse]
    presence = [s.presence_accuracy for s in summaries
                if s.presence_accuracy == s.presence_accuracy]
    return {"label": setting.label, "system": setting.system, "folder": str(folder),
            "noise_cm": setting.noise_cm, "dropout_percent": setting.dropout_percent,
            "holes_percent": setting.holes_percent, "trials": n,
            "successes": paper, "successes_true": true,
            "success_rate": paper / n if n else float("nan"),
            "success_rate_true": true / n if n else float("nan"),
            "errors": sum(s.end_reason == "error" for s in summaries),
            "l_rmse_m": float(np.mean(rmse)) if rmse else float("nan"),
            "presence_accuracy": float(np.mean(presence)) if presence else float("nan"),
            "model": read_evaluation_info(folder).get("model", {})}


def _model_name(model: dict) -> str:
    sha = model.get("sha256", {}).get("cle", "")
    return f"`{model.get('model_dir', '?')}` (cle.pt sha256 {sha[:12] or '?'})"


def sweep_markdown(rows) -> str:
    """The table of `rows`, the goal's verdict beneath it."""
    lines = ["# Sensor-fault sweep", "",
             "Success of the CPM-driven robot per sensor setting, the paper's way (the "
             "estimated contact point reached the target; the controller stopped there) and "
             "by the true contact point.", "",
             "| setting | trials | success (paper) | success (true contact) | l̂ RMSE (cm) | "
             "presence acc. | errors |", "|---|---|---|---|---|---|---|"]
    for row in rows:
        lines.append(
            f"| {row['label']} | {row['trials']} | {row['successes']}/{row['trials']} = "
            f"{100 * row['success_rate']:.1f} % | {row['successes_true']}/{row['trials']} = "
            f"{100 * row['success_rate_true']:.1f} % | {100 * row['l_rmse_m']:.2f} | "
            f"{100 * row['presence_accuracy']:.1f} % | {row['errors']} |")
    models = list(dict.fromkeys(_model_name(r["model"]) for r in rows if r.get("model")))
    if models:
        lines[2] += " CPM: " + "; ".join(models) + "."
    goal = [r for r in rows if r["system"] == "lidar" and r["noise_cm"] == GOAL["noise_cm"]
            and r["dropout_percent"] == GOAL["dropout_percent"]]
    lines.append("")
    if goal:
        rate = goal[0]["success_rate"]
        verdict = "met" if rate >= GOAL["success_rate"] else "missed"
        lines.append(f"Goal (≥ {100 * GOAL['success_rate']:.0f} % at σ = 2 cm, 10 % dropout): "
                     f"{verdict}, {100 * rate:.1f} % over {goal[0]['trials']} trials.")
    else:
        lines.append("The goal's setting (σ = 2 cm, 10 % dropout) was not run.")
    lines += ["", "![success per setting](robustness.png)", ""]
    return "\n".join(lines)


def plot_sweep(rows, path) -> Path:
    """PNG: LiDAR success rate over σ × dropout as an annotated heat map (the paper's verdict),
    and the RGB-D success per hole share as bars (both verdicts)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    lidar = [r for r in rows if r["system"] == "lidar"]
    rgbd = [r for r in rows if r["system"] == "rgbd"]
    panels = (1 if lidar else 0) + (1 if rgbd else 0)
    figure = Figure(figsize=(5.5 * panels, 4.2), layout="constrained")
    axes = list(np.atleast_1d(figure.subplots(1, panels)))
    if lidar:
        ax = axes.pop(0)
        sigmas = sorted({r["noise_cm"] for r in lidar})
        drops = sorted({r["dropout_percent"] for r in lidar})
        grid = np.full((len(drops), len(sigmas)), np.nan)
        for r in lidar:
            grid[drops.index(r["dropout_percent"]), sigmas.index(r["noise_cm"])] = \
                100 * r["success_rate"]
        image = ax.imshow(grid, origin="lower", vmin=0, vmax=100, cmap="RdYlGn", aspect="auto")
        for i, j in np.ndindex(grid.shape):
            if np.isfinite(grid[i, j]):
                ax.text(j, i, f"{grid[i, j]:.0f} %", ha="center", va="center", fontsize=10)
        ax.set_xticks(range(len(sigmas)), [f"{s:g}" for s in sigmas])
        ax.set_yticks(range(len(drops)), [f"{d:g}" for d in drops])
        ax.set(xlabel="LiDAR range noise σ (cm)", ylabel="frame dropout (%)",
               title="LiDAR CPM success (paper's verdict)")
        figure.colorbar(image, ax=ax, label="success (%)")
    if rgbd:
        ax = axes.pop(0)
        holes = [r["holes_percent"] for r in rgbd]
        x = np.arange(len(holes))
        ax.bar(x - 0.2, [100 * r["success_rate"] for r in rgbd], 0.4, label="paper's verdict")
        ax.bar(x + 0.2, [100 * r["success_rate_true"] for r in rgbd], 0.4,
               label="true contact point")
        ax.set_xticks(x, [f"{h:g}" for h in holes])
        ax.set(xlabel="depth blocks lost to holes (%)", ylabel="success (%)", ylim=(0, 105),
               title="RGB-D CPM success")
        ax.legend(loc="lower left")
    return save_figure(figure, path)


def write_sweep(out, rows) -> Path:
    """out/robustness.json, robustness.md and robustness.png from `rows`."""
    out = Path(out)
    write_json(out / "robustness.json", rows)
    plot_sweep(rows, out / "robustness.png")
    write_text_atomic(out / "robustness.md", sweep_markdown(rows))
    return out / "robustness.md"
