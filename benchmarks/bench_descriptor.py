"""Time the proximity descriptor several ways on one synthetic 32k-point OS0-32 scan.

    python benchmarks/bench_descriptor.py [--rounds 7]

Rows, all on the same scan and all checked to agree:
  - vectorised: `proximity_descriptor` on the (N, 3) float64 array (the ratios' base);
  - vectorised on a Drake PointCloud (float32, 3 x N), what `LidarDescriptor` receives;
  - open3d VoxelGrid: the standard open3d pipeline a user would write — PointCloud from the
    array, crop to the ROI, squash to the bird's-eye plane, VoxelGrid.
    create_from_point_cloud_within_bounds, get_voxels — with each voxel's mean x carried by
    open3d's colour pooling (the cropped points' xyz as colours; AVG pooling averages them);
  - open3d voxel_down_sample_and_trace: the same with the cell means from open3d's down-sampler
    (aligned to the ROI through its min/max bounds);
  - a per-point Python loop over the paper's equations.
Timing: the rows are interleaved in `--rounds` rounds (so drifting machine load hits them alike)
and the median of all calls is kept. open3d's OpenMP threads are told to sleep when idle
(OMP_WAIT_POLICY=PASSIVE, unless set) so that they do not spin on the second core while the
other rows run.
"""

import argparse
import math
import os
import statistics
import time

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before open3d loads its OpenMP runtime

import numpy as np  # noqa: E402
from pydrake.perception import PointCloud  # noqa: E402

from drake_push.sensing.descriptor import DescriptorConfig, proximity_descriptor  # noqa: E402


def synthetic_scan(seed: int = 0) -> np.ndarray:
    """(32768, 3) base-frame points: 32 beams x 1024 columns cast into a room with a box.

    Sensor on the arm flange at (0.10, 0, 0.60) in R (m), pitched 35 deg down so that the box's
    front face is in its +-45 deg field of view. Floor z = -0.50 (R is 0.50 m above it),
    walls 3 m away, ceiling 2.5 m up; a 0.40 x 0.40 x 0.80 m box 2 cm ahead of the bumper.
    Range noise 1 cm.
    """
    rng = np.random.default_rng(seed)
    elev = np.radians(np.linspace(43.88, -45.40, 32))
    azim = np.linspace(-np.pi, np.pi, 1024, endpoint=False)
    el, az = np.meshgrid(elev, azim, indexing="ij")
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1).reshape(-1, 3)
    c, s = math.cos(math.radians(35)), math.sin(math.radians(35))
    d = d @ np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])  # pitch down about y
    origin = np.array([0.10, 0.0, 0.60])
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / d

        def slabs(lo, hi):
            t1, t2 = (np.asarray(lo) - origin) * inv, (np.asarray(hi) - origin) * inv
            return np.minimum(t1, t2).max(axis=1), np.maximum(t1, t2).min(axis=1)

        _, t_room = slabs([-3.0, -3.0, -0.50], [3.0, 3.0, 2.50])  # exit distance from inside
        t_in, t_out = slabs([0.32, -0.20, -0.50], [0.72, 0.20, 0.30])
    hit_box = (t_out >= t_in) & (t_in > 0)
    t = np.where(hit_box, np.minimum(t_in, t_room), t_room)
    t = t + rng.normal(0.0, 0.01, t.shape)
    return origin + t[:, None] * d


def _bev_squash(cfg: DescriptorConfig) -> np.ndarray:
    """open3d voxels are cubes of side g_x: scale y by g_x / g_y (from y_min) and drop z."""
    squash = np.diag([1.0, cfg.g_x / cfg.g_y, 0.0, 1.0])
    squash[1, 3] = -cfg.y_min * cfg.g_x / cfg.g_y
    return squash


def open3d_voxel_grid_descriptor(points: np.ndarray, cfg: DescriptorConfig, o3d) -> np.ndarray:
    """The standard open3d pipeline: crop, bird's-eye squash, VoxelGrid within the ROI's bounds,
    get_voxels; each voxel's colour is the mean of its points' colours (AVG pooling), and the
    colours are the points' xyz, so the nearest voxel of each column gives its mean x."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd = pcd.crop(o3d.geometry.AxisAlignedBoundingBox(
        [cfg.x_min, cfg.y_min, cfg.z_min], [cfg.x_max, cfg.y_max, cfg.z_max]))
    pcd.colors = pcd.points
    pcd.transform(_bev_squash(cfg))
    grid = o3d.geometry.VoxelGrid.create_from_point_cloud_within_bounds(
        pcd, cfg.g_x, [cfg.x_min, 0.0, -cfg.g_x / 2], [cfg.x_max, cfg.S * cfg.g_x, cfg.g_x / 2])
    end_x = np.full(cfg.S, cfg.x_max)
    voxels = grid.get_voxels()
    if voxels:
        s = np.clip([v.grid_index[1] for v in voxels], 0, cfg.S - 1)
        np.minimum.at(end_x, s, [v.color[0] for v in voxels])  # the nearest cell's mean is the min
    return np.abs(end_x - cfg.start_x)


def open3d_descriptor(points: np.ndarray, cfg: DescriptorConfig, o3d) -> np.ndarray:
    """Same descriptor through open3d's down-sampler: crop, bird's-eye squash, voxel means,
    nearest cell per column."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd = pcd.crop(o3d.geometry.AxisAlignedBoundingBox(
        [cfg.x_min, cfg.y_min, cfg.z_min], [cfg.x_max, cfg.y_max, cfg.z_max]))
    pcd.transform(_bev_squash(cfg))
    down, _, _ = pcd.voxel_down_sample_and_trace(
        cfg.g_x, [cfg.x_min, 0.0, -cfg.g_x / 2], [cfg.x_max, cfg.S * cfg.g_x, cfg.g_x / 2])
    means = np.asarray(down.points)  # one mean point per occupied cell
    end_x = np.full(cfg.S, cfg.x_max)
    if len(means):
        s = np.clip(np.floor(means[:, 1] / cfg.g_x).astype(int), 0, cfg.S - 1)
        np.minimum.at(end_x, s, means[:, 0])  # cell means are ordered by cell, so min = nearest
    return np.abs(end_x - cfg.start_x)


