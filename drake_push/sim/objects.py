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


_SHAPE_SIZES = {
    "box": ("size",), "cylinder": ("radius", "length"), "sphere": ("radius",),
    "capsule": ("radius", "length"), "ellipsoid": ("a", "b", "c", "radii"),
}
"""Size fields of the shapes of a URDF `<geometry>` (attributes) or an SDFormat one (child
elements), each one or more numbers that must be positive."""


def _local(tag) -> str:
    """The tag without a namespace: '{uri}capsule' and 'drake:capsule' -> 'capsule'."""
    return str(tag).rsplit("}", 1)[-1].rsplit(":", 1)[-1]


def _xml_root(path):
    """The root element of a model file, or None if it is not well-formed XML (left to Drake's
    parser, which reports it)."""
    import xml.etree.ElementTree as ElementTree

    try:
        return ElementTree.parse(path).getroot()
    except (ElementTree.ParseError, OSError):
        return None


def _numbers(element, name):
    """The numbers of attribute or child `name` of `element`, or None if absent/unparsable."""
    text = element.get(name)
    if text is None:
        for child in element:
            if _local(child.tag) == name:
                text = child.get("value", child.text)
                break
    try:
        return [float(v) for v in str(text).split()] if text is not None else None
    except ValueError:
        return None  # Drake's parser reports it


def _principal_moments(inertia):
    """Eigenvalues of an `<inertia>` element's matrix (missing products are 0), or None if a
    moment is missing or unparsable."""
    import numpy as np

    values = [_numbers(inertia, n) for n in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")]
    if any(v is None or len(v) != 1 for v in values[:3]):
        return None
    ixx, iyy, izz, ixy, ixz, iyz = (v[0] if v is not None and len(v) == 1 else 0.0
                                    for v in values)
    matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    return np.linalg.eigvalsh(matrix) if np.all(np.isfinite(matrix)) else np.full(3, np.nan)


def check_model_file(path) -> None:
    """Refuses a URDF/SDFormat object model with a link of non-positive or non-finite mass, a
    physically impossible inertia, or a geometry of non-positive size: Drake's parser would
    silently replace the inertia (a 1 kg object) or end the process. One ValueError naming the
    file, the link and the value. Files that are not well-formed XML are left to Drake's parser
    (it reports them); other formats (MuJoCo .xml) are not checked."""
    import numpy as np

    root = _xml_root(path)
    if root is None:
        return
    for link in (e for e in root.iter() if _local(e.tag) == "link"):
        where = f"object model {path}: link {link.get('name', '?')!r}"
        for inertial in (e for e in link if _local(e.tag) == "inertial"):
            mass = _numbers(inertial, "mass")
            if mass is not None and not (len(mass) == 1 and np.isfinite(mass[0])
                                         and mass[0] > 0):
                raise ValueError(f"{where} has mass {' '.join(map(str, mass))}; expected a "
                                 "positive number (kg)")
            inertia = next((e for e in inertial if _local(e.tag) == "inertia"), None)
            moments = None if inertia is None else _principal_moments(inertia)
            if moments is not None:
                tol = 1e-9 * max(1.0, float(np.max(np.abs(moments))))  # NaN: tol = 1e-9
                if not (np.all(np.isfinite(moments)) and moments.min() >= -tol
                        and 2 * moments.max() <= moments.sum() + tol):
                    raise ValueError(f"{where} has an impossible inertia: principal moments "
                                     f"{moments.round(6).tolist()}; expected moments >= 0 "
                                     "that satisfy the triangle inequality")
        for geometry in (e for e in link.iter() if _local(e.tag) == "geometry"):
            for shape in geometry:
                for name in _SHAPE_SIZES.get(_local(shape.tag), ()):
                    values = _numbers(shape, name)
                    if values is not None and not all(np.isfinite(v) and v > 0 for v in values):
                        raise ValueError(f"{where} has a {_local(shape.tag)} with {name} "
                                         f"{' '.join(map(str, values))}; expected positive "
                                         "numbers (m)")


def rigid_hydroelastic_links(path) -> list[str]:
    """Names of the links of a URDF/SDFormat model with a collision declared
    `drake:rigid_hydroelastic` (pydrake cannot read a geometry's compliance type back, so the
    file says it); empty for a file that is not well-formed XML."""
    root = _xml_root(path)
    return [] if root is None else [
        link.get("name", "?") for link in root.iter() if _local(link.tag) == "link"
        and any(_local(e.tag) == "rigid_hydroelastic" for e in link.iter())]
