"""Cost per 10 Hz frame of the visual sensors, against the plant measured in the same run, and
the closed-loop real-time factor of the data-collection system against the plain tactile one.

    python benchmarks/bench_sensors.py [--frames 200] [--sim-time 20] [--parallel 2]
                                       [--closed-loop-only]

Baseline: the pushing world alone (discrete hydroelastic plant, 10 ms steps) simulating 0.1 s,
i.e. the physics of one sensor period. Rows:
  - each sensor's frame as its periodic event computes it (renders + lookup / noise), called
    directly, and each descriptor step on that frame (median of `--frames` calls);
  - the marginal wall time per frame of whole Diagrams (plant + LiDAR path, plant + RGB-D path)
    over the plant alone, which also counts Drake's event and port overhead. These are measured
    after 0.3 s of warm-up: a new Context clones the renderer and llvmpipe compiles its shaders
    during the first frame (20-40 ms once per Context, i.e. once per trial);
  - the closed loop: `tactile` (skin -> RPS, no cameras) and `tactile_record` (the same plus the
    recording LiDAR and RGB-D camera, `record_sensors: true`), built with
    `build_system(load_system_config(name), [2, 2])` and simulated for `--sim-time` s in 0.1 s
    steps as a trial does (shader compilation included), alternating, median of `--repeats`;
    then `--parallel` processes run `tactile_record` at once (as a campaign's process pool
    does), giving the machine's throughput and the projected time of the paper's campaign.
Scene for the per-frame rows: the paper box 0.15 m ahead of the bumper, the robot driving at
0.05 m/s. Goals: LiDAR <= 1.5 ms (issue 17; 3 ms before) and RGB-D <= 5 ms per frame; the
paper's data collection (192 trials of ~110 s simulated) within 40 min on 2 cores. Rendering is CPU-only here (Mesa llvmpipe
through EGL). Wall times on a shared machine are noisy: the load average is printed first.
"""

import argparse
import dataclasses
import multiprocessing
import os
import statistics
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_push.sensing.descriptor import DescriptorConfig, edge_descriptor, proximity_descriptor
from drake_push.sensing.descriptor_systems import (
    RgbdDescriptorConfig,
    rgbd_edge_points,
    roi_pixels,
)
from drake_push.sensing.lidar import LidarConfig
from drake_push.sensing.lidar_beams import to_point_cloud
from drake_push.sensing.rendering import add_renderer, robot_boxes
from drake_push.sensing.rgbd import RgbdCameraConfig
from drake_push.sensing.segmentation import CameraModel, DepthSegmenter
from drake_push.sensing.visual import VisualSensorsConfig, add_visual_sensors
from drake_push.sim.world import ObjectPlacement, WorldConfig, add_world
from drake_push.station.builder import build_system
from drake_push.station.config import load_system_config

PAPER_TRIALS = 192
PAPER_TRIAL_TIME = 110.0
TWO_PROCESS_SPEEDUP = 1.8
"""Throughput of two processes over one, as measured on a 2-core machine."""


def build(lidar: bool, rgbd: bool, lidar_config: LidarConfig | None = None,
          renderer: bool = False, **rgbd_overrides):
    """(diagram, world, sensors) of the bench scene; `renderer` adds the renderer (and its
    floor) to a world without sensors."""
    descriptor = rgbd_overrides.pop("rgbd_descriptor", None)
    builder = DiagramBuilder()
    world = add_world(builder, WorldConfig(placement=ObjectPlacement(gap=0.15)))
    sensors = None
    if renderer and not (lidar or rgbd):
        add_renderer(world)
    if lidar or rgbd:
        config = VisualSensorsConfig(lidar_enabled=lidar, rgbd_enabled=rgbd,
                                     lidar=lidar_config or LidarConfig(),
                                     rgbd=RgbdCameraConfig(**rgbd_overrides))
        if descriptor is not None:
            config = dataclasses.replace(config, rgbd_descriptor=descriptor)
        sensors = add_visual_sensors(builder, world, config)
    drive = builder.AddSystem(ConstantVectorSource([0.0, 0.0, 0.0, 0.05, 0.0, 0.0]))
    builder.Connect(drive.get_output_port(), world.plant.get_desired_state_input_port(world.base))
    return builder.Build(), world, sensors


