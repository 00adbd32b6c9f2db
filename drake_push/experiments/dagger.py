"""On-policy data aggregation (DAgger) for the CPM: the current model drives while the skin is
logged as the truth, the windows of those pushes join the training set, and the CPM is trained
again on all of it (docs/index.md, "Learning on the robot's own pushes").

A CPM trained only on pushes that the skin drove never sees the descriptors of its own mistakes:
in the loop a small error turns the base, the object shifts on the bumper, and the windows drift
away from anything it was trained on (the ≈ 2 s swing of the estimate in `drake-push demo`).
Every trial of a CPM system already records the skin's label beside the descriptor
(`drake_push.experiments.trial`), so the robot's own pushes are training data as they are.

    drake-push dagger --out runs/dagger --rounds 2 \\
        --expert runs/repro/data/paper-train runs/fam/family-train \\
        --val runs/repro/data/paper-val runs/fam/family-val \\
        --campaign paper-train --campaign family-train:60

Round r = 1, 2, ... writes into OUT/round_r/, each step skipped when its output is there (a rerun
resumes; the campaign store skips finished trials):
    <campaign>/    the round's pushes: `system` with cpm.model_dir = the model of round r − 1
                   (round 1: `start_model`, default the shipped CPM), sensors varied as in the
                   training collection (`training_collection_specs`)
    windows.npz    training windows of the expert folders and of every round's pushes so far,
                   validation windows of the `val` folders (never pushes the learner drove)
    model/         the CPM trained on them
OUT/dagger.json and OUT/dagger.md hold one row per round: the in-loop figures of the model that
drove the round's pushes (on the training tasks: a learning curve, not a held-out result) and the
validation metrics of the model trained after it.
"""

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_push.experiments.campaign import run_campaign
from drake_push.experiments.dataset import build_dataset
from drake_push.experiments.evaluate import write_json
from drake_push.experiments.paper import PRESETS, preset_specs
from drake_push.experiments.reproduce import training_collection_specs
from drake_push.experiments.spec import with_overrides
from drake_push.experiments.store import load_campaign
from drake_push.io import write_text_atomic
from drake_push.perception.dataset import series_key


@dataclass
class RoundCampaign:
    """One campaign of every round: a preset and how many of its trials (0: all), spread evenly
    over the preset's order (paper-train:78 is every other trial, so every object and friction
    set keeps half its targets)."""

    preset: str
    limit: int = 0

    @staticmethod
    def parse(text: str) -> "RoundCampaign":
        """'PRESET' or 'PRESET:N' (N of its trials, spread evenly)."""
        preset, _, count = str(text).partition(":")
        if preset not in PRESETS:
            raise ValueError(f"dagger campaign {text!r}: unknown preset {preset!r}, expected one "
                             f"of {sorted(PRESETS)} (optionally ':N' for N of its trials)")
        if count and not (count.isdigit() and int(count) > 0):
            raise ValueError(f"dagger campaign {text!r}: the trial count after ':' must be a "
                             f"positive integer, got {count!r}")
        return RoundCampaign(preset, int(count) if count else 0)

    @property
    def name(self) -> str:
        return self.preset if not self.limit else f"{self.preset}-{self.limit}"