def loop_descriptor(points: np.ndarray, cfg: DescriptorConfig) -> np.ndarray:
    """Per-point Python loop over the paper's equations."""
    M, S = cfg.M, cfg.S
    nearest = [M] * S
    sums = [0.0] * S
    counts = [0] * S
    for x, y, z in points.tolist():
        if not (cfg.x_min < x < cfg.x_max and cfg.y_min < y < cfg.y_max and cfg.z_min < z < cfg.z_max):
            continue
        m = min(math.floor((x - cfg.x_min) / cfg.g_x + 1e-9), M - 1)
        s = min(math.floor((y - cfg.y_min) / cfg.g_y + 1e-9), S - 1)
        if m < nearest[s]:
            nearest[s], sums[s], counts[s] = m, x, 1
        elif m == nearest[s]:
            sums[s] += x
            counts[s] += 1
    end_x = [sums[s] / counts[s] if counts[s] else cfg.x_max for s in range(S)]
    return np.abs(np.array(end_x) - cfg.start_x)


def interleaved_medians(rows: dict, rounds: int, seconds_per_row: float = 0.15) -> dict:
    """{name: median seconds per call} over `rounds` rounds that each time every row for about
    `seconds_per_row`, in turn."""
    for fn, _ in rows.values():
        fn()  # warm up
    samples = {name: [] for name in rows}
    for _ in range(rounds):
        for name, (fn, repeats) in rows.items():
            for _ in range(repeats):
                t0 = time.perf_counter()
                fn()
                samples[name].append(time.perf_counter() - t0)
    return {name: statistics.median(v) for name, v in samples.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    cfg = DescriptorConfig().validate()
    points = synthetic_scan()
    in_roi = int(np.sum(np.all((points > [cfg.x_min, cfg.y_min, cfg.z_min])
                               & (points < [cfg.x_max, cfg.y_max, cfg.z_max]), axis=1)))
    print(f"scan: {len(points)} points, {in_roi} in the ROI; load average "
          + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    cloud = PointCloud(len(points))
    cloud.mutable_xyzs()[:] = points.T  # float32, as the LiDAR System publishes it

    reference = proximity_descriptor(points, cfg)
    np.testing.assert_allclose(proximity_descriptor(cloud, cfg), reference, atol=1e-6,
                               err_msg="PointCloud input disagrees")
    rows = {"vectorised": (lambda: proximity_descriptor(points, cfg), 300),
            "vectorised, PointCloud": (lambda: proximity_descriptor(cloud, cfg), 300)}
    try:
        import open3d as o3d
    except Exception as exc:  # noqa: BLE001 - any import failure just skips the rows
        print(f"open3d: import failed ({exc}); rows skipped")
    else:
        for name, fn in (("open3d VoxelGrid", open3d_voxel_grid_descriptor),
                         ("open3d down-sample", open3d_descriptor)):
            np.testing.assert_allclose(fn(points, cfg, o3d), reference, atol=1e-9,
                                       err_msg=f"{name} disagrees")
            rows[name] = ((lambda fn=fn: fn(points, cfg, o3d)), 60)
    np.testing.assert_allclose(loop_descriptor(points, cfg), reference, atol=1e-9,
                               err_msg="loop disagrees")
    rows["python loop"] = (lambda: loop_descriptor(points, cfg), 2)
    print("descriptors agree: " + " ".join(f"{v:.3f}" for v in reference))

    times = interleaved_medians(rows, args.rounds)
    base = times["vectorised"]
    for name, t in times.items():
        print(f"{name:24s} {t * 1e3:9.3f} ms")
    for name, t in times.items():
        if name != "vectorised":
            print(f"{name} / vectorised = {t / base:.1f}x")
    print(f"goal: vectorised <= 0.3 ms per scan: {'met' if base <= 3e-4 else 'NOT met'}")
    for name in ("open3d VoxelGrid", "open3d down-sample"):
        if name in times:
            ratio = times[name] / base
            print(f"goal: >= 5x faster than {name}: {'met' if ratio >= 5 else 'NOT met'} "
                  f"({ratio:.1f}x)")


if __name__ == "__main__":
    main()
