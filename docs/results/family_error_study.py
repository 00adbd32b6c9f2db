"""Where does a CPM's error on the object family lie, and would a model-free reading do better?

Over the contact frames of a campaign folder of skin-driven pushes (the skin's label is the
truth), this study puts each frame's window of 20 LiDAR descriptors through a CPM (its CLE's
l̂) and its proximity-vector ends through the geometric estimator
(`drake_push.perception.geometric.geometric_contact`), and prints the RMSE of both against the
skin's l by shape class and, for boxes and hexagonal prisms, by how far the object's yaw in the
robot's frame is from a face lying flush on the bumper (modulo 90° / 60°; a prism's polygon
is turned by its `rotation_deg` in the folder's `family.json`). It also prints each group's
share of the CPM's squared error and of frames the skin calls a point.

    python docs/results/family_error_study.py runs/fdag/data/family-val --model runs/fdag/norm/model
"""

import argparse
import math
from collections import defaultdict
from pathlib import Path

import numpy as np

FACE_PERIOD = {"box": math.pi / 2, "hexagonal_prism": math.pi / 3}
"""Shape class -> period of its faces' directions (rad)."""
YAW_BINS = (1.0, 2.0, 4.0, 8.0)
"""Upper edges (°) of the off-flush bins; a last bin holds the rest."""


def shape_and_flush_yaw(object_file: str) -> tuple[str, float]:
    """(the object's shape class, the paper object's name for the paper's objects; its yaw (rad)
    in the robot's frame at which one of its faces lies flush on the bumper): 0 for a box; for
    a hexagonal prism, whose polygon's vertices sit at its `rotation_deg` + k·60°, the yaw that
    turns a face's outward normal (at rotation + 30°) to face the robot."""
    from drake_push.report.cells import family_entry

    entry = family_entry(object_file)
    if entry is None:
        return "paper " + Path(object_file).stem, 0.0
    cls = entry["shape_class"]
    if cls != "hexagonal_prism":
        return cls, 0.0
    return cls, math.radians(30.0 - entry["dimensions"]["rotation_deg"])


def yaw_bin(cls: str, flush: float, relative_yaw: np.ndarray) -> np.ndarray:
    """Each frame's off-flush bin label, or the class name alone for shapes without faces."""
    if cls not in FACE_PERIOD:
        return np.full(relative_yaw.shape, cls, dtype=object)
    period = FACE_PERIOD[cls]
    off = np.degrees(np.abs((relative_yaw - flush + period / 2) % period - period / 2))
    edges = np.digitize(off, YAW_BINS)
    names = [f"< {YAW_BINS[0]:g}°"] + [f"{a:g}–{b:g}°" for a, b in zip(YAW_BINS, YAW_BINS[1:])] \
        + [f"≥ {YAW_BINS[-1]:g}°"]
    return np.array([f"{cls}, {names[e]} off flush" for e in edges], dtype=object)


def errors(folder: Path, model_dir: Path) -> dict:
    """group -> list of (CPM error, geometric error, skin type) per contact frame (m)."""
    from drake_push.experiments.store import TrialStore, load_trial
    from drake_push.perception.checkpoint import load_cpm
    from drake_push.perception.geometric import geometric_contact
    from drake_push.perception.models import WINDOW, predict_with_uncertainty

    model = load_cpm(model_dir)
    groups = defaultdict(list)
    for record in TrialStore(folder).records().values():
        series = load_trial(record.path).series
        X, ends = series["lidar_descriptor"], series["lidar_end_x"]
        if len(X) < WINDOW:
            continue
        windows = np.lib.stride_tricks.sliding_window_view(X, (WINDOW, X.shape[1]))[:, 0]
        _, _, l_hat, _ = predict_with_uncertainty(model, windows.astype(np.float32))
        last = np.arange(WINDOW - 1, len(X))  # the frame each window ends at
        kind, l = series["contact"][last, 0], series["contact"][last, 1]
        yaw = series["object_pose"][last, 2] - series["base_pose"][last, 2]
        bins = yaw_bin(*shape_and_flush_yaw(record.spec.object), yaw)
        for j in np.flatnonzero(kind > 0):
            geometric = geometric_contact(ends[last[j]])[1]
            groups[bins[j]].append((l_hat[j] - l[j], geometric - l[j], kind[j]))
    return groups


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a campaign folder of skin-driven pushes")
    parser.add_argument("--model", type=Path, required=True, help="a CPM folder")
    args = parser.parse_args()
    groups = errors(args.folder, args.model)
    total = sum(e[0] ** 2 for rows in groups.values() for e in rows)
    print(f"{'group':44s} {'frames':>7s} {'CPM':>8s} {'geometric':>10s} {'point':>6s} "
          f"{'share':>6s}  (RMSE against the skin's l; share of the CPM's squared error)")
    for name in sorted(groups):
        rows = np.array(groups[name])
        cpm, geo = (100 * np.sqrt(np.mean(rows[:, i] ** 2)) for i in (0, 1))
        print(f"{name:44s} {len(rows):7d} {cpm:6.1f} cm {geo:7.1f} cm "
              f"{100 * np.mean(rows[:, 2] == 1):5.0f}% {100 * np.sum(rows[:, 0] ** 2) / total:5.0f}%")


if __name__ == "__main__":
    main()
