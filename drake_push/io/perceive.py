"""Offline perception of recorded sensor data: frames in, `contact.csv` / `contact.jsonl` /
`contact.png` out (`drake-push perceive`).

Input: a frame folder (`drake_push.io.frames`: `.pcd` / `.ply` clouds, or 16-bit depth PNGs with
an intrinsics file, by default the folder's `intrinsics.json` / `.yaml`), or a ROS 2 bag (a bag
folder with `metadata.yaml`, or a `.mcap` / `.db3` file; `drake_push.io.bag`). The mount file
(`drake_push.io.mount`) moves each frame into the base frame R; `ContactEstimator` resamples the
frames to the CPM's 10 Hz (its documented rule), computes the descriptor and runs the CPM.

Output, one row per CPM tick: t (the tick's time, s), type (0 none / 1 point / 2 line), l (m),
sigma (m; NaN in the CSV and null in the JSON lines while the model has no uncertainty), and the
S descriptor norms d_0 ... d_11 (m). The frames are read one at a time and only their
descriptors kept (a long recording needs little memory); every frame is read before anything
is written, and each file is written atomically: a bad input leaves `--out` untouched.
"""

import csv
import io
from pathlib import Path

import numpy as np

from drake_push.io import save_figure, strict_json, write_text_atomic
from drake_push.io.bag import CLOUD_TOPIC, IMAGE_TOPIC, INFO_TOPIC, iter_bag_clouds, \
    iter_bag_depth
from drake_push.io.frames import iter_cloud_folder, iter_depth_folder
from drake_push.io.mount import load_mount
from drake_push.perception.estimator import ContactEstimator, DepthEdges, Tick

BAG_SUFFIXES = (".mcap", ".db3")
INTRINSICS_NAMES = ("intrinsics.json", "intrinsics.yaml", "intrinsics.yml")


def is_bag(path) -> bool:
    """Whether `path` is a ROS 2 bag: a folder with metadata.yaml or a .mcap / .db3 file."""
    path = Path(path)
    return (path.is_dir() and (path / "metadata.yaml").is_file()) or \
        path.suffix.lower() in BAG_SUFFIXES


