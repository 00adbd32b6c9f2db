"""Cost of one emulated OS0-32 frame, split into the depth renders and the Python that turns them
into returns, against earlier implementations on the same renders and in a Diagram, in one
process.

Scene: the paper box 0.15 m ahead of the bumper (as in bench_sensors.py). The renders of one
frame are taken once; two references and the current `Lidar.scan` path must give the same
returns to the bit:
  - `reference_scan`: the sampling and point assembly before issue 17;
  - `b524a13_scan` + `b524a13_frame`: the code before the copy-free frame (commit b524a13):
    returns gathered in two takes and scaled by broadcasting over (N, 3), noise from
    `rng.normal`, a new PointCloud copied into the state.
Every comparison takes its calls in turn, one call at a time (`interleaved_ms`, median of
`--frames` calls each), so that a change of the machine's load hits all alike: the returns
from the same renders; whole frames (renders + returns + the state's PointCloud) of b524a13,
the current code, the current code with `vertical_pitch_deg` 0.75 (opt-in; the default is
0.5) and with `backend: raycast` (no renders: each beam cast in closed form); one render
from the first camera's pose at other image sizes (how the cost grows with the pixel count); the issue's render leads (one camera for the whole ROI, coarser image rows)
against the default renders. Each image size renders in a Context (renderer) of its own. Last,
Diagrams (the plant plus a Lidar of each kind and its LidarDescriptor, as bench_sensors.py
builds them) are run in turn: the wall time per simulated 0.1 s over the plant's alone is the
LiDAR's marginal cost per frame inside a Diagram (its event, the renderer's pose updates at
every plant step, renders, Python). Wall times on a shared machine are noisy: compare the
ratios.

    python benchmarks/bench_lidar_frame.py [--frames 300] [--diagram-frames 20] [--rounds 40]
"""

import argparse
import os
import statistics
import time

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import ClippingRange, DepthRenderCamera, RenderCameraCore
from pydrake.perception import PointCloud
from pydrake.systems.sensors import CameraInfo

import drake_push.sensing.lidar as lidar_module
from bench_sensors import build, simulated_ms_per_period
from drake_push.sensing.lidar import Lidar, LidarConfig
from drake_push.sensing.lidar_beams import (
    SMOOTH_TOLERANCE,
    beam_directions,
    beams_through_box,
    fill_point_cloud,
    fit_cameras,
    sample_beam_ranges,
    to_point_cloud,
)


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


def _kept_returns(lidar, depths, rng, sampler):
    """(ranges (N,), smooth (N,), indices of the kept beams) of `Lidar.scan`'s body before
    issue 17 on given renders, the beams' ranges sampled by `sampler`."""
    cfg, lookup = lidar.config, lidar.lookup
    flat = depths[0].ravel() if len(depths) == 1 else np.concatenate(
        [d.ravel() for d in depths])
    ranges, smooth = sampler(flat, lookup, cfg.interpolation)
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
    return ranges, smooth, np.flatnonzero(keep)


def reference_scan(lidar, depths, rng):
    """`Lidar.scan` before issue 17, on given renders."""
    lookup = lidar.lookup
    ranges, smooth, k = _kept_returns(lidar, depths, rng, reference_sample_beam_ranges)
    points = np.where(smooth[:, None], lookup.beam_dir, lookup.pixel_dir).take(k, axis=0)
    points *= ranges.take(k)[:, None]
    points += lookup.origin
    return points


def b524a13_scan(lidar, depths, rng):
    """`Lidar.scan` at commit b524a13, on given renders (its beam sampling is today's, which
    gives the same ranges to the bit)."""
    lookup = lidar.lookup
    ranges, smooth, k = _kept_returns(lidar, depths, rng, sample_beam_ranges)
    points = lookup.beam_dir.take(k, axis=0)
    rough = np.flatnonzero(~smooth.take(k))
    if rough.size:
        points[rough] = lookup.pixel_dir.take(k.take(rough), axis=0)
    points *= ranges.take(k)[:, None]
    points += lookup.origin
    return points


