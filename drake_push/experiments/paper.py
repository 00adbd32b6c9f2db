"""The paper's campaigns (docs/paper.md §5.3, §5.5) and published numbers (§5.6), and the
names of conditions.

Presets (objects box, cylinder, nonuniform_box; frictions mu1, mu2):
  paper-train  3 × 2 × the 24 TT targets with system `tactile_record`, plus the 12 NO_CONTACT
               trials below = 156.
  paper-val    3 × 2 × the 6 validation targets (±3, ±3), (0, ±3), system `tactile_record` = 36.
  paper-tt     3 × 2 × 24 TT targets = 144, system chosen by the user.
  paper-nt     3 × 2 × 12 NT targets = 72, system chosen by the user.
  paper-near-val  3 × 2 × the 8 NEAR_VAL_TARGETS = 48, system chosen by the user: the
               controller's tuning split near the robot, where the TT grid's misses lie.

Family presets (docs/family.md): trials on the procedural object family, each on its own object
(written into the campaign folder's `objects/<split>/` before the trials start) with its own
sampled friction pair, towards a target drawn over the whole ring of radius 1–3 m:
  family-train  FAMILY_SIZES["train"] trials, system `tactile_record` (training data).
  family-val    FAMILY_SIZES["val"] trials, system `tactile_record` (validation data).
  family-test   FAMILY_SIZES["test"] trials on new objects of the training classes, any system.
  family-novel  FAMILY_SIZES["novel"] trials on the held-out shape classes only (t_shape and
                triangular_prism, never in training or validation), any system. Never tune on
                it: report it once per model.

No-contact trials ("driving away from the object"): before the first contact the RPS is in
APPROACH and creeps straight ahead whatever the target, so no target can make the base turn away
from an object placed in front of it. Instead the object stands beside the robot's path: for each
object × friction × side, `world.placement.lateral` = ±1.0 m (object centre 1 m to the side; the
bumper spans ±0.30 m) and `world.placement.gap` = 0.5 m, target (-2, 0) behind the robot, for 60 s
(`trial.max_time`): the base creeps 0.6 m ahead beside the object, which the bumper never touches
and which stays outside the ROI (|y| < 0.30 m), so a longer trial would only repeat its windows.

Near validation targets (not published): 8 points on the ring of radius 1.25 m at 22.5° + k·45°
(rounded to the mm), between the TT grid's near targets (1 m and 1.41 m away) and none of its or
the NT ring's: paper-val's targets are all 3–4.2 m away, and the controller's settings that
matter near the target (docs/index.md, "Realigning near the target") are tuned on these,
never on paper-tt or paper-nt. No CPM is trained or validated on them.

NT targets (not published): 12 points on the ring of radius 2.5 m at 30° steps from +x (rounded to
the mm): none is a TT or validation target, all lie within the TT range of distances (1-2.83 m).

A *condition* is what one evaluation folder holds (e.g. "LiDAR NT": a sensor on a target set);
`condition_name` is the one place that names it.
"""

import math
from pathlib import Path

from drake_push.experiments.spec import TrialSpec, grid_specs
from drake_push.sim.family_io import family_specs

PAPER_OBJECTS = ("box", "cylinder", "nonuniform_box")
PAPER_FRICTIONS = ("mu1", "mu2")
TT_TARGETS = tuple((float(x), float(y)) for x in range(-2, 3) for y in range(-2, 3)
                   if (x, y) != (0, 0))
"""The paper's 24 training/test targets: {-2, ..., 2}² m without the origin."""
VAL_TARGETS = ((3.0, 3.0), (3.0, -3.0), (-3.0, 3.0), (-3.0, -3.0), (0.0, 3.0), (0.0, -3.0))
"""The paper's 6 validation targets (m)."""


def ring_targets(radius: float, angles_deg) -> tuple:
    """Targets (m) on the circle of `radius` (m) round the start at `angles_deg` (° from +x),
    rounded to the mm (+ 0.0 turns -0.0 into 0.0)."""
    return tuple((round(radius * math.cos(math.radians(a)), 3) + 0.0,
                  round(radius * math.sin(math.radians(a)), 3) + 0.0) for a in angles_deg)


NT_RADIUS = 2.5
NT_TARGETS = ring_targets(NT_RADIUS, range(0, 360, 30))
"""12 new targets (m): the ring of radius 2.5 m at 30° steps from +x (our choice)."""
NEAR_VAL_RADIUS = 1.25
NEAR_VAL_TARGETS = ring_targets(NEAR_VAL_RADIUS, (22.5 + 45 * k for k in range(8)))
"""8 near validation targets (m): the ring of radius 1.25 m at 22.5° + k·45° (our choice)."""
TARGET_SETS = {"tt": TT_TARGETS, "val": VAL_TARGETS, "nt": NT_TARGETS,
               "near-val": NEAR_VAL_TARGETS}

