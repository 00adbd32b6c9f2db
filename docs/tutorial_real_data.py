# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Tutorial: real sensor data in, contact out
#
# A robot without the tactile skin, but with an Ouster OS0-32 LiDAR (or a RealSense D435i),
# records its pushes. This tutorial runs the trained Contact Perception Module (CPM) on such a
# recording, offline, and shows the few lines a ROS 2 node needs to do the same online:
#
# 1. the **mount file**: where the sensor sits in the robot's base frame R;
# 2. the **frames**: one point cloud per file (`.pcd` / `.ply`) or a ROS 2 bag;
# 3. the **estimator**: `ContactEstimator.update(t, points_in_R) -> (type, l, sigma)`, no Drake
#    Diagram;
# 4. the same from the command line: `drake-push perceive`.
#
# The recording used here is the simulator's own (`tests/data/io/lidar_push`, 3 s of the LiDAR
# CPM pushing the box, recorded by `drake-push run --system lidar --record DIR --format pcd`),
# so the offline estimates can be checked against the CPM that ran inside the simulation.
# Run it as a script (`python docs/tutorial_real_data.py`) or open it as a notebook with
# jupytext; figures go to `DRAKE_PUSH_TUTORIAL_OUT` (default: the current folder), the data
# folder is `DRAKE_PUSH_TUTORIAL_DATA` (default: the fixture). Frames and conventions:
# `docs/index.md` (Conventions) and the module docstrings of `drake_push.io`.

# %%
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from drake_push.io.bag import cloud_message, message_types, write_bag  # noqa: E402
from drake_push.io.frames import read_cloud_folder  # noqa: E402
from drake_push.io.mount import load_mount  # noqa: E402
from drake_push.io.perceive import perceive  # noqa: E402
from drake_push.perception.estimator import ContactEstimator  # noqa: E402

try:
    ROOT = Path(__file__).resolve().parents[1]
except NameError:  # a notebook opened from docs/
    ROOT = Path.cwd().parent
DATA = Path(os.environ.get("DRAKE_PUSH_TUTORIAL_DATA",
                           ROOT / "tests" / "data" / "io" / "lidar_push"))
OUT = Path(os.environ.get("DRAKE_PUSH_TUTORIAL_OUT", "."))
OUT.mkdir(parents=True, exist_ok=True)
print(sorted(p.name for p in DATA.iterdir()))

# %% [markdown]
# ## 1. The mount file
# The pose of the sensor's data frame S in the base frame R: `xyz` (m) and either `rpy_deg`
# (Drake's roll-pitch-yaw) or the rotation matrix `rotation` (the simulator writes the matrix,
# exactly). A real robot's extrinsics come from its URDF or a calibration, e.g. for an OS0 on
# the arm flange, 0.60 m above the top plate and pitched 45° down:
#
#     sensor: lidar
#     xyz: [0.20, 0.0, 0.60]
#     rpy_deg: [0.0, 45.0, 0.0]
#
# For a depth camera S is its optical frame (x right, y down, z along the optical axis).
# Unknown keys and rotations that are not orthonormal are refused with a one-line error.

# %%
mount = load_mount(DATA / "mount_lidar.yaml")
print((DATA / "mount_lidar.yaml").read_text().split("robot_boxes")[0])
print("sensor origin in R (m):", mount.xyz, " spin axis in R:", mount.rotation[:, 2].round(3))

# %% [markdown]
# ## 2. The frames
# A frame folder holds one cloud per file and `frames.csv` (t, file); without it the times come
# from the file names (seconds, or nanosecond ROS stamps). Points are in the sensor's frame; NaN
# returns are dropped.

# %%
frames = read_cloud_folder(DATA / "lidar")
print(f"{len(frames)} frames, {frames[0].t:.3f} to {frames[-1].t:.3f} s, "
      f"{np.mean([len(f.points) for f in frames]):.0f} points each (cropped to the ROI for the "
      f"fixture; a full OS0-32 frame has up to 32 x 1024)")

# %% [markdown]
# ## 3. The estimator, one frame at a time
# This is what a ROS 2 node does in its PointCloud2 callback. `update` moves nothing between
# frames but the CPM's window: it computes the descriptor of the points in R, resamples to the
# CPM's 10 Hz (each frame to its nearest tick; extra frames dropped, missing ticks hold the
# last descriptor) and runs both LSTMs. Before 20 descriptors (2 s) it reports no contact.
# sigma is NaN: the shipped model has no uncertainty of l.

# %%
estimator = ContactEstimator.from_directory()  # the shipped CPM; from_directory("runs/cpm")
rows = []
for frame in frames:
    kind, l, sigma = estimator.update(frame.t, mount.to_base(frame.points))
    rows.append((frame.t, kind, l, sigma))