def b524a13_frame(lidar, query_object, rng, state):
    """What `Lidar._scan` did per frame at b524a13: render, scan, a new PointCloud set into the
    (abstract) state."""
    points = b524a13_scan(lidar, lidar.render_depths(query_object), rng)
    state.set_value(to_point_cloud(points))


def current_frame(lidar, query_object, rng, state):
    """What `Lidar._scan` does per frame now (the state's cloud filled in place)."""
    fill_point_cloud(state.get_mutable_value(), lidar.scan(query_object, rng))


class B524a13Lidar(Lidar):
    """A Lidar whose periodic event is the b524a13 one."""

    def _scan(self, context, state):
        frame = int(context.get_discrete_state(self._frame_state).GetAtIndex(0))
        state.get_mutable_discrete_state(self._frame_state).SetAtIndex(0, frame + 1)
        points = b524a13_scan(
            self, self.render_depths(self.get_query_object_input_port().Eval(context)),
            self.frame_generator(frame))
        state.get_mutable_abstract_state(self._cloud_state).set_value(to_point_cloud(points))


def interleaved_ms(calls: dict, repeats: int) -> dict:
    """Median wall time (ms) of each call in `calls` (name -> function), the calls taken in
    turn, one at a time, `repeats` times (so a change of the machine's load hits all alike)."""
    times = {name: [] for name in calls}
    for fn in calls.values():
        fn()
    for _ in range(repeats):
        for name, fn in calls.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
    return {name: 1e3 * statistics.median(t) for name, t in times.items()}


def query_object_of(lidar, diagram):
    return lidar.get_query_object_input_port().Eval(
        lidar.GetMyContextFromRoot(diagram.CreateDefaultContext()))


def own_renderer(keep: list):
    """(lidar, query object) of a new default scene: its own Context, hence its own renderer,
    whose window keeps one size (a renderer resizes its window for each new image size, about
    0.1 ms, which calls taken in turn at different sizes would otherwise all pay). The Diagram
    is appended to `keep`, which must outlive the query object."""
    diagram, _, sensors = build(lidar=True, rgbd=False)
    keep.append(diagram)
    return sensors.lidar, query_object_of(sensors.lidar, diagram)


def diagram_rows(frames: int, rounds: int) -> None:
    """Marginal wall time per simulated 0.1 s of the plant + a Lidar over the plant alone, for
    the b524a13 Lidar, the current one, the current one with 0.75 deg rows and with
    `backend: raycast` (whose world has no renderer), taken in turn
    (median of `rounds` runs of `frames` frames each, after 0.3 s of warm-up); and of the plant
    with the renderer but no sensor (SceneGraph updates the renderer's poses at every plant
    step, whether anything renders or not)."""
    diagrams = {"plant": build(lidar=False, rgbd=False)[0],
                "the renderer alone (no Lidar)": build(lidar=False, rgbd=False,
                                                       renderer=True)[0]}
    lidar_module.Lidar = B524a13Lidar  # add_lidar builds this one
    try:
        diagrams["b524a13"], _, sensors = build(lidar=True, rgbd=False)
    finally:
        lidar_module.Lidar = Lidar
    assert isinstance(sensors.lidar, B524a13Lidar)
    diagrams["current"] = build(lidar=True, rgbd=False)[0]
    diagrams["current, vertical_pitch_deg 0.75"] = build(
        lidar=True, rgbd=False, lidar_config=LidarConfig(vertical_pitch_deg=0.75))[0]
    diagrams["current, backend raycast"] = build(
        lidar=True, rgbd=False, lidar_config=LidarConfig(backend="raycast"))[0]
    walls = {name: [] for name in diagrams}
    for _ in range(rounds):
        for name, diagram in diagrams.items():
            walls[name].append(simulated_ms_per_period(diagram, frames, rounds=1))
    ms = {name: statistics.median(w) for name, w in walls.items()}
    plant = ms.pop("plant")
    print(f"in a Diagram ({frames} frames x {rounds} runs each, in turn, median): plant alone "
          f"{plant:7.3f} ms per 0.1 s; the LiDAR's marginal per frame:")
    old = ms["b524a13"] - plant
    for name, value in ms.items():
        print(f"  {name:<33s} {value - plant:7.3f} ms  {(value - plant) / old:5.2f}x b524a13")