@dataclass
class DaggerPlan:
    """What `run_dagger` runs."""

    expert: list
    """Campaign folders of pushes the skin drove (e.g. paper-train, family-train)."""
    val: list
    """Campaign folders of the validation windows."""
    campaigns: list
    """RoundCampaign of every round."""
    rounds: int = 2
    system: str = "lidar_delivery"
    start_model: str | None = None
    """The model that drives round 1 (None: the shipped CPM)."""
    max_time: float | None = 150.0
    """Simulated time limit of the rounds' pushes (s; None: the preset's)."""
    training: object = None
    """TrainingConfig of every round (None: train's defaults)."""

    def validate(self) -> "DaggerPlan":
        if isinstance(self.rounds, bool) or not isinstance(self.rounds, int) or self.rounds < 1:
            raise ValueError(f"dagger rounds must be a positive integer, got {self.rounds!r}")
        if not self.campaigns:
            raise ValueError("dagger needs at least one --campaign for the rounds' pushes")
        for name, folders in (("expert", self.expert), ("val", self.val)):
            if not folders:
                raise ValueError(f"dagger needs at least one --{name} campaign folder")
            for folder in folders:
                if not Path(folder).is_dir():
                    raise ValueError(f"dagger --{name} folder {str(folder)!r} does not exist")
        if self.start_model is not None and not (Path(self.start_model) / "model.json").is_file():
            raise ValueError(f"dagger start model {str(self.start_model)!r} has no model.json")
        self.descriptor_key  # a start model of an unknown feature is a ValueError
        return self

    @property
    def descriptor_key(self) -> str:
        """The LiDAR series every round trains on: the start model's feature ('norm', the
        shipped CPM's, or 'end_x'), e.g. 'lidar_descriptor'."""
        feature = "norm"
        if self.start_model is not None:
            path = Path(self.start_model) / "model.json"
            try:
                feature = json.loads(path.read_text())["descriptor"].get("feature", "norm")
            except (OSError, ValueError, KeyError, AttributeError, TypeError) as error:
                raise ValueError(f"dagger start model {path} is unreadable: {error}") from None
        return series_key("lidar", feature)


@dataclass
class RoundResult:
    """The figures of one round."""

    round: int
    driver: str
    """The model folder that drove the round's pushes ('shipped' for the shipped CPM)."""
    in_loop: dict = field(default_factory=dict)
    """campaign name -> in_loop_figures of its pushes."""
    windows: dict = field(default_factory=dict)
    """Training / validation window counts of the round's dataset."""
    validation: dict = field(default_factory=dict)
    """The trained model's validation metrics (CLE RMSE, CTE and presence accuracy)."""
    wall_time_s: dict = field(default_factory=dict)


def in_loop_figures(summaries) -> dict:
    """Closed-loop figures of pushes where a CPM drove: trial count, the share whose true contact
    came within 5 cm / 7.5 cm of the target, the paper's verdict (the estimate), the RMS over
    trials of the in-loop l̂ RMSE against the skin's label and against the continuous truth
    (m), and the mean type accuracy. Trials with an error are counted apart."""
    done = [s for s in summaries if s.end_reason != "error"]

    def share(values):
        return float(np.mean(values)) if values else math.nan

    def rms(values):
        values = [v for v in values if math.isfinite(v)]
        return float(np.sqrt(np.mean(np.square(values)))) if values else math.nan

    return {"trials": len(done), "errors": len(summaries) - len(done),
            "true_5cm": share([bool(s.success) for s in done]),
            "true_7_5cm": share([bool(s.min_distance <= 0.075) for s in done]),
            "paper": share([bool(s.success_estimated) for s in done]),
            "l_rmse_m": rms([s.l_rmse for s in done]),
            "l_rmse_centre_m": rms([s.l_rmse_centre for s in done]),
            "type_accuracy": share([s.type_accuracy for s in done
                                    if math.isfinite(s.type_accuracy)])}


def round_specs(plan: DaggerPlan, campaign: RoundCampaign, folder: Path, driver) -> list:
    """The specs of one round campaign, driven by the model folder `driver` (None: shipped)."""
    specs = preset_specs(campaign.preset, plan.system, objects_dir=folder / "objects")
    if campaign.limit and campaign.limit < len(specs):
        index = np.unique(np.linspace(0, len(specs) - 1, campaign.limit).round().astype(int))
        specs = [specs[i] for i in index]
    specs = training_collection_specs(specs)
    overrides = []
    if driver is not None:
        overrides.append(("cpm.model_dir", str(Path(driver).resolve())))
    if plan.max_time is not None:
        overrides.append(("trial.max_time", float(plan.max_time)))
    return with_overrides(specs, overrides)


def _driver_name(driver, out: Path) -> str:
    """'shipped', a model folder relative to `out` (round_1/model) or the folder as given."""
    if driver is None:
        return "shipped"
    try:
        return str(Path(driver).resolve().relative_to(out.resolve()))
    except ValueError:
        return str(driver)


