"""Evaluation folders read for the report: one folder is one *condition* ("contact sensor",
"LiDAR TT", "LiDAR NT", "RGB-D NT", ...), named by the folder's evaluation.json ("condition")
or from its trials' systems and targets (`drake_push.experiments.paper.condition_of_specs`).
Two folders of one condition run with different CPM models (evaluation.json "model") are told
apart by the model's folder name, e.g. "LiDAR TT (lidar_family)"; the paper's figures are still
those of "LiDAR TT" (`Evaluation.paper_condition`). Folders of one model are told apart by
their systems, e.g. "contact sensor family test (tactile_family)", else by their `--override`s,
e.g. "LiDAR NT (cpm_dagger [rps.heading_lookahead=0.1])" (`_tell_apart`). No-contact
recordings (overrides `world.placement.*`) are skipped. Every trial file is read once, and only
the series the report uses (SERIES_KEYS).

Each evaluation also has a campaign, a sensor and a model (`group_of`), by which the report can
table its conditions in groups (`drake-push report --group-by`, GROUP_BY).
"""

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from drake_push.experiments.evaluate import EVALUATION_FILE, read_evaluation_info
from drake_push.experiments.paper import (
    PAPER_OBJECTS,
    campaign_target_set,
    condition_name,
    condition_of_specs,
    condition_sort_key,
    is_no_contact,
    target_set_of,
)
from drake_push.experiments.spec import TrialSpec, overrides_text
from drake_push.experiments.store import TrialStore, read_trial
from drake_push.experiments.summary import TrialSummary, paper_success, true_success
from drake_push.report.cells import shape_class, trial_cell

SERIES_KEYS = ("time", "base_pose", "object_pose", "contact", "contact_distance",
               "estimated_contact", "contact_centre", "contact_sigma")
"""The series the report reads (the rest of a trial file, e.g. taxels or clouds, is not
loaded)."""


@dataclass
class EvalTrial:
    """One finished trial of an evaluation folder: spec, summary and the series in
    SERIES_KEYS that the file holds (none for error trials)."""

    spec: TrialSpec
    summary: TrialSummary
    series: dict = field(default_factory=dict)
    path: Path | None = None

    @property
    def object(self) -> str:
        return self.cell[0]

    @property
    def friction(self) -> str:
        return self.cell[1]

    @property
    def target(self) -> tuple[float, float]:
        return self.spec.target

    @property
    def cell(self) -> tuple[str, str]:
        """(object, friction set name): `drake_push.report.tables.trial_cell`."""
        return trial_cell(self.spec)

    @property
    def cpm(self) -> bool:
        """A CPM drove (the series hold its estimate)."""
        return "estimated_contact" in self.series

    @property
    def error(self) -> bool:
        return self.summary.end_reason == "error"

    @property
    def success_paper(self) -> bool:
        return paper_success(self.summary)

    @property
    def success_true(self) -> bool:
        return true_success(self.summary)


