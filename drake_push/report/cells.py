"""The (object, friction) cell a trial is counted in, for the report and the campaign summary.

A catalogue object (`box`, `cylinder`, `nonuniform_box`, a user's `lbox.sdf`) is its own row:
its file stem. An object of the procedural family (`drake-push objects`, the `family-*`
presets) is counted by its *shape class* ("box (family)", "l_shape (family)", ...), so a family
campaign of 48 objects tables as a handful of classes, not 48 one-trial columns; the class is
read from the `family.json` written beside the object files (`shape_class` of the entry whose
`file` is the object), or, if that manifest is gone, from the family's file name
`obj_<index>_<class>.sdf`. The " (family)" suffix keeps a family box apart from the paper's box.

A friction is its set's name (`friction_name`: "0.3,0.35" is "mu1") or its numbers; a family
object pushed with its own sampled friction pair (the pair family.json lists for it) is in the
friction column SAMPLED_FRICTION, one per class, since every family object has its own pair
(without a manifest, any family trial whose friction is not a named set is).
"""

import functools
import json
import re
from pathlib import Path

from drake_push.experiments.paper import FRICTION_LABELS, OBJECT_LABELS
from drake_push.sim.family import CLASSES
from drake_push.sim.world import FRICTION_SETS, friction_name

SAMPLED_FRICTION = "sampled"
"""The friction of a family object pushed with its own sampled pair."""
FAMILY_SUFFIX = " (family)"
"""Appended to a shape class to name a family object's row."""
MANIFEST = "family.json"
_FAMILY_STEM = re.compile(r"^obj_\d+_(" + "|".join(sorted(CLASSES, key=len, reverse=True))
                          + r")$")


@functools.lru_cache(maxsize=256)
def _manifest_entries(folder: str) -> dict:
    """{object file name: manifest entry} of `folder/family.json`; {} if it is missing or
    unreadable (the report then falls back to the file names)."""
    path = Path(folder) / MANIFEST
    try:
        objects = json.loads(path.read_text()).get("objects", [])
        return {Path(o["file"]).name: o for o in objects if isinstance(o, dict) and "file" in o}
    except (OSError, ValueError, AttributeError, TypeError, KeyError):
        return {}


def family_entry(object_path: str) -> dict | None:
    """The family manifest's entry of an object file (`shape_class`, `friction`, ...), a
    minimal {"shape_class": ...} from its `obj_<index>_<class>` file name if no manifest lists
    it, or None for an object that is not of the family."""
    path = Path(str(object_path))
    entry = _manifest_entries(str(path.parent)).get(path.name)
    if entry is not None and entry.get("shape_class") in CLASSES:
        return entry
    match = _FAMILY_STEM.match(path.stem)
    return {"shape_class": match.group(1)} if match else None


def shape_class(object_path: str) -> str | None:
    """The family shape class of an object file ("l_shape", ...); None if not of the family."""
    entry = family_entry(object_path)
    return None if entry is None else entry["shape_class"]


def _is_own_friction(friction: str, entry: dict) -> bool:
    own = entry.get("friction")
    if not isinstance(own, dict):  # no manifest: the named sets are the only known ones
        return friction_name(friction) not in FRICTION_SETS
    try:
        ground, robot = (float(v) for v in str(friction).split(","))
    except ValueError:
        return False
    return (abs(ground - float(own.get("object_ground", float("nan")))) < 1e-9
            and abs(robot - float(own.get("object_robot", float("nan")))) < 1e-9)


def trial_cell(spec) -> tuple[str, str]:
    """The (object, friction) cell of a TrialSpec (see the module docstring): ("box", "mu1")
    for the paper's box on μ1, ("l_shape (family)", "sampled") for a family L-shape on its own
    friction pair."""
    entry = family_entry(spec.object)
    if entry is None:
        return (Path(spec.object).stem, friction_name(spec.friction))
    friction = SAMPLED_FRICTION if _is_own_friction(spec.friction, entry) \
        else friction_name(spec.friction)
    return (entry["shape_class"] + FAMILY_SUFFIX, friction)


def friction_label(friction: str) -> str:
    """"μ1" for the paper's sets, "sampled μ" for the family's own pairs, else as written."""
    if friction == SAMPLED_FRICTION:
        return "sampled μ"
    return FRICTION_LABELS.get(friction, friction)


def cell_label(cell) -> str:
    """"Box μ1" for the paper's cells, "lbox 0.4,0.5" for others, "l_shape (family) sampled
    μ" for a family class on its own frictions."""
    obj, friction = cell
    return f"{OBJECT_LABELS.get(obj, obj)} {friction_label(friction)}"
