"""Cost per 10 Hz frame of the visual sensors, against the plant measured in the same run.

    python benchmarks/bench_sensors.py [--frames 200]

Baseline: the pushing world alone (discrete hydroelastic plant, 10 ms steps) simulating 0.1 s,
i.e. the physics of one sensor period. Rows:
  - each sensor's frame as its periodic event computes it (renders + lookup / noise), called
    directly, and each descriptor System's work on that frame;
  - the marginal wall time per frame of whole Diagrams (plant + LiDAR path, plant + RGB-D path)
    over the plant alone, which also counts Drake's event and port overhead.
Scene: the paper box 0.15 m ahead of the bumper, the robot driving at 0.05 m/s. Goals: LiDAR
<= 3 ms, RGB-D <= 5 ms per frame. Rendering is CPU-only here (Mesa llvmpipe through EGL).
"""

import argparse
import statistics
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_push.sensing.descriptor import edge_descriptor, proximity_descriptor
from drake_push.sensing.descriptor_systems import rgbd_edge_points
from drake_push.sensing.lidar import to_point_cloud
from drake_push.sensing.rendering import robot_boxes
from drake_push.sensing.rgbd import RgbdCameraConfig
from drake_push.sensing.segmentation import CameraModel, DepthSegmenter
from drake_push.sensing.visual import VisualSensorsConfig, add_visual_sensors
from drake_push.sim.world import ObjectPlacement, WorldConfig, add_world


def build(lidar: bool, rgbd: bool, render_label: bool = False):
    builder = DiagramBuilder()
    world = add_world(builder, WorldConfig(placement=ObjectPlacement(gap=0.15)))
    sensors = None
    if lidar or rgbd:
        sensors = add_visual_sensors(builder, world, VisualSensorsConfig(
            lidar_enabled=lidar, rgbd_enabled=rgbd,
            rgbd=RgbdCameraConfig(render_label=render_label)))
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


def simulated_ms_per_period(diagram, periods: int, rounds: int = 3) -> float:
    """Median over `rounds` of the wall time (ms) per simulated 0.1 s."""
    results = []
    for _ in range(rounds):
        simulator = Simulator(diagram)
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(0.1 * periods)
        results.append(1e3 * (time.perf_counter() - start) / periods)
    return statistics.median(results)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="repeats per row")
    args = parser.parse_args()
    n = args.frames

    base_diagram, _, _ = build(lidar=False, rgbd=False)
    base = simulated_ms_per_period(base_diagram, periods=max(10, n // 10))

    diagram, world, sensors = build(lidar=True, rgbd=True)
    context = diagram.CreateDefaultContext()
    lidar, camera = sensors.lidar, sensors.rgbd_camera
    qo = lidar.query_object_input.Eval(lidar.GetMyContextFromRoot(context))
    labelled_diagram, _, labelled = build(lidar=False, rgbd=True, render_label=True)
    labelled_camera = labelled.rgbd_camera
    labelled_qo = labelled_camera.query_object_input.Eval(
        labelled_camera.GetMyContextFromRoot(labelled_diagram.CreateDefaultContext()))
    rng = np.random.default_rng(0)
    rows = [("plant alone, 0.1 s (baseline)", base)]

    rows.append((f"lidar frame: {len(lidar.cameras)} depth renders "
                 + " + ".join(f"{c.width}x{c.height}" for c in lidar.cameras)
                 + f", {lidar.lookup.size} beams",
                 median_ms(lambda: to_point_cloud(lidar.scan(qo, rng)), n)))
    rows.append(("  of which the depth renders",
                 median_ms(lambda: lidar.render_depths(qo), n)))
    points = lidar.scan(qo, rng)
    rows.append((f"lidar descriptor ({len(points)} points)",
                 median_ms(lambda: proximity_descriptor(points), n)))

    cfg = camera.config
    rows.append((f"rgbd frame: colour + depth {cfg.width}x{cfg.height} + noise",
                 median_ms(lambda: camera.render_images(qo, rng), n)))
    rows.append(("  rgbd frame with the label image too",
                 median_ms(lambda: labelled_camera.render_images(labelled_qo, rng), n)))
    color, depth, _ = camera.render(qo, rng)
    model = CameraModel(camera.K, camera.X_RC, cfg.width, cfg.height)
    segmenter = DepthSegmenter()
    segmenter.reset(model, exclude_boxes=robot_boxes(world))
    segmenter.segment(color, depth)
    rows.append(("rgbd DepthSegmenter (tracking)",
                 median_ms(lambda: segmenter.segment(color, depth), n)))
    mask = segmenter.segment(color, depth)
    rows.append(("rgbd edges + back-projection + descriptor", median_ms(
        lambda: edge_descriptor(rgbd_edge_points(color, depth, mask, camera.K, camera.X_RC)),
        n)))

    periods = max(10, n // 10)
    for label, lidar_on, rgbd_on in (("plant + lidar path", True, False),
                                     ("plant + rgbd path (depth segmenter)", False, True)):
        d, _, _ = build(lidar=lidar_on, rgbd=rgbd_on)
        per_period = simulated_ms_per_period(d, periods)
        rows.append((f"{label}: marginal per frame", per_period - base))
        rows.append((f"  real-time factor of {label}", 100.0 / per_period))
    rows.append(("  real-time factor of the plant alone", 100.0 / base))

    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        if name.strip().startswith("real-time factor"):
            print(f"{name:<{width}}  {value:8.1f} x real time")
        else:
            print(f"{name:<{width}}  {value:8.3f} ms  {value / base:6.2f} x baseline")


if __name__ == "__main__":
    main()