@dataclass
class Evaluation:
    """The trials of one evaluation folder, its condition name and its evaluation.json."""

    condition: str
    folder: Path
    trials: list
    info: dict = field(default_factory=dict)
    skipped: int = 0
    """No-contact recordings skipped."""
    paper_condition: str = ""
    """The condition the folder names (evaluation.json or derived), by which the paper's
    published figures are looked up; `condition` adds the model where two folders share it.
    Empty: the same as `condition`."""

    def __post_init__(self):
        self.paper_condition = self.paper_condition or self.condition

    @property
    def slug(self) -> str:
        return slugify(self.condition)

    @property
    def campaign(self) -> str:
        """evaluation.json's campaign, else derived from the trials: "paper-tt" / "paper-nt"
        (the paper's objects on its TT / NT targets), "family-<split>" (family objects of
        OUT/objects/<split>/), else "custom"."""
        campaign = str(self.info.get("campaign") or "")
        if campaign:  # a preset, or a campaign YAML by its stem
            return Path(campaign).stem if campaign.endswith((".yaml", ".yml")) else campaign
        objects = [t.spec.object for t in self.trials]
        if all(shape_class(o) for o in objects):
            splits = {Path(o).parent.name for o in objects}
            return f"family-{splits.pop()}" if len(splits) == 1 else "family"
        target_set = target_set_of(t.target for t in self.trials)
        if target_set and all(Path(o).stem in PAPER_OBJECTS for o in objects):
            return f"paper-{target_set.lower()}"
        return "custom"

    @property
    def sensor(self) -> str:
        """The sensor(s) of the trials' systems ("LiDAR", "contact sensor", ...)."""
        return condition_name([t.spec.system for t in self.trials])

    @property
    def model(self) -> str:
        """The CPM model's folder name (evaluation.json "model"), with its parent's for a folder
        named only "model" as `drake-push dagger` writes them ("round_2/model"); "" without one
        (the skin, the geometric estimator, or a folder without evaluation.json)."""
        model = self.info.get("model") or {}
        folder = Path(str(model.get("model_dir", ""))) if isinstance(model, dict) else Path()
        if folder.name == "model" and folder.parent.name:
            return f"{folder.parent.name}/{folder.name}"
        return folder.name

    @property
    def system(self) -> str:
        """The system the trials ran (evaluation.json "system", else the trials' own, joined
        by "+" if they differ), e.g. "tactile_family"."""
        system = self.info.get("system")
        if system:
            return str(system)
        return "+".join(sorted({str(t.spec.system) for t in self.trials}))

    @property
    def overrides(self) -> tuple:
        """The (path, value) overrides every trial was run with (`drake-push evaluate
        --override`); () for none. The model folder (`--model`) is `model`'s, not here."""
        shared = None
        for trial in self.trials:
            pairs = [o for o in trial.spec.overrides if o[0] != "cpm.model_dir"]
            shared = pairs if shared is None else [o for o in shared if o in pairs]
        return tuple(shared or ())

    @property
    def model_digest(self) -> str:
        """8 hex digits of the model files' sha256 (evaluation.json), and of the σ_l
        calibration where the record has it (the same networks calibrated otherwise by
        `drake-push calibrate` are another model); "" without digests."""
        model = self.info.get("model") or {}
        digests = model.get("sha256") if isinstance(model, dict) else None
        if not digests:
            return ""
        keyed = {"sha256": digests, "uncertainty": model["uncertainty"]} \
            if "uncertainty" in model else digests  # the digest of older records unchanged
        return hashlib.sha256(json.dumps(keyed, sort_keys=True).encode()).hexdigest()[:8]


GROUP_BY = ("none", "campaign", "sensor", "model")
"""What the report's tables can be grouped by: one table per campaign (e.g. paper-tt,
family-novel), per sensor or per CPM model, each with the rows and columns of its own
conditions; "none": one table of every condition."""


def group_of(evaluation: Evaluation, by: str) -> str:
    """The group of `evaluation` when grouping `by` (GROUP_BY): its campaign, sensor or model
    ("no CPM model" without one); "" for "none". ValueError for another `by`."""
    if by not in GROUP_BY:
        raise ValueError(f"group_by must be one of {list(GROUP_BY)}, got {by!r}")
    if by == "none":
        return ""
    if by == "model":
        return evaluation.model or "no CPM model"
    return getattr(evaluation, by)


def grouped(evaluations, by: str = "none") -> list[tuple[str, list]]:
    """[(group, its evaluations)] in the order the groups first appear among `evaluations`
    (one ("", all) for "none")."""
    groups = {}
    for evaluation in evaluations:
        groups.setdefault(group_of(evaluation, by), []).append(evaluation)
    return list(groups.items())


def slugify(text: str) -> str:
    """File-name form of a condition: "RGB-D NT" -> "rgb_d_nt"."""
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_") or "condition"


def _read_trial(path: Path):
    """(spec, summary, series) of a trial file, reading only SERIES_KEYS; None if unreadable."""
    try:
        spec, result = read_trial(path, keys=SERIES_KEYS)
    except ValueError:
        return None
    return spec, result.summary, result.series