RECORD_SYSTEM = "tactile_record"
"""The system of the data-collection presets: tactile RPS while LiDAR/RGB-D are recorded."""
NO_CONTACT_TARGET = (-2.0, 0.0)
NO_CONTACT_MAX_TIME = 60.0
NO_CONTACT_PLACEMENTS = ((("world.placement.lateral", 1.0), ("world.placement.gap", 0.5),
                          ("trial.max_time", NO_CONTACT_MAX_TIME)),
                         (("world.placement.lateral", -1.0), ("world.placement.gap", 0.5),
                          ("trial.max_time", NO_CONTACT_MAX_TIME)))
"""Overrides of the 12 no-contact trials: the object 1 m to either side of the path."""

PRESETS = {
    "paper-train": "training set: 3 objects x mu1, mu2 x 24 TT targets + 12 no-contact = 156 "
                   f"(system {RECORD_SYSTEM})",
    "paper-val": f"validation set: 3 objects x mu1, mu2 x 6 targets = 36 (system {RECORD_SYSTEM})",
    "paper-tt": "test on the training targets: 3 objects x mu1, mu2 x 24 TT targets = 144",
    "paper-nt": "test on new targets: 3 objects x mu1, mu2 x 12 NT targets = 72",
    "paper-near-val": "controller tuning near the robot: 3 objects x mu1, mu2 x 8 targets "
                      "1.25 m away = 48",
}
FAMILY_SIZES = {"train": 240, "val": 48, "test": 48, "novel": 48}
"""Trials (= objects) of each family split."""
FAMILY_SEED = 0
"""The seed of the family presets' objects, frictions and targets (each split its own stream)."""
PRESETS.update({
    f"family-{split}": f"object family, {split} split: {n} objects of "
                       + ("the held-out classes" if split == "novel" else "the training classes")
                       + ", ring targets" + (f" (system {RECORD_SYSTEM})" if split in
                                             ("train", "val") else "")
    for split, n in FAMILY_SIZES.items()})
_PRESET_NEEDS_SYSTEM = ("paper-tt", "paper-nt", "paper-near-val", "family-test", "family-novel")

CONTACT_SENSOR = "contact sensor"
"""The condition of the skin on the TT targets, the paper's baseline."""
CONDITION_ORDER = (CONTACT_SENSOR, "LiDAR TT", "LiDAR NT", "RGB-D NT")
"""Table order of the paper's conditions; any others follow alphabetically."""
CAMPAIGN_TARGET_SETS = {"paper-tt": "TT", "paper-nt": "NT", "paper-val": "val",
                        "paper-near-val": "near val",
                        "paper-train": "train", "family-train": "family train",
                        "family-val": "family val", "family-test": "family test",
                        "family-novel": "family novel"}
"""The target-set suffix of a condition run on each preset."""
PAPER_COLUMNS = tuple((o, f) for o in PAPER_OBJECTS for f in PAPER_FRICTIONS)
"""The (object, friction) cells of the paper's success table, in its column order."""
OBJECT_LABELS = {"box": "Box", "cylinder": "Cyl", "nonuniform_box": "NonU"}
OBJECT_TITLES = {"box": "box", "cylinder": "cylinder", "nonuniform_box": "non-uniform box"}
FRICTION_LABELS = {"mu1": "μ1", "mu2": "μ2"}


def _published_cells(*counts):
    return dict(zip(PAPER_COLUMNS, counts))


PUBLISHED = {
    "success": {
        CONTACT_SENSOR: {"cells": _published_cells((23, 24), (24, 24), (19, 24), (19, 24),
                                                   (19, 24), (23, 24)),
                         "total_percent": 88.19},
        "LiDAR TT": {"cells": _published_cells((24, 24), (24, 24), (22, 24), (22, 24),
                                               (22, 24), (24, 24)),
                     "total_percent": 95.83},
        "LiDAR NT": {"cells": _published_cells((12, 12), (12, 12), (11, 12), (11, 12),
                                               (11, 12), (12, 12)),
                     "total_percent": 95.83},
        "RGB-D NT": {"cells": {}, "total_percent": 86.11},
    },
    "type_accuracy_percent": {"LiDAR TT": 89.39, "LiDAR NT": 90.15, "RGB-D NT": 51.95},
    "presence_accuracy_percent": {"RGB-D NT": 92.79},
}
"""The paper's published figures (docs/paper.md §5.6): successes per (object, friction) cell and
the total success rate per condition (RGB-D NT: total only), the CTE (contact type) accuracy of
the CPM conditions and the RGB-D contact-presence accuracy, in %."""


def no_contact_specs(system: str = RECORD_SYSTEM) -> list[TrialSpec]:
    """The 12 no-contact trials of paper-train (see the module docstring)."""
    return [TrialSpec(system, o, f, NO_CONTACT_TARGET, 0, placement)
            for o in PAPER_OBJECTS for f in PAPER_FRICTIONS for placement in NO_CONTACT_PLACEMENTS]


def family_preset_specs(split: str, system: str, objects_dir) -> list[TrialSpec]:
    """The specs of the family preset of `split`, its objects written to `objects_dir/<split>/`
    (deterministic: rerunning rewrites the same files)."""
    return [TrialSpec(system, trial.object_path, trial.friction, trial.target, 0, ())
            for trial in family_specs(split, FAMILY_SIZES[split], FAMILY_SEED, objects_dir)]


