"""The paper's whole pipeline in one folder (`drake-push reproduce --out DIR [--quick]`), each
step skipped when its output is there:

    DIR/data/paper-train, DIR/data/paper-val   collect: tactile RPS recording the LiDAR (noise and
                                                dropout varied, see training_collection_specs)
                                                and, on paper-val, the RGB-D camera
    DIR/data/windows.npz                        the CPM's training windows
    DIR/model                                   the trained CPM (drake-push train's defaults)
    DIR/eval/<condition>                        LiDAR TT, LiDAR NT, RGB-D NT with DIR/model
    DIR/report                                  report.md and its figures
    DIR/reproduce.json                          each step's wall time, the command, the machine

The contact-sensor row is the 144 TT pushes of the collection itself (the `tactile_record`
system is the tactile RPS with the sensors recorded beside it), so it is not simulated twice.
`--quick` runs the same steps on a small subset (the box, μ1, a few near targets, 60 s trials,
5 training epochs) in a few minutes; the tests run it. `--override PATH=VALUE` sets a
SystemConfig field in every trial of every step (e.g. `sensors.lidar.backend=raycast`: the whole
pipeline with the cast LiDAR); without it the paper's pipeline runs exactly as shipped.
`--precision bfloat16` trains the CPM with bfloat16 forward passes (`TrainingConfig.precision`).
"""

import dataclasses
import json
import shlex
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from drake_push.experiments.campaign import check_specs, run_campaign
from drake_push.experiments.dataset import build_dataset
from drake_push.experiments.evaluate import evaluate, machine_info, write_condition, write_json
from drake_push.experiments.executors import make_executor
from drake_push.experiments.paper import CONTACT_SENSOR, preset_specs
from drake_push.experiments.spec import grid_specs, with_overrides
from drake_push.report.markdown import write_report

EVALUATED = (("LiDAR TT", "lidar", "paper-tt"), ("LiDAR NT", "lidar", "paper-nt"),
             ("RGB-D NT", "rgbd", "paper-nt"))
"""(condition, system, campaign) that `reproduce` evaluates with its trained model."""


@dataclass
class ReproducePlan:
    """What `reproduce` runs: the specs of each campaign and the training settings."""

    train_specs: list
    val_specs: list
    eval_specs: dict
    """condition -> specs"""
    epochs: int = 200
    quick: bool = False


QUICK_TARGETS = {"paper-train": ((1.0, 0.0), (1.0, 0.5), (1.0, -0.5)),
                 "paper-val": ((1.0, 0.25),), "paper-tt": ((1.0, 0.0), (1.0, 0.5)),
                 "paper-nt": ((1.0, -0.5), (1.2, 0.0))}
"""--quick: the box, μ1 and these near targets, 60 s trials, 5 epochs."""
QUICK_MAX_TIME = 60.0
QUICK_EPOCHS = 5


TRAIN_LIDAR_NOISE = (0.01, 0.02, 0.03)
"""LiDAR range noise σ (m) of the training collection, in turn over its trials."""
TRAIN_LIDAR_DROPOUT = (0.0, 0.1)
"""LiDAR frame dropout probability of the training collection, in turn every 3 trials."""