def load_evaluation(folder) -> Evaluation:
    """The finished trials of the evaluation folder (those TrialStore.records() lists, without
    the no-contact recordings, with the series SERIES_KEYS), sorted by object, friction,
    target, seed. Without evaluation.json a family campaign's condition names its split (e.g.
    "LiDAR family test"). ValueError naming the folder if it does not exist or has no finished
    trials."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"evaluation folder {str(folder)!r} does not exist")
    info = read_evaluation_info(folder)
    trials, skipped = [], 0
    for record in TrialStore(folder).records().values():
        if is_no_contact(record.spec):
            skipped += 1
            continue
        read = _read_trial(record.path)
        if read is None:
            continue  # replaced or damaged since it was listed
        trials.append(EvalTrial(spec=record.spec, summary=record.summary, series=read[2],
                                path=record.path))
    if not trials:
        raise ValueError(f"evaluation folder {str(folder)!r} has no finished trials"
                         + (f" (only {skipped} no-contact recordings)" if skipped else ""))
    trials.sort(key=lambda t: (t.object, t.friction, t.target, t.spec.seed, t.spec.key))
    condition = str(info.get("condition") or condition_of_specs(t.spec for t in trials))
    evaluation = Evaluation(condition=condition, folder=folder, trials=trials, info=info,
                            skipped=skipped)
    if not info.get("condition") and evaluation.campaign.startswith("family-"):
        # e.g. "contact sensor family val", not the paper's "contact sensor" (TT) baseline
        evaluation.condition = evaluation.paper_condition = condition_name(
            [t.spec.system for t in trials], campaign_target_set(evaluation.campaign))
    return evaluation


def _tell_apart(evaluations) -> None:
    """Renames evaluations of one condition after the first of these that differs between
    them all: their models ("LiDAR TT (lidar_family)"), the models with their digests (folder
    names that agree), their systems ("contact sensor family test (tactile_family)"), the
    models with their overrides ("LiDAR NT (cpm_dagger [rps.heading_lookahead=0.2])"), and
    system, model and overrides together. ValueError naming two folders if none does."""
    def distinct(names):
        return all(names) and len(set(names)) == len(names)

    def with_digest(e):
        return f"{e.model} {e.model_digest}".strip() if e.model_digest else ""

    namings = (
        lambda e: e.model,
        with_digest,
        lambda e: e.system,
        lambda e: (e.model + overrides_text(e.overrides)).strip() or "no overrides",
        lambda e: " ".join(filter(None, (e.system, with_digest(e) or e.model)))
        + overrides_text(e.overrides),
    )
    for naming in namings:
        names = [naming(e) for e in evaluations]
        if distinct(names):
            break
    else:
        first, second = _first_twins(evaluations, names)
        raise ValueError(f"evaluation folders {str(first.folder)!r} and {str(second.folder)!r} "
                         f"are both the condition {first.condition!r} with the same system, "
                         f"model and overrides; give one folder per condition (or set "
                         f"\"condition\" in their {EVALUATION_FILE})")
    for evaluation, name in zip(evaluations, names):
        evaluation.condition = f"{evaluation.paper_condition} ({name})"


def _first_twins(evaluations, names):
    """The first two evaluations whose `names` agree (the first two if none does)."""
    seen = {}
    for evaluation, name in zip(evaluations, names):
        if name in seen:
            return seen[name], evaluation
        seen[name] = evaluation
    return evaluations[0], evaluations[1]


def load_evaluations(folders) -> list[Evaluation]:
    """`load_evaluation` of each folder, in condition order (`condition_sort_key` of the
    paper's condition, then the name). Folders of one condition are told apart by their CPM
    models (`Evaluation.model`), systems (`Evaluation.system`) or overrides
    (`Evaluation.overrides`), as `_tell_apart` says; ValueError if no folder is given or two
    folders of one condition have the same system, model and overrides (naming both)."""
    folders = list(folders)
    if not folders:
        raise ValueError("the report needs at least one evaluation folder")
    by_condition = {}
    for folder in folders:
        evaluation = load_evaluation(folder)
        by_condition.setdefault(evaluation.condition, []).append(evaluation)
    for same in by_condition.values():
        if len(same) > 1:
            _tell_apart(same)
    evaluations = [e for same in by_condition.values() for e in same]
    return sorted(evaluations, key=lambda e: (condition_sort_key(e.paper_condition),
                                              e.condition))
