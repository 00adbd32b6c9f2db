"""The catalogue of objects to push, and resolution of user-given model files."""


from pathlib import Path

from drake_push.resources import data_dir

OBJECTS = {
    "box": "box.urdf",
    "cylinder": "cylinder.urdf",
    "nonuniform_box": "nonuniform_box.urdf",
}
"""The paper's simulated objects: name → model file in the shipped `urdf/` folder."""

_MODEL_SUFFIXES = (".urdf", ".sdf", ".xml")


def resolve_object_model(name_or_path: str) -> Path:
    """The model file of a catalogue object, or a user's URDF/SDFormat path (checked to exist)."""
    if not isinstance(name_or_path, (str, Path)) or not str(name_or_path):
        raise ValueError(f"object must be a catalogue name or a model file path, "
                         f"got {name_or_path!r}")
    if str(name_or_path) in OBJECTS:
        return data_dir("urdf") / OBJECTS[str(name_or_path)]
    path = Path(name_or_path).expanduser()
    if path.suffix.lower() in _MODEL_SUFFIXES:
        if not path.is_file():
            raise ValueError(f"object model file {str(path)!r} does not exist")
        return path.resolve()
    raise ValueError(f"unknown object {str(name_or_path)!r}: expected one of {sorted(OBJECTS)} "
                     f"or a path to a {'/'.join(_MODEL_SUFFIXES)} model file")
