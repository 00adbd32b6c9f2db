"""Cost of one emulated OS0-32 frame, split into the depth renders and the Python that turns them
into returns, against the implementation before issue 17 on the same renders, in one process.

Scene: the paper box 0.15 m ahead of the bumper (as in bench_sensors.py). The renders of one
frame are taken once; the reference (`reference_scan`: the sampling and point assembly as they
were) and the current `Lidar.scan` path must give the same returns to the bit, and are then
timed alternately on those renders, median of `--frames` calls. The renders are timed on their
own, and one render from the first camera's pose at other image sizes shows how their cost grows
with the pixel count, which the emulation's resolution fixes. Wall times on a shared
machine are noisy: compare the ratio.

    python benchmarks/bench_lidar_frame.py [--frames 300]
"""

import argparse
import os
import statistics

import numpy as np
from pydrake.geometry import ClippingRange, DepthRenderCamera, RenderCameraCore
from pydrake.systems.sensors import CameraInfo

from bench_sensors import build, median_ms
from drake_push.sensing.lidar_beams import SMOOTH_TOLERANCE, to_point_cloud


def reference_sample_beam_ranges(depth_flat, lookup, interpolation):
    """`lidar_beams.sample_beam_ranges` before issue 17."""
    near = depth_flat.take(lookup.pixel_index)
    with np.errstate(invalid="ignore"):
        ranges = np.where((near > 0) & (near < np.inf), near * lookup.pixel_scale, np.inf)
    if interpolation != "bilinear":
        return ranges, np.zeros(len(ranges), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        inverse = np.reciprocal(depth_flat.take(lookup.line_index))
        curvature = inverse[:, :-2] + inverse[:, 2:]
        curvature -= inverse[:, 1:-1]
        curvature -= inverse[:, 1:-1]
        np.abs(curvature, out=curvature)
        level = inverse[:, 1:3].min(axis=(0, 1))
        smooth = level > 0
        smooth &= curvature.max(axis=(0, 1)) <= np.float32(SMOOTH_TOLERANCE) * level
        w = lookup.corner_weight32
        blend = w[0] * inverse[0, 1]
        blend += w[1] * inverse[0, 2]
        blend += w[2] * inverse[1, 1]
        blend += w[3] * inverse[1, 2]
        blended = lookup.beam_scale / blend
    return np.where(smooth, blended, ranges), smooth


def reference_scan(lidar, depths, rng):
    """`Lidar.scan` before issue 17, on given renders."""
    cfg, lookup = lidar.config, lidar.lookup
    flat = depths[0].ravel() if len(depths) == 1 else np.concatenate(
        [d.ravel() for d in depths])
    ranges, smooth = reference_sample_beam_ranges(flat, lookup, cfg.interpolation)
    keep = np.isfinite(ranges)
    for own, use in ((lidar._own_beam, smooth), (lidar._own_pixel, ~smooth)):
        if own is not None and own.index.size:
            hit = own.index[own.contains(ranges[own.index]) & use[own.index]]
            keep[hit] = False
    if rng is not None and cfg.range_noise > 0:
        ranges = ranges + rng.normal(0.0, cfg.range_noise, ranges.shape)
    with np.errstate(invalid="ignore"):
        keep &= ranges >= cfg.min_range
        keep &= ranges <= cfg.max_range
    k = np.flatnonzero(keep)
    points = np.where(smooth[:, None], lookup.beam_dir, lookup.pixel_dir).take(k, axis=0)
    points *= ranges.take(k)[:, None]
    points += lookup.origin
    return points


def current_scan(lidar, depths, rng):
    """`Lidar.scan` on given renders (its render call replaced by them)."""
    render = lidar.render_depths
    lidar.render_depths = lambda _query_object: depths
    try:
        return lidar.scan(None, rng)
    finally:
        lidar.render_depths = render


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300)
    args = parser.parse_args()
    print("load average (1, 5, 15 min): " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    diagram, _, sensors = build(lidar=True, rgbd=False)
    lidar = sensors.lidar
    context = diagram.CreateDefaultContext()
    query_object = lidar.get_query_object_input_port().Eval(lidar.GetMyContextFromRoot(context))
    depths = [d.copy() for d in lidar.render_depths(query_object)]
    for seed in range(5):
        a = reference_scan(lidar, depths, np.random.default_rng(seed))
        b = current_scan(lidar, depths, np.random.default_rng(seed))
        if not np.array_equal(a, b):
            raise SystemExit("Lidar.scan differs from the reference on the same renders")
    rng = np.random.default_rng(0)
    reference, current = [], []
    for _ in range(3):  # alternate, so machine noise hits both alike
        reference.append(median_ms(lambda: reference_scan(lidar, depths, rng), args.frames))
        current.append(median_ms(lambda: current_scan(lidar, depths, rng), args.frames))
    ref, cur = statistics.median(reference), statistics.median(current)
    renders = median_ms(lambda: lidar.render_depths(query_object), args.frames)
    frame = median_ms(lambda: to_point_cloud(lidar.scan(query_object, rng)), args.frames)
    pixels = sum(c.width * c.height for c in lidar.cameras)
    print(f"{len(lidar.cameras)} renders, {pixels} pixels, {lidar.lookup.size} beams")
    print(f"renders                         {renders:7.3f} ms")
    print(f"returns from renders, reference {ref:7.3f} ms")
    print(f"returns from renders, current   {cur:7.3f} ms  {cur / ref:5.2f}x the reference")
    print(f"whole frame (renders + returns + PointCloud), current {frame:7.3f} ms")
    print("same returns to the bit: yes")
    camera, X_PC = lidar._depth_cameras[0], lidar._X_PC[0]
    for width, height in ((16, 16), (155, 171), (310, 342), (620, 342)):
        sized = DepthRenderCamera(
            RenderCameraCore(camera.core().renderer_name(),
                             CameraInfo(width, height, 200.0, 200.0, width / 2, height / 2),
                             ClippingRange(0.01, 35.1), camera.core().sensor_pose_in_camera_body()),
            camera.depth_range())
        ms = median_ms(lambda: query_object.RenderDepthImage(sized, lidar._parent_frame_id, X_PC),
                       args.frames)
        label = f"one render, {width}x{height} ({width * height} px)"
        print(f"{label:<31s} {ms:7.3f} ms")


if __name__ == "__main__":
    main()
