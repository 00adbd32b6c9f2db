"""Training data for the contact estimators: windows of descriptors labelled with the true contact.

A trial's series (see `drake_push.experiments.trial.TrialResult`) carries, at the 10 Hz record
rate, the true contact `contact` (N, 2) = [type, l] from the tactile skin and one (N, S)
descriptor per recorded sensor (`lidar_descriptor`, `rgbd_descriptor`, S = 12). A sample is the
`window` consecutive descriptor rows ending at step t, labelled with the contact at that same,
last step t: type (0 none, 1 point, 2 line) and l (m, lateral position on the bumper).
Without contact l is defined as 0.0 m (the bumper's centre line, what the skin reports).

A CPM reads one of two features of a sensor's frame (`FEATURES`): the paper's norms (series
`<kind>_descriptor`) or the ends' x before the norm (series `<kind>_end_x`, m in the base frame R;
`drake_push.sensing.descriptor.proximity_vectors`); `series_key` names the series of each.

`drake_push.experiments.dataset.build_dataset` writes the windows of campaign folders to one
.npz file; `load_dataset` reads it back.
"""

import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

L_WITHOUT_CONTACT = 0.0
"""The l label (m) of a window whose last step has no contact."""
FORMAT = "drake-push contact dataset v1"
DESCRIPTOR_KEYS = ("lidar_descriptor", "rgbd_descriptor")
"""The series of the paper's feature, the norms, for each sensor (the default dataset keys)."""
SENSOR_KINDS = ("lidar", "rgbd")
FEATURES = ("norm", "end_x")
"""What a CPM reads per column: 'norm', the paper's ‖P_end − P_start‖ (m), or 'end_x', the x in R
of P_end itself (m), which tells a point in front of P_start from one behind it (docs/index.md,
"The geometric estimator")."""
_SERIES_SUFFIX = {"norm": "descriptor", "end_x": "end_x"}


def series_key(kind: str, feature: str = "norm") -> str:
    """The trial series (and dataset key) of a sensor kind's feature: ('lidar', 'norm') ->
    'lidar_descriptor', ('lidar', 'end_x') -> 'lidar_end_x'."""
    if kind not in SENSOR_KINDS:
        raise ValueError(f"sensor kind must be one of {SENSOR_KINDS}, got {kind!r}")
    if feature not in FEATURES:
        raise ValueError(f"descriptor feature must be one of {FEATURES}, got {feature!r}")
    return f"{kind}_{_SERIES_SUFFIX[feature]}"


def parse_series_key(key: str) -> tuple[str, str]:
    """(kind, feature) of a series key or a bare kind: 'lidar_end_x' -> ('lidar', 'end_x'),
    'rgbd_descriptor' and 'rgbd' -> ('rgbd', 'norm'). Anything else is a ValueError listing
    the accepted names."""
    if key in SENSOR_KINDS:
        return key, "norm"
    for kind in SENSOR_KINDS:
        for feature in FEATURES:
            if key == series_key(kind, feature):
                return kind, feature
    accepted = [*SENSOR_KINDS, *(series_key(k, f) for k in SENSOR_KINDS for f in FEATURES)]
    raise ValueError(f"descriptor must be one of {', '.join(accepted)}, got {key!r}")