for t, kind, l, sigma in rows[-5:]:
    print(f"t = {t:.3f} s  type {kind}  l = {l:+.3f} m  sigma = {sigma}")

# %% [markdown]
# The in-loop CPM of the simulation saw the same frames; its estimates are in `estimated.csv`
# (frame j, captured at 0.085 + 0.1 j s, is first used at the record instant 0.1 (j + 1)), the
# skin's truth in `truth.csv`. Offline and in-loop agree: exactly on the machine that recorded
# the fixture, to float32 rounding of the networks (≈ 1e-8 m) on another CPU:

# %%
estimated = np.loadtxt(DATA / "estimated.csv", delimiter=",", skiprows=1)[1:]
truth = np.loadtxt(DATA / "truth.csv", delimiter=",", skiprows=1)[1:]
ours = np.array(rows)
print("type equal in every frame:", bool(np.all(ours[:, 1] == estimated[:, 1])),
      "| max |l - l_in_loop| =", np.abs(ours[:, 2] - estimated[:, 2]).max(), "m")

# %% [markdown]
# A ROS 2 node is these lines around a subscription (`cloud_xyz` decodes any PointCloud2
# layout with float32 x, y, z; it needs no ROS install to import):
#
#     from drake_push.io.ros_messages import cloud_xyz
#     def on_cloud(msg):
#         t = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
#         kind, l, sigma = estimator.update(t, mount.to_base(cloud_xyz(msg)))
#         publisher.publish(...)   # your contact message
#
# For a depth camera, `DepthEdges` turns each depth image (m) into the object's edge points in
# R, as the simulator's RGB-D descriptor does, and the estimator takes those:
#
#     estimator = ContactEstimator.from_directory(kind="rgbd")
#     edges = DepthEdges(K, width, height, mount.matrix(), estimator.descriptor_config,
#                        robot_boxes=mount.robot_boxes, floor_z=mount.floor_z)
#     kind, l, sigma = estimator.update(t, edges(depth_m(msg)))

# %% [markdown]
# ## 4. From the command line, and from a ROS 2 bag
# `drake-push perceive` reads a frame folder or a bag (`.mcap` / sqlite3, through the
# pure-Python `rosbags`, `pip install 'drake-push[ros]'`) and writes `contact.csv` (t, type, l,
# sigma, the 12 descriptor norms), `contact.jsonl` and `contact.png`:
#
#     drake-push perceive --input recording/lidar --sensor lidar \
#         --mount recording/mount_lidar.yaml --out runs/perceive
#     drake-push perceive --input my_bag --sensor lidar --topic /ouster/points \
#         --mount my_mount.yaml --out runs/perceive
#
# Here the frames go into a bag first (the simulator's `--format bag` writes the same), and the
# bag is perceived with the same Python call the command runs.

# %%
types = message_types()
bag = OUT / "tutorial_bag"
if not bag.exists():
    write_bag(bag, {"/ouster/points": [(f.t, cloud_message(types, f.t, f.points, "os_sensor"))
                                       for f in frames]})
ticks = perceive(bag, "lidar", DATA / "mount_lidar.yaml", OUT / "perceive")
# perceive runs the networks on all windows at once (faster; l equal to float32 rounding)
print(f"{len(ticks)} ticks from the bag; same estimates as above:",
      all(t.estimate.type == r[1] and abs(t.estimate.l - r[2]) < 1e-6 for t, r in zip(ticks, rows)))
print((OUT / "perceive" / "contact.csv").read_text().splitlines()[-1][:100], "...")

# %% [markdown]
# ## The estimate against the skin's truth
# The CPM's type and l over the push, beside what the tactile skin measured: no contact is
# claimed during the 2 s warm-up, then the type is right and l swings away from the skin's,
# as in the closed-loop demo (README, "Quickstart").

# %%
figure, (top, bottom) = plt.subplots(2, 1, sharex=True, figsize=(8, 4.5))
top.step(truth[:, 0], truth[:, 1], where="post", label="skin (truth)")
top.step(ours[:, 0], ours[:, 1], where="post", label="CPM from the recording")
top.set_yticks([0, 1, 2], ["none", "point", "line"])
top.legend(loc="upper left")
bottom.plot(truth[:, 0], np.where(truth[:, 1] > 0, truth[:, 2], np.nan), label="skin")
bottom.plot(ours[:, 0], np.where(ours[:, 1] > 0, ours[:, 2], np.nan), ".-", label="CPM")
bottom.set_ylabel("l (m)")
bottom.set_xlabel("t (s)")
figure.tight_layout()
figure.savefig(OUT / "tutorial_real_data.png", dpi=100)
print("wrote", OUT / "tutorial_real_data.png")
