"""Training data for the contact estimators: windows of descriptors labelled with the true contact.

A trial's series (see `drake_push.experiments.trial.TrialResult`) carries, at the 10 Hz record
rate, the true contact `contact` (N, 2) = [type, l] from the tactile skin and one (N, S)
descriptor per recorded sensor (`lidar_descriptor`, `rgbd_descriptor`, S = 12). A sample is the
`window` consecutive descriptor rows ending at step t, labelled with the contact at that same,
last step t: type (0 none, 1 point, 2 line) and l (m, lateral position on the bumper).
Without contact l is defined as 0.0 m (the bumper's centre line, what the skin reports).
"""

import json
import zipfile
import zlib
from pathlib import Path

import numpy as np

from drake_push.io import atomic_path

L_WITHOUT_CONTACT = 0.0
"""The l label (m) of a window whose last step has no contact."""
DESCRIPTOR_KEYS = ("lidar_descriptor", "rgbd_descriptor")
FORMAT = "drake-push contact dataset v1"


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


def _load_split(dirs):
    """(names, series, sources, skipped) of the finished trials of the campaign folders."""
    from drake_push.experiments.store import TrialStore, load_trial

    names, series, sources, skipped = [], [], [], []
    for folder in dirs:
        folder = Path(folder)
        if not folder.is_dir():
            raise ValueError(f"campaign folder {str(folder)!r} does not exist")
        records = sorted(TrialStore(folder).records().values(), key=lambda r: r.spec.key)
        if not records:
            raise ValueError(f"campaign folder {folder} has no finished trials")
        for record in records:
            source = {"dir": str(folder), "key": record.spec.key, "name": record.spec.name,
                      "object": Path(record.spec.object).stem}
            if record.summary.end_reason == "error":
                skipped.append({**source, "reason": record.summary.error})
                continue
            names.append(f"{record.spec.name} ({record.path})")
            series.append(load_trial(record.path).series)
            sources.append(source)
    return names, series, sources, skipped


def build_dataset(train_dirs, val_dirs, out_file, descriptor_keys=DESCRIPTOR_KEYS,
                  window: int = 20) -> dict:
    """Windows of every finished trial of the campaign folders, written to ONE compressed .npz.

    Arrays, for each descriptor key K and split in (train, val): `K/X_split` (N, window, S)
    float32, `K/l_split` (N,) float32 m, `K/type_split` (N,) int64, `K/trial_split` (N,) int64
    (index into metadata["sources"][split]); and `metadata`, JSON text with the window, keys,
    sources, skipped (error) trials and counts. Trials recorded with an error are skipped. A key
    that no trial of a split recorded is left out of that split (e.g. a training collection that
    recorded only the LiDAR, which is all the CPM trains on); one that only some trials recorded
    is a ValueError naming a trial without it. Returns the metadata.
    """
    out_file = Path(out_file)
    if out_file.suffix != ".npz":
        raise ValueError(f"dataset file must end in .npz, got {str(out_file)!r}")
    descriptor_keys = tuple(descriptor_keys)
    if not descriptor_keys:
        raise ValueError("descriptor_keys is empty: expected e.g. ('lidar_descriptor',)")
    arrays = {}
    metadata = {"format": FORMAT, "window": window, "descriptor_keys": list(descriptor_keys),
                "l_without_contact": L_WITHOUT_CONTACT, "label_step": "last step of the window",
                "sources": {}, "skipped": {}, "counts": {key: {} for key in descriptor_keys},
                "descriptor_size": {}}
    for split, dirs in (("train", train_dirs), ("val", val_dirs)):
        names, series, sources, skipped = _load_split(list(dirs))
        metadata["sources"][split], metadata["skipped"][split] = sources, skipped
        for key in descriptor_keys:
            if series and not any(key in trial for trial in series):
                metadata["counts"][key][split] = {"trials": 0, "windows": 0, "not_recorded": True}
                continue
            x, l, kind = build_windows(series, key, window, names)
            lengths = [max(0, len(s[key]) - window + 1) for s in series]
            arrays[f"{key}/X_{split}"] = x
            arrays[f"{key}/l_{split}"] = l
            arrays[f"{key}/type_{split}"] = kind
            arrays[f"{key}/trial_{split}"] = np.repeat(np.arange(len(series)), lengths)
            metadata["counts"][key][split] = {
                "trials": len(series), "windows": int(len(x)),
                "by_type": {str(t): int(np.sum(kind == t)) for t in (0, 1, 2)}}
            if x.shape[2]:
                metadata["descriptor_size"][key] = int(x.shape[2])
    arrays["metadata"] = np.array(json.dumps(metadata, sort_keys=True))
    with atomic_path(out_file) as tmp:
        with open(tmp, "wb") as file:
            np.savez_compressed(file, **arrays)
    return metadata


def load_dataset(path) -> tuple[dict, dict]:
    """(arrays, metadata) of a dataset file written by `build_dataset`. A missing, truncated or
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