def median_ms(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * statistics.median(times)


def simulated_ms_per_period(diagram, periods: int, rounds: int = 3, warm_up: float = 0.3
                            ) -> float:
    """Median over `rounds` of the wall time (ms) per simulated 0.1 s, after `warm_up` s."""
    results = []
    for _ in range(rounds):
        simulator = Simulator(diagram)
        simulator.Initialize()
        simulator.AdvanceTo(warm_up)
        start = time.perf_counter()
        simulator.AdvanceTo(warm_up + 0.1 * periods)
        results.append(1e3 * (time.perf_counter() - start) / periods)
    return statistics.median(results)


def closed_loop_seconds(name: str, sim_time: float) -> float:
    """Wall time (s) of `sim_time` simulated seconds of the system `name` towards (2, 2)."""
    system = build_system(load_system_config(name), [2.0, 2.0])
    simulator = Simulator(system.diagram)
    start = time.perf_counter()
    simulator.Initialize()
    for k in range(1, int(round(sim_time / 0.1)) + 1):
        simulator.AdvanceTo(0.1 * k)
    return time.perf_counter() - start


def _parallel_worker(name: str, sim_time: float, barrier, results) -> None:
    system = build_system(load_system_config(name), [2.0, 2.0])
    simulator = Simulator(system.diagram)
    barrier.wait()  # all processes simulate at the same time
    start = time.perf_counter()
    simulator.Initialize()
    for k in range(1, int(round(sim_time / 0.1)) + 1):
        simulator.AdvanceTo(0.1 * k)
    results.put(time.perf_counter() - start)


def parallel_seconds(name: str, sim_time: float, processes: int) -> list:
    """Wall times (s) of `processes` simultaneous runs of `sim_time` s of the system `name`."""
    context = multiprocessing.get_context("spawn")
    barrier, results = context.Barrier(processes), context.Queue()
    workers = [context.Process(target=_parallel_worker, args=(name, sim_time, barrier, results))
               for _ in range(processes)]
    for worker in workers:
        worker.start()
    walls = [results.get() for _ in workers]
    for worker in workers:
        worker.join()
    return walls


def closed_loop_rows(sim_time: float, repeats: int, processes: int) -> list:
    walls = {"tactile": [], "tactile_record": []}
    for _ in range(repeats):
        for name in walls:  # alternate, so machine noise hits both alike
            walls[name].append(closed_loop_seconds(name, sim_time))
    plain, record = (statistics.median(walls[n]) for n in ("tactile", "tactile_record"))
    rows = [(f"closed loop, {sim_time:g} s simulated (median of {repeats}):", None, ""),
            ("  tactile: real-time factor", sim_time / plain, "x"),
            ("  tactile_record (+ LiDAR + RGB-D recording): real-time factor",
             sim_time / record, "x"),
            ("  tactile_record / tactile wall time", record / plain, "ratio"),
            ("  sensors' share of the tactile_record wall time", 1.0 - plain / record, "%")]
    throughput = TWO_PROCESS_SPEEDUP * sim_time / record
    how = f"assumed x{TWO_PROCESS_SPEEDUP} for 2 processes"
    if processes > 1:
        parallel = parallel_seconds("tactile_record", sim_time, processes)
        throughput = processes * sim_time / max(parallel)
        how = f"{processes} processes measured"
        rows.append((f"  tactile_record, {processes} processes at once: real-time factor of "
                     "each (mean)", statistics.mean(sim_time / w for w in parallel), "x"))
        rows.append(("  ... machine throughput (simulated s per wall s)", throughput, "x"))
    rows.append((f"  paper campaign ({PAPER_TRIALS} trials x {PAPER_TRIAL_TIME:g} s), {how}",
                 PAPER_TRIALS * PAPER_TRIAL_TIME / throughput / 60.0, "min"))
    return rows


def frame_rows(n: int) -> list:
    base_diagram, _, _ = build(lidar=False, rgbd=False)
    periods = max(10, n // 10)
    base = simulated_ms_per_period(base_diagram, periods)
    rows = [("plant alone, 0.1 s (baseline)", base, "ms")]

    diagram, world, sensors = build(lidar=True, rgbd=True)
    context = diagram.CreateDefaultContext()
    lidar, camera = sensors.lidar, sensors.rgbd_camera
    qo = lidar.get_query_object_input_port().Eval(lidar.GetMyContextFromRoot(context))
    rng = np.random.default_rng(0)
    rows.append((f"lidar frame: {len(lidar.cameras)} depth renders "
                 + " + ".join(f"{c.width}x{c.height}" for c in lidar.cameras)
                 + f", {lidar.lookup.size} beams",
                 median_ms(lambda: to_point_cloud(lidar.scan(qo, rng)), n), "ms"))
    rows.append(("  of which the depth renders", median_ms(lambda: lidar.render_depths(qo), n),
                 "ms"))
    cloud = to_point_cloud(lidar.scan(qo, rng))
    rows.append((f"lidar descriptor ({cloud.size()} points, PointCloud as the System gets it)",
                 median_ms(lambda: proximity_descriptor(cloud), n), "ms"))

    cfg = camera.config
    rows.append((f"rgbd frame (default): depth {cfg.width}x{cfg.height} + noise",
                 median_ms(lambda: camera.render_images(qo, rng), n), "ms"))
    variants = {}
    for label, overrides in (("  + colour render", dict(render_color=True)),
                             ("  + label render", dict(render_label=True)),
                             ("  at 424x240, colour + label (the previous default)",
                              dict(width=424, height=240, render_color=True,
                                   render_label=True))):
        d, _, s = build(lidar=False, rgbd=True, **overrides)
        cam = s.rgbd_camera
        q = cam.get_query_object_input_port().Eval(
            cam.GetMyContextFromRoot(d.CreateDefaultContext()))
        variants[label] = (cam, q)
        rows.append((label, median_ms(lambda: cam.render_images(q, rng), n), "ms"))

    color_camera, color_qo = variants["  + colour render"]
    color, depth, _ = color_camera.render(color_qo, rng)
    model = CameraModel(camera.K, camera.X_RC, cfg.width, cfg.height)
    segmenter = DepthSegmenter()
    segmenter.reset(model, exclude_boxes=robot_boxes(world))
    segmenter.segment(None, depth)
    rows.append(("rgbd DepthSegmenter (tracking)",
                 median_ms(lambda: segmenter.segment(None, depth), n), "ms"))
    mask = segmenter.segment(None, depth)
    rays = model.rays_R().astype(np.float32)
    origin = model.X_RC_matrix()[:3, 3]
    roi = DescriptorConfig()

    def roi_mask_edges():  # what RgbdDescriptor does after the segmenter, by default
        clipped = roi_pixels(mask, depth, rays, origin, roi)
        return edge_descriptor(rgbd_edge_points(clipped.view(np.uint8) * np.uint8(255), depth,
                                                clipped, camera.K, camera.X_RC), roi)

    rows.append(("rgbd ROI mask + edges + back-projection + descriptor (default)",
                 median_ms(roi_mask_edges, n), "ms"))
    rows.append(("rgbd colour edges + back-projection + descriptor (paper)", median_ms(
        lambda: edge_descriptor(rgbd_edge_points(color, depth, mask, camera.K, camera.X_RC)),
        n), "ms"))

    for label, lidar_on, rgbd_on, overrides in (
            ("plant + lidar path", True, False, {}),
            (f"plant + rgbd path (default: {cfg.width}x{cfg.height} depth, depth segmenter, "
             "ROI-mask edges)", False, True, {}),
            ("plant + rgbd path (previous default: 424x240 colour + label, colour edges)",
             False, True, dict(width=424, height=240, render_color=True, render_label=True,
                               rgbd_descriptor=RgbdDescriptorConfig(edge_source="color")))):
        d, _, _ = build(lidar=lidar_on, rgbd=rgbd_on, **overrides)
        per_period = simulated_ms_per_period(d, periods)
        rows.append((f"{label}: marginal per frame", per_period - base, "ms"))
        rows.append(("  real-time factor", 100.0 / per_period, "x"))
    rows.append(("real-time factor of the plant alone", 100.0 / base, "x"))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="repeats per per-frame row")
    parser.add_argument("--sim-time", type=float, default=20.0,
                        help="simulated seconds per closed-loop run")
    parser.add_argument("--repeats", type=int, default=3, help="closed-loop runs per system")
    parser.add_argument("--parallel", type=int, default=2,
                        help="processes running tactile_record at once (1: skip)")
    parser.add_argument("--closed-loop-only", action="store_true",
                        help="only the closed-loop rows")
    args = parser.parse_args()
    print("load average (1, 5, 15 min): " + " ".join(f"{x:.2f}" for x in os.getloadavg())
          + f"; LP_NUM_THREADS={os.environ.get('LP_NUM_THREADS', 'unset')} (llvmpipe threads)")
    rows = [] if args.closed_loop_only else frame_rows(args.frames)
    rows += closed_loop_rows(args.sim_time, args.repeats, args.parallel)
    base = rows[0][1] if rows[0][2] == "ms" and not args.closed_loop_only else None
    width = max(len(name) for name, _, _ in rows)
    for name, value, unit in rows:
        if value is None:
            print(name)
        elif unit == "ms":
            print(f"{name:<{width}}  {value:8.3f} ms  {value / base:6.2f} x baseline")
        elif unit == "x":
            print(f"{name:<{width}}  {value:8.1f} x real time")
        elif unit == "%":
            print(f"{name:<{width}}  {100 * value:8.1f} %")
        elif unit == "min":
            print(f"{name:<{width}}  {value:8.1f} min")
        else:
            print(f"{name:<{width}}  {value:8.2f}")


if __name__ == "__main__":
    main()