def preset_specs(name: str, system: str | None = None, objects_dir=None) -> list[TrialSpec]:
    """The specs of the named preset (PRESETS). paper-train/paper-val and family-train/family-val
    default to the system `tactile_record`; the test presets need `system`. The family presets
    write their objects into `objects_dir` (the campaign folder's `objects/`). The system is
    not loaded here."""
    if name not in PRESETS:
        raise ValueError(f"unknown campaign {name!r}: expected one of {sorted(PRESETS)} or a "
                         "campaign YAML file")
    if system is None:
        if name in _PRESET_NEEDS_SYSTEM:
            raise ValueError(f"campaign {name!r} needs a system (--system), e.g. lidar")
        system = RECORD_SYSTEM
    if name.startswith("family-"):
        if objects_dir is None:
            raise ValueError(f"campaign {name!r} writes its objects into a folder: give "
                             "objects_dir (the CLI uses OUT/objects)")
        return family_preset_specs(name.removeprefix("family-"), system, objects_dir)
    if name == "paper-train":
        return (grid_specs(system, PAPER_OBJECTS, PAPER_FRICTIONS, TT_TARGETS)
                + no_contact_specs(system))
    return grid_specs(system, PAPER_OBJECTS, PAPER_FRICTIONS,
                      TARGET_SETS[name.removeprefix("paper-")])



def sensor_label(system: str) -> str:
    """The sensor of a system name or contact source: "contact sensor" (tactile*), "LiDAR",
    "RGB-D", else the system's name. A LiDAR or RGB-D name that says "geometric" gains
    " geometric" (the model-free estimator drove), one that says "sigma" gains " σ-stop" (the
    uncertainty-aware RPS): `variant_name` builds such names from a config."""
    name = Path(system).stem.lower()
    if "tactile" in name:
        return CONTACT_SENSOR
    if "lidar" in name:
        label = "LiDAR"
    elif "rgbd" in name or "rgb-d" in name or "rgb_d" in name:
        label = "RGB-D"
    else:
        return Path(system).stem
    return label + "".join(f" {word}" for key, word in (("geometric", "geometric"),
                                                         ("cross_checked", "cross-checked"),
                                                         ("delivery", "delivery"),
                                                         ("sigma", "σ-stop")) if key in name)


def variant_name(contact_source: str, estimator: str = "learned", stop_rule: bool = False,
                 uncertainty_stop: bool = False) -> str:
    """The name `sensor_label` reads a system's variant from: e.g. "lidar_geometric" for the
    geometric estimator on the LiDAR, "lidar_delivery" for the CPM with the RPS's stop rule
    (`rps.stop` not the paper's), "lidar_sigma" for the CPM with the uncertainty-aware RPS."""
    return (contact_source + {"geometric": "_geometric",
                              "cross_checked": "_cross_checked"}.get(estimator, "")
            + ("_delivery" if stop_rule else "") + ("_sigma" if uncertainty_stop else ""))


def _in_set(target, targets) -> bool:
    return any(abs(target[0] - x) < 1e-6 and abs(target[1] - y) < 1e-6 for x, y in targets)


def target_set_of(targets) -> str | None:
    """"TT" if every target is one of the paper's TT targets, "NT" if every one is an NT
    target, else None."""
    targets = list(targets)
    if all(_in_set(t, TT_TARGETS) for t in targets):
        return "TT"
    if all(_in_set(t, NT_TARGETS) for t in targets):
        return "NT"
    return None


def campaign_target_set(campaign: str) -> str:
    """The target-set suffix of a condition run on `campaign` (a preset or a file's stem)."""
    return CAMPAIGN_TARGET_SETS.get(campaign, Path(campaign).stem)


def condition_name(systems, target_set: str | None = None) -> str:
    """The report's name of a condition: the sensor(s) of `systems` (a system name or contact
    source, or several: `sensor_label`, joined by " + "), then the target set (e.g. "NT"), as in
    "LiDAR NT"; the skin on the TT targets is "contact sensor" alone, the paper's baseline."""
    systems = [systems] if isinstance(systems, str) else list(systems)
    if not systems:
        raise ValueError("a condition needs at least one system")
    label = " + ".join(dict.fromkeys(sensor_label(s) for s in systems))
    if target_set is None or (label == CONTACT_SENSOR and target_set == "TT"):
        return label
    return f"{label} {target_set}"


def condition_of_specs(specs) -> str:
    """The condition of trials without evaluation.json: their systems' sensors on their target
    set (`target_set_of`)."""
    specs = list(specs)
    if not specs:
        raise ValueError("a condition needs at least one trial spec")
    return condition_name([s.system for s in specs], target_set_of(s.target for s in specs))


def condition_sort_key(condition: str):
    """Sort key of conditions: CONDITION_ORDER first, then the others alphabetically."""
    if condition in CONDITION_ORDER:
        return (0, CONDITION_ORDER.index(condition), "")
    return (1, 0, condition.lower())


def is_no_contact(spec: TrialSpec) -> bool:
    """A no-contact recording (the object placed beside the path: overrides world.placement)."""
    return any(path.startswith("world.placement.") for path, _ in spec.overrides)
