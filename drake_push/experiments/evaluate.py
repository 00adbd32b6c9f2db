"""One condition of the paper's evaluation: a system on a test campaign, recorded.

`evaluate` runs a system on a preset (or given specs) with the campaign runner, so it resumes
where it stopped, and writes DIR/evaluation.json beside the trials: the condition's name (e.g.
"LiDAR NT", `drake_push.experiments.paper.condition_name`), the system, the campaign, the model
and its files' sha256 (a folder refuses trials of another model), the wall time and the
machine. All of it strict JSON.
"""

import importlib.metadata
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path

from drake_push.control.uncertainty import StopRule
from drake_push.experiments.campaign import check_specs, run_campaign
from drake_push.experiments.paper import (
    PRESETS,
    campaign_target_set,
    condition_name,
    preset_specs,
    variant_name,
)
from drake_push.experiments.spec import with_overrides
from drake_push.io import write_text_atomic
from drake_push.io.strict_json import dumps
from drake_push.station.config import load_system_config
from drake_push.station.overrides import apply_overrides

EVALUATION_FILE = "evaluation.json"


def read_evaluation_info(folder) -> dict:
    """The folder's evaluation.json ({} without one); ValueError naming it if it is not a JSON
    object."""
    path = Path(folder) / EVALUATION_FILE
    if not path.is_file():
        return {}
    try:
        info = json.loads(path.read_text())
    except ValueError as error:
        raise ValueError(f"{path} is not valid JSON: {error}") from None
    if not isinstance(info, dict):
        raise ValueError(f"{path} must hold a JSON object, got {type(info).__name__}")
    return info


def machine_info() -> dict:
    """What ran it: host CPU count and memory, OS, Python, Drake and torch versions."""
    info = {"cpus": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version()}
    try:
        with open("/proc/meminfo") as file:
            kib = int(file.readline().split()[1])
        info["memory_gib"] = round(kib / 2 ** 20, 1)
    except (OSError, ValueError, IndexError):
        pass
    for package in ("drake", "torch"):
        try:
            info[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            pass
    return info


def _model_files(config) -> dict:
    """{'model_dir': str, 'sha256': {file: digest}} of a CPM system's model (its sidecar's
    digests, so the .pt files are not read twice), with 'uncertainty' (the sidecar's: method,
    σ floor and factors) for a model with σ_l; {} for a system without a CPM."""
    if config.contact_source == "tactile" or not config.cpm.uses_model:
        return {}
    # lazy: the checkpoint module imports torch (≈ 1 s), which skin-only evaluations never need
    from drake_push.perception.checkpoint import read_sidecar

    model_dir = config.cpm.resolved_model_dir()
    sidecar = read_sidecar(model_dir)
    files = sidecar.get("files", {})
    record = {"model_dir": str(model_dir),
              "sha256": {name: entry.get("sha256") for name, entry in sorted(files.items())}}
    if "uncertainty" in sidecar:
        record["uncertainty"] = sidecar["uncertainty"]
    return record


def _check_same_model(out: Path, previous: dict, model: dict) -> None:
    """Refuses to add trials of `model` to a folder whose evaluation.json (`previous`) names
    another model, or the same networks with another σ_l calibration."""
    before = (previous.get("model") or {}).get("sha256")
    if model and before and before != model["sha256"]:
        raise ValueError(f"{out} holds trials of another CPM model (sha256 {before}) than "
                         f"{model['model_dir']} ({model['sha256']}); evaluate into a new folder")
    # the same networks with another σ_l calibration (`drake-push calibrate`) push otherwise;
    # folders written before evaluation.json recorded it are not checked
    calibrated = (previous.get("model") or {}).get("uncertainty")
    if model and calibrated is not None and calibrated != model.get("uncertainty"):
        raise ValueError(f"{out} holds trials of {model['model_dir']} with another σ_l "
                         f"calibration ({calibrated}) than now ({model.get('uncertainty')}); "
                         f"evaluate into a new folder")


def write_json(path, value) -> Path:
    """Writes `value` as indented strict JSON (NaN as null) to `path` atomically."""
    return write_text_atomic(path, dumps(value, indent=2) + "\n")


def evaluated_config(system: str, model_dir=None, overrides=()):
    """(the SystemConfig every trial runs, the overrides that make it from `system`): the
    system's config with `overrides` and, with `model_dir`, the CPM folder's override; what
    evaluation.json records (model, condition) is read from this config."""
    config = load_system_config(system)
    overrides = list(overrides)
    if model_dir is not None:
        if config.contact_source == "tactile":
            raise ValueError(f"system {system!r} is driven by the skin and has no CPM; "
                             f"--model applies to the lidar and rgbd systems")
        overrides.append(("cpm.model_dir", str(Path(model_dir).resolve())))
    return apply_overrides(config, overrides), overrides


def evaluate(system: str, campaign: str, out, model_dir=None, executor=None,
             progress: bool = True, overrides=(), retry_errors: bool = False,
             specs=None, command: str | None = None, condition: str | None = None):
    """Runs `system` on the preset `campaign` (or the given `specs`) into the folder `out`,
    with the CPM of `model_dir` (default: the system's), and writes out/evaluation.json
    (`condition` names it; default `condition_name`). Returns the campaign's CampaignReport."""
    if campaign not in PRESETS and specs is None:
        raise ValueError(f"unknown campaign {campaign!r}: expected one of {sorted(PRESETS)}")
    config, overrides = evaluated_config(system, model_dir, overrides)
    model = _model_files(config)
    out = Path(out)
    previous = read_evaluation_info(out)
    _check_same_model(out, previous, model)
    specs = with_overrides(preset_specs(campaign, system, objects_dir=Path(out) / "objects")
                           if specs is None else specs,
                           overrides)
    check_specs(specs)   # a bad override value is one error here, not an error in every trial
    start = time.perf_counter()
    report = run_campaign(specs, out, executor, progress=progress, retry_errors=retry_errors)
    wall = time.perf_counter() - start
    variant = variant_name(config.contact_source, config.cpm.estimator,
                           config.rps.stop != StopRule(), config.rps.uncertainty.enabled)
    record = {"condition": condition or condition_name(variant, campaign_target_set(campaign)),
              "system": system,
              "contact_source": config.contact_source, "campaign": campaign,
              "trials": report.total, "finished": report.finished,
              "successes": report.successes, "errors": report.errors, "model": model,
              "wall_time_s": round(previous.get("wall_time_s", 0.0) + wall, 1),
              "machine": machine_info(),
              "command": command or shlex.join(["drake-push", *sys.argv[1:]])}
    write_json(out / EVALUATION_FILE, record)
    return report


def write_condition(folder, condition: str, **fields) -> Path:
    """Writes folder/evaluation.json naming its trials' condition (for a folder that
    `evaluate` did not write, e.g. the collection whose tactile pushes are the contact-sensor
    row)."""
    return write_json(Path(folder) / EVALUATION_FILE, {"condition": condition, **fields})
