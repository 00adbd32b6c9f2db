"""Locations of the data shipped with drake-push (robot/object models, system YAMLs)."""

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def data_dir(kind: str) -> Path:
    """The folder of shipped `kind` files ("urdf" or "systems").

    A wheel carries them inside the package (`drake_push/_data/<kind>`); a source checkout or an
    editable install reads them from the project root.
    """
    for candidate in (_PACKAGE / "_data" / kind, _PACKAGE.parent / kind):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"drake-push data folder '{kind}' not found beside {_PACKAGE}")