def lead_rows(lidar, query_object, frames: int) -> None:
    """The issue's render leads, timed in turn with the default renders of `lidar`."""
    cfg = lidar.config
    # One camera for the ROI's beams (max_sector_deg past the ROI's azimuth span).
    cov = cfg.coverage
    dirs_L = beam_directions(cfg.elevations_deg, cfg.columns).reshape(-1, 3)
    through = beams_through_box(lidar.X_RL.translation(),
                                dirs_L @ lidar.X_RL.rotation().matrix().T,
                                [cov.x_min, cov.y_min, cov.z_min],
                                [cov.x_max, cov.y_max, cov.z_max], cfg.min_range, cfg.max_range)
    (one,), _ = fit_cameras(dirs_L[through], cfg.pixel_pitch_deg, 179.0)
    camera = lidar._depth_cameras[0]
    single = DepthRenderCamera(
        RenderCameraCore(camera.core().renderer_name(), one.info(), camera.core().clipping(),
                         camera.core().sensor_pose_in_camera_body()), camera.depth_range())
    X_PC = cfg.mount.pose().multiply(one.X_LC)
    pixels = sum(c.width * c.height for c in lidar.cameras)
    keep = []  # the other diagrams stay alive while their query objects are used
    own, single_qo = own_renderer(keep)
    calls = {f"default: {len(lidar.cameras)} renders ({pixels} px)":
             lambda: lidar.render_depths(query_object),
             f"one camera for the ROI, {one.width}x{one.height} ({one.width * one.height} px)":
             lambda: single_qo.RenderDepthImage(single, own._parent_frame_id, X_PC)}
    for pitch in (0.75, 1.0):
        diagram, _, sensors = build(lidar=True, rgbd=False,
                                    lidar_config=LidarConfig(vertical_pitch_deg=pitch))
        other, qo = sensors.lidar, query_object_of(sensors.lidar, diagram)
        keep.append((diagram, qo))
        cams = " + ".join(f"{c.width}x{c.height}" for c in other.cameras)
        calls[f"vertical_pitch_deg {pitch:4.2f}: {cams}"] = \
            lambda other=other, qo=qo: other.render_depths(qo)
    ms = interleaved_ms(calls, frames)
    default = next(iter(ms.values()))
    print("leads, renders timed in turn with the default ones:")
    for name, value in ms.items():
        print(f"  {name:<45s} {value:7.3f} ms  {value / default:5.2f}x")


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
    parser.add_argument("--diagram-frames", type=int, default=20,
                        help="frames per Diagram run")
    parser.add_argument("--rounds", type=int, default=40, help="Diagram runs of each kind")
    args = parser.parse_args()
    print("load average (1, 5, 15 min): " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    diagram, _, sensors = build(lidar=True, rgbd=False)
    lidar = sensors.lidar
    query_object = query_object_of(lidar, diagram)
    depths = [d.copy() for d in lidar.render_depths(query_object)]
    for seed in range(5):
        a = reference_scan(lidar, depths, np.random.default_rng(seed))
        b = b524a13_scan(lidar, depths, np.random.default_rng(seed))
        c = current_scan(lidar, depths, np.random.default_rng(seed))
        if not (np.array_equal(a, c) and np.array_equal(b, c)):
            raise SystemExit("Lidar.scan differs from a reference on the same renders")
        old, new = Value(PointCloud(0)), Value(PointCloud(7))
        b524a13_frame(lidar, query_object, np.random.default_rng(seed), old)
        current_frame(lidar, query_object, np.random.default_rng(seed), new)
        if not np.array_equal(old.get_value().xyzs(), new.get_value().xyzs()):
            raise SystemExit("the frame's PointCloud differs from b524a13's")
    rng = np.random.default_rng(0)
    pixels = sum(c.width * c.height for c in lidar.cameras)
    print(f"{len(lidar.cameras)} renders, {pixels} pixels, {lidar.lookup.size} beams; "
          "same returns and clouds to the bit: yes")
    ms = interleaved_ms({"reference": lambda: reference_scan(lidar, depths, rng),
                         "b524a13": lambda: b524a13_scan(lidar, depths, rng),
                         "current": lambda: current_scan(lidar, depths, rng),
                         "renders": lambda: lidar.render_depths(query_object)}, args.frames)
    ref, old, cur = ms["reference"], ms["b524a13"], ms["current"]
    print(f"renders                         {ms['renders']:7.3f} ms")
    print(f"returns from renders, reference {ref:7.3f} ms")
    print(f"returns from renders, b524a13   {old:7.3f} ms  {old / ref:5.2f}x the reference")
    print(f"returns from renders, current   {cur:7.3f} ms  {cur / ref:5.2f}x the reference, "
          f"{cur / old:5.2f}x b524a13")
    # Each kind of frame renders in a Context of its own, so that every call switches the
    # renderer (as in turn they otherwise would only in part).
    keep = []
    old_lidar, old_qo = own_renderer(keep)
    coarse_diagram, _, coarse = build(lidar=True, rgbd=False,
                                      lidar_config=LidarConfig(vertical_pitch_deg=0.75))
    coarse = coarse.lidar
    coarse_qo = query_object_of(coarse, coarse_diagram)
    cast_diagram, _, cast = build(lidar=True, rgbd=False,
                                  lidar_config=LidarConfig(backend="raycast"))
    cast = cast.lidar
    cast_qo = query_object_of(cast, cast_diagram)
    state = Value(PointCloud(0))
    ms = interleaved_ms({
        "b524a13": lambda: b524a13_frame(old_lidar, old_qo, rng, state),
        "current": lambda: current_frame(lidar, query_object, rng, state),
        "coarse": lambda: current_frame(coarse, coarse_qo, rng, state),
        "raycast": lambda: current_frame(cast, cast_qo, rng, state)}, args.frames)
    old = ms["b524a13"]
    print("whole frame (renders + returns + the state's PointCloud), in turn:")
    print(f"  b524a13                                  {old:7.3f} ms")
    print(f"  current                                  {ms['current']:7.3f} ms  "
          f"{ms['current'] / old:5.2f}x b524a13")
    print(f"  current, vertical_pitch_deg 0.75 (opt-in) {ms['coarse']:7.3f} ms  "
          f"{ms['coarse'] / old:5.2f}x b524a13")
    print(f"  current, backend raycast (no renders)    {ms['raycast']:7.3f} ms  "
          f"{ms['raycast'] / old:5.2f}x b524a13, {ms['raycast'] / ms['current']:5.2f}x current")
    camera, X_PC = lidar._depth_cameras[0], lidar._X_PC[0]
    calls = {"the frame's renders": lambda: lidar.render_depths(query_object)}
    for width, height in ((16, 16), (155, 171), (310, 342), (620, 342)):
        sized = DepthRenderCamera(
            RenderCameraCore(camera.core().renderer_name(),
                             CameraInfo(width, height, 200.0, 200.0, width / 2, height / 2),
                             ClippingRange(0.01, 35.1), camera.core().sensor_pose_in_camera_body()),
            camera.depth_range())
        other, qo = own_renderer(keep)
        calls[f"one render, {width}x{height} ({width * height} px)"] = \
            lambda sized=sized, qo=qo, frame=other._parent_frame_id: qo.RenderDepthImage(
                sized, frame, X_PC)
    ms = interleaved_ms(calls, args.frames)
    renders = ms.pop("the frame's renders")
    for label, value in ms.items():
        print(f"{label:<31s} {value:7.3f} ms  {value / renders:5.2f}x the frame's renders")
    lead_rows(lidar, query_object, args.frames)
    diagram_rows(args.diagram_frames, args.rounds)


if __name__ == "__main__":
    main()
