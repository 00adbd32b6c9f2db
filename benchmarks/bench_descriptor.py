"""Time the proximity descriptor three ways on one synthetic 32k-point OS0-32 scan.

    python benchmarks/bench_descriptor.py

Rows: the vectorised numpy `proximity_descriptor`, an open3d voxel-grid implementation and a
per-point Python loop; all three must agree. Ratios are against the vectorised row of this run.
"""

import math
import statistics
import time

import numpy as np

from drake_push.sensing.descriptor import DescriptorConfig, proximity_descriptor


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


def open3d_descriptor(points: np.ndarray, cfg: DescriptorConfig, o3d) -> np.ndarray:
    """Same descriptor through open3d: crop, bird's-eye squash, voxel means, nearest cell per column."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd = pcd.crop(o3d.geometry.AxisAlignedBoundingBox(
        [cfg.x_min, cfg.y_min, cfg.z_min], [cfg.x_max, cfg.y_max, cfg.z_max]))
    # open3d voxels are cubes of side g_x: scale y by g_x / g_y and drop z (BEV projection).
    squash = np.diag([1.0, cfg.g_x / cfg.g_y, 0.0, 1.0])
    squash[1, 3] = -cfg.y_min * cfg.g_x / cfg.g_y
    pcd.transform(squash)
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


def median_time(fn, repeats: int) -> float:
    fn()  # warm up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    cfg = DescriptorConfig().validate()
    points = synthetic_scan()
    in_roi = int(np.sum(np.all((points > [cfg.x_min, cfg.y_min, cfg.z_min])
                               & (points < [cfg.x_max, cfg.y_max, cfg.z_max]), axis=1)))
    print(f"scan: {len(points)} points, {in_roi} in the ROI")

    reference = proximity_descriptor(points, cfg)
    rows = [("vectorised", median_time(lambda: proximity_descriptor(points, cfg), 2000))]
    try:
        import open3d as o3d
    except Exception as exc:  # noqa: BLE001 - any import failure just skips the row
        print(f"open3d: import failed ({exc}); row skipped")
    else:
        got = open3d_descriptor(points, cfg, o3d)
        np.testing.assert_allclose(got, reference, atol=1e-9, err_msg="open3d disagrees")
        rows.append(("open3d", median_time(lambda: open3d_descriptor(points, cfg, o3d), 300)))
    np.testing.assert_allclose(loop_descriptor(points, cfg), reference, atol=1e-9, err_msg="loop disagrees")
    rows.append(("python loop", median_time(lambda: loop_descriptor(points, cfg), 15)))
    print("descriptors agree: " + " ".join(f"{v:.3f}" for v in reference))

    base = rows[0][1]
    for name, t in rows:
        print(f"{name:12s} {t * 1e3:9.3f} ms")
    for name, t in rows[1:]:
        print(f"{name} / vectorised = {t / base:.1f}x")


if __name__ == "__main__":
    main()