def read_frames(path, sensor: str, topic: str | None = None, info_topic: str | None = None,
                intrinsics=None, progress: bool | None = None):
    """The frames of `path` for `sensor` ('lidar': CloudFrame, 'rgbd': DepthFrame), in time
    order, read one at a time (an iterator, with a progress bar on long recordings).
    `topic` / `info_topic`: the bag's cloud or image topic and CameraInfo topic (the drivers'
    defaults when None); `intrinsics`: the intrinsics file of a PNG folder."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"--input {str(path)!r} does not exist")
    if not is_bag(path) and not path.is_dir():
        raise ValueError(f"--input {str(path)!r}: expected a frame folder or a ROS 2 bag (a "
                         f".mcap / .db3 file or a folder with metadata.yaml)")
    if is_bag(path):
        if sensor == "lidar":
            return iter_bag_clouds(path, topic or CLOUD_TOPIC, progress)
        return iter_bag_depth(path, topic or IMAGE_TOPIC, info_topic or INFO_TOPIC, progress)
    if sensor == "lidar":
        return iter_cloud_folder(path, progress)
    if intrinsics is None:
        intrinsics = next((path / name for name in INTRINSICS_NAMES if (path / name).is_file()),
                          None)
    return iter_depth_folder(path, intrinsics, progress)


def perceive_frames(frames, mount, estimator: ContactEstimator) -> list[Tick]:
    """Every CPM tick of `frames` (an iterable of CloudFrame or DepthFrame, in time order) seen
    through `mount` (a Mount whose sensor is the estimator's kind): each frame's descriptor as
    it comes (only the descriptors are kept), then the networks on all ticks at once
    (`ContactEstimator.step_descriptors`)."""
    if mount.sensor != estimator.kind:
        raise ValueError(f"the mount file is for sensor {mount.sensor!r}, the frames are "
                         f"{estimator.kind!r}")
    edges = None
    times, descriptors = [], []
    for frame in frames:
        if estimator.kind == "lidar":
            points = mount.to_base(frame.points)
        else:
            if edges is None:
                edges = DepthEdges(frame.K, frame.depth.shape[1], frame.depth.shape[0],
                                   mount.matrix(), estimator.descriptor_config,
                                   robot_boxes=mount.robot_boxes, floor_z=mount.floor_z)
            elif not np.array_equal(frame.K, edges.camera.K):
                raise ValueError(f"the intrinsics change at t = {frame.t} s; one camera model "
                                 f"per recording is supported")
            points = edges(frame.depth)
        times.append(frame.t)
        descriptors.append(estimator.descriptor(points))
    ticks = estimator.step_descriptors(times, descriptors)
    if not ticks:
        raise ValueError("no frames to perceive")
    return ticks


def contact_rows(ticks: list[Tick]) -> tuple[list[str], list[list[float]]]:
    """The header and rows of contact.csv."""
    S = len(ticks[0].descriptor)
    header = ["t", "type", "l", "sigma"] + [f"d_{s}" for s in range(S)]
    rows = [[tick.t, tick.estimate.type, tick.estimate.l, tick.estimate.sigma,
             *tick.descriptor.tolist()] for tick in ticks]
    return header, rows


def contact_jsonl(ticks: list[Tick]) -> str:
    """One strict JSON object per tick (sigma null where NaN)."""
    lines = [strict_json.dumps({"t": tick.t, "type": tick.estimate.type, "l": tick.estimate.l,
                                "sigma": tick.estimate.sigma,
                                "descriptor": tick.descriptor.tolist()}) for tick in ticks]
    return "\n".join(lines) + "\n"


def plot_contact(ticks: list[Tick], path) -> Path:
    """A PNG of the estimated type and l over time (with l ± sigma where the model has it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([tick.t for tick in ticks])
    kind = np.array([tick.estimate.type for tick in ticks])
    l = np.array([tick.estimate.l for tick in ticks])
    figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 4.5))
    top.step(t, kind, where="post")
    top.set_yticks([0, 1, 2], ["none", "point", "line"])
    top.set_ylabel("contact type")
    touching = np.where(kind > 0, l, np.nan)
    sigma = np.array([tick.estimate.sigma for tick in ticks])
    if np.isfinite(sigma).any():  # the model's uncertainty: l +- sigma
        bottom.fill_between(t, touching - sigma, touching + sigma, alpha=0.3, lw=0,
                            label="l ± σ")
        bottom.legend(loc="upper left")
    bottom.plot(t, touching, ".-", ms=3)
    bottom.set_ylabel("l (m)")
    bottom.set_xlabel("t (s)")
    top.set_title("CPM contact estimate")
    figure.tight_layout()
    save_figure(figure, path, dpi=100)
    plt.close(figure)
    return Path(path)


def write_contact(out, ticks: list[Tick]) -> list[Path]:
    """Writes contact.csv, contact.jsonl and contact.png into `out`, each atomically."""
    out = Path(out)
    header, rows = contact_rows(ticks)
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(header)
    writer.writerows([[repr(float(v)) if isinstance(v, float) else v for v in row]
                      for row in rows])
    csv_text, jsonl = text.getvalue(), contact_jsonl(ticks)
    png = plot_contact(ticks, out / "contact.png")  # first: the likeliest to fail
    return [write_text_atomic(out / "contact.csv", csv_text),
            write_text_atomic(out / "contact.jsonl", jsonl), png]


def perceive(input_path, sensor: str, mount_path, out, model_dir=None, topic=None,
             info_topic=None, intrinsics=None, warmup: str = "none",
             progress: bool | None = None) -> list[Tick]:
    """Reads, estimates and writes (see the module docstring); returns the ticks."""
    if sensor not in ("lidar", "rgbd"):
        raise ValueError(f"--sensor must be lidar or rgbd, got {sensor!r}")
    mount = load_mount(mount_path)
    if mount.sensor != sensor:
        raise ValueError(f"mount file {str(mount_path)!r}: sensor is {mount.sensor!r}, --sensor "
                         f"is {sensor!r}")
    estimator = ContactEstimator.from_directory(model_dir, kind=sensor, warmup=warmup)
    frames = read_frames(input_path, sensor, topic, info_topic, intrinsics, progress)
    ticks = perceive_frames(frames, mount, estimator)
    write_contact(out, ticks)
    return ticks