def training_collection_specs(specs) -> list:
    """paper-train as `reproduce` collects it. Only the LiDAR is recorded: the CPM trains on
    LiDAR windows alone and the RGB-D descriptor is judged on paper-val, so rendering the camera
    for the training pushes would cost a third of the collection for nothing. The LiDAR's range
    noise cycles through TRAIN_LIDAR_NOISE and its frame dropout through TRAIN_LIDAR_DROPOUT, each
    trial with its own noise seed, so the CPM sees the sensor faults it must tolerate; the skin,
    which drives, is unaffected. paper-val keeps the default sensors (σ = 1 cm, no dropout)."""
    varied = []
    for i, spec in enumerate(specs):
        noise = TRAIN_LIDAR_NOISE[i % len(TRAIN_LIDAR_NOISE)]
        dropout = TRAIN_LIDAR_DROPOUT[(i // len(TRAIN_LIDAR_NOISE)) % len(TRAIN_LIDAR_DROPOUT)]
        varied.append((("sensors.rgbd_enabled", False), ("sensors.lidar.range_noise", noise),
                       ("sensors.lidar.dropout_probability", dropout), ("sensors.lidar.seed", i)))
    return [dataclasses.replace(spec, overrides=extra + spec.overrides)
            for spec, extra in zip(specs, varied)]


def make_plan(quick: bool = False, overrides=()) -> ReproducePlan:
    """The full paper pipeline, or the --quick subset of it; `overrides` ((dotted.path, value)
    pairs) are appended to every trial's, so they win over the plan's own."""
    def specs(campaign, system=None):
        if not quick:
            return preset_specs(campaign, system)
        first = preset_specs(campaign, system)[0]
        return grid_specs(first.system, ("box",), ("mu1",), QUICK_TARGETS[campaign],
                          overrides=(("trial.max_time", QUICK_MAX_TIME),))

    return ReproducePlan(
        train_specs=with_overrides(training_collection_specs(specs("paper-train")), overrides),
        val_specs=with_overrides(specs("paper-val"), overrides),
        eval_specs={condition: with_overrides(specs(campaign, system), overrides)
                    for condition, system, campaign in EVALUATED},
        epochs=QUICK_EPOCHS if quick else 200, quick=quick)


def reproduce(out, quick: bool = False, executor_name: str = "process",
              workers: int | None = None, progress: bool = True, overrides=(),
              precision: str = "float32") -> dict:
    """Runs (or resumes) the whole pipeline into the folder `out`, `overrides` in every trial
    (checked before anything runs: a bad one is a ValueError naming the trial), the CPM
    trained in `precision` (`TrainingConfig.precision`); returns reproduce.json's content
    (per-step wall times in s)."""
    # lazy: training imports torch (≈ 1 s); the other commands of the CLI import this module
    from drake_push.perception.training import TrainingConfig, train_from_dataset

    overrides = tuple(overrides)
    plan = make_plan(quick, overrides)
    training = TrainingConfig(epochs=plan.epochs, progress=progress,
                              precision=precision).validate()
    if overrides:
        check_specs([*plan.train_specs, *plan.val_specs,
                     *(s for specs in plan.eval_specs.values() for s in specs)])
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    log_path = out / "reproduce.json"
    log = {"command": shlex.join(["drake-push", *sys.argv[1:]]), "quick": quick,
           "machine": machine_info(), "steps": {}}
    if overrides:
        log["overrides"] = [[path, value] for path, value in overrides]
    if precision != "float32":
        log["precision"] = precision
    if log_path.is_file():
        try:
            log["steps"] = json.loads(log_path.read_text()).get("steps", {})
        except ValueError:
            pass

    def step(name, function):
        print(f"reproduce: {name}", flush=True)
        start = time.perf_counter()
        result = function()
        log["steps"][name] = round(log["steps"].get(name, 0.0) + time.perf_counter() - start, 1)
        log["total_s"] = round(sum(log["steps"].values()), 1)
        write_json(log_path, log)
        return result

    def executor():
        return make_executor(executor_name, workers)

    data = out / "data"
    for name, specs in (("paper-train", plan.train_specs), ("paper-val", plan.val_specs)):
        step(f"collect {name}", lambda specs=specs, name=name: run_campaign(
            specs, data / name, executor(), progress=progress))
    write_condition(data / "paper-train", CONTACT_SENSOR, system="tactile_record",
                    campaign="paper-tt", note="the TT pushes of the collection")
    windows = data / "windows.npz"
    if not windows.is_file():
        step("dataset", lambda: build_dataset([data / "paper-train"], [data / "paper-val"],
                                              windows))
    model_dir = out / "model"
    if not (model_dir / "model.json").is_file():
        step("train", lambda: train_from_dataset(windows, model_dir, "lidar", training))
    folders = [data / "paper-train"]
    for condition, system, campaign in EVALUATED:
        folder = out / "eval" / condition.lower().replace(" ", "-")
        folders.append(folder)
        step(f"evaluate {condition}", lambda c=condition, s=system, k=campaign, f=folder:
             evaluate(s, k, f, model_dir, executor(), progress, specs=plan.eval_specs[c],
                      command=log["command"]))
    step("report", lambda: write_report(folders, out / "report"))
    return log