def _percent(value) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{100 * value:.1f} %"


def _cm(value) -> str:
    return "–" if value is None or not math.isfinite(value) else f"{100 * value:.2f}"


def rounds_markdown(results) -> str:
    """The rounds table: one row per round and campaign."""
    lines = ["| round | drove | campaign | trials | true ≤ 5 cm | true ≤ 7.5 cm | paper verdict "
             "| l̂ RMSE vs label (cm) | vs centre (cm) | type acc. | trained on (windows) "
             "| val CLE RMSE (cm) | val CTE acc. |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for result in results:
        val = result.validation
        for name, fig in result.in_loop.items():
            lines.append(
                f"| {result.round} | {result.driver} | {name} | {fig['trials']} "
                f"| {_percent(fig['true_5cm'])} | {_percent(fig['true_7_5cm'])} "
                f"| {_percent(fig['paper'])} | {_cm(fig['l_rmse_m'])} "
                f"| {_cm(fig['l_rmse_centre_m'])} | {_percent(fig['type_accuracy'])} "
                f"| {result.windows.get('train', '–')} | {_cm(val.get('cle_rmse_m', math.nan))} "
                f"| {_percent(val.get('cte_accuracy', math.nan))} |")
    return "\n".join(lines) + "\n"


def run_dagger(plan: DaggerPlan, out, executor_factory, progress: bool = True) -> list:
    """Runs (or resumes) the rounds of `plan` into `out`; returns the RoundResults and writes
    OUT/dagger.json and OUT/dagger.md after every step, so a crash loses at most the step it
    was in."""
    # lazy: checkpoint and training import torch (≈ 1 s); the CLI's parser imports this module
    from drake_push.perception.checkpoint import read_sidecar  # noqa: E402 (torch, see above)
    from drake_push.perception.training import TrainingConfig, train_from_dataset  # torch

    plan.validate()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    training = plan.training or TrainingConfig(progress=progress)
    results, driver, pushes = [], plan.start_model, []

    def save():
        write_json(out / "dagger.json", {"rounds": [dataclasses.asdict(r) for r in results],
                                         "system": plan.system,
                                         "campaigns": [c.name for c in plan.campaigns],
                                         "expert": [str(f) for f in plan.expert],
                                         "val": [str(f) for f in plan.val]})
        write_text_atomic(out / "dagger.md", "# DAgger rounds\n\n" + rounds_markdown(results))

    for number in range(1, plan.rounds + 1):
        folder = out / f"round_{number}"
        result = RoundResult(round=number, driver=_driver_name(driver, out))
        results.append(result)
        for campaign in plan.campaigns:
            target = folder / campaign.name
            start = time.perf_counter()
            run_campaign(round_specs(plan, campaign, target, driver), target,
                         executor_factory(), progress=progress)
            result.wall_time_s[f"push {campaign.name}"] = round(time.perf_counter() - start, 1)
            result.in_loop[campaign.name] = in_loop_figures(
                [summary for _, summary in load_campaign(target)])
            pushes.append(target)
            save()
        windows = folder / "windows.npz"
        start = time.perf_counter()
        if not windows.is_file():
            build_dataset([*plan.expert, *pushes], plan.val, windows,
                          descriptor_keys=(plan.descriptor_key,))
        model_dir = folder / "model"
        if not (model_dir / "model.json").is_file():
            train_from_dataset(windows, model_dir, plan.descriptor_key, training)
        result.wall_time_s["dataset + train"] = round(time.perf_counter() - start, 1)
        metadata = read_sidecar(model_dir)  # model.json: counts and metrics, no weights
        counts = metadata.get("data", {}).get("counts", {})
        result.windows = {split: counts.get(split, {}).get("windows") for split in ("train",
                                                                                    "val")}
        metrics = metadata.get("metrics", {})
        result.validation = {k: metrics.get(k) for k in ("cle_rmse_m", "cte_accuracy",
                                                         "presence_accuracy", "windows")}
        save()
        driver = model_dir
    return results