def build_windows(series_list, descriptor_key: str, window: int = 20, names=None):
    """Sliding windows over each series in `series_list` (dicts of arrays).

    Returns X (N, window, S) float32 descriptors (oldest row first), l (N,) float32 in m and
    type (N,) int64, the labels being `series["contact"]` at each window's last step; l is
    L_WITHOUT_CONTACT (0.0) where type is 0. A series shorter than `window` gives no window.
    `names` (one per series) name the trials in errors; a missing key, rows of other lengths,
    a non-finite descriptor or a contact type other than 0, 1, 2 is a ValueError.
    """
    if not isinstance(window, int) or isinstance(window, bool) or window < 1:
        raise ValueError(f"window must be a positive integer (steps), got {window!r}")
    series_list = list(series_list)
    names = [f"series[{i}]" for i in range(len(series_list))] if names is None else list(names)
    if len(names) != len(series_list):
        raise ValueError(f"names must name each of the {len(series_list)} series, got "
                         f"{len(names)} names")
    xs, ls, types, size = [], [], [], None
    for name, series in zip(names, series_list):
        for key in (descriptor_key, "contact"):
            if key not in series:
                raise ValueError(f"trial {name} has no series {key!r} (it has "
                                 f"{', '.join(sorted(series)) or 'none'}); record it with a "
                                 f"system that produces {key!r}")
        try:
            descriptors = np.asarray(series[descriptor_key], dtype=np.float32)
            contact = np.asarray(series["contact"], dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"trial {name}: {descriptor_key!r} and 'contact' must be numeric "
                             "arrays") from None
        if descriptors.ndim != 2 or contact.ndim != 2 or contact.shape[1] != 2 \
                or len(descriptors) != len(contact):
            raise ValueError(f"trial {name}: expected {descriptor_key!r} (N, S) and 'contact' "
                             f"(N, 2) of equal N, got {descriptors.shape} and {contact.shape}")
        bad = np.flatnonzero(~np.all(np.isfinite(descriptors), axis=1))
        if bad.size:
            raise ValueError(f"trial {name}: {descriptor_key!r} row {bad[0]} is not finite "
                             f"({descriptors[bad[0]].tolist()})")
        bad = np.flatnonzero(~np.isin(contact[:, 0], (0, 1, 2))
                             | ((contact[:, 0] > 0) & ~np.isfinite(contact[:, 1])))
        if bad.size:
            raise ValueError(f"trial {name}: 'contact' row {bad[0]} is {contact[bad[0]].tolist()}"
                             "; expected [type, l] with type 0, 1 or 2 and a finite l")
        if size is not None and descriptors.shape[1] != size:
            raise ValueError(f"trial {name}: {descriptor_key!r} has {descriptors.shape[1]} "
                             f"columns, the earlier trials {size}")
        size = descriptors.shape[1]
        if len(descriptors) < window:
            continue
        views = np.lib.stride_tricks.sliding_window_view(descriptors, window, axis=0)
        xs.append(np.ascontiguousarray(views.transpose(0, 2, 1)))  # (N, S, w) -> (N, w, S)
        last = contact[window - 1:]
        kind = np.rint(last[:, 0]).astype(np.int64)
        types.append(kind)
        ls.append(np.where(kind > 0, last[:, 1], L_WITHOUT_CONTACT).astype(np.float32))
    if not xs:
        return (np.zeros((0, window, size or 0), np.float32), np.zeros(0, np.float32),
                np.zeros(0, np.int64))
    return np.concatenate(xs), np.concatenate(ls), np.concatenate(types)


def load_dataset(path) -> tuple[dict, dict]:
    """(arrays, metadata) of a dataset file written by
    `drake_push.experiments.dataset.build_dataset`. A missing, truncated or
    corrupt file, one without a JSON `metadata` object, or one whose arrays of a split disagree
    in length (`K/X_split` against `K/l_split`, `K/type_split`, `K/trial_split`) is one
    ValueError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"dataset file {str(path)!r} does not exist")
    if not zipfile.is_zipfile(path):
        raise ValueError(f"{path} is not a drake-push dataset: not an .npz (zip) archive; the "
                         "file is truncated or corrupt")
    try:
        with np.load(path, allow_pickle=False) as data:
            text = str(data["metadata"][()]) if "metadata" in data.files else None
            arrays = {name: data[name] for name in data.files if name != "metadata"}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as error:
        raise ValueError(f"{path} is not a readable dataset file (truncated or corrupt): "
                         f"{error}") from None
    if text is None:
        raise ValueError(f"{path} is not a drake-push dataset (no metadata entry)")
    try:
        metadata = json.loads(text)
    except ValueError:
        metadata = None
    if not isinstance(metadata, dict):
        raise ValueError(f"{path} is not a drake-push dataset: its metadata entry is not a JSON "
                         f"object ({text[:60]!r})")
    for name, x in arrays.items():
        key, _, entry = name.rpartition("/")
        if not entry.startswith("X_"):
            continue
        for label in ("l", "type", "trial"):
            other = arrays.get(f"{key}/{label}_{entry[2:]}")
            if other is not None and np.shape(other)[:1] != np.shape(x)[:1]:
                raise ValueError(f"{path} is inconsistent: {key}/{label}_{entry[2:]} has shape "
                                 f"{np.shape(other)} but {name} has {np.shape(x)} (one label "
                                 "per window expected)")
    return arrays, metadata
