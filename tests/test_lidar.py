"""Tests of drake_push.sensing.lidar: the OS0-32 emulated from depth renders.

References are closed-form: analytic ray casts (`raycast.raycast`) of the same beams against
the scene's boxes, cylinders and floor. Default ROI: x (0.30, 0.62), y (-0.30, 0.30); an empty
column reads 0.31, the paper box face at x = 0.45 reads 0.45 - 0.31 = 0.14.
"""

import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.geometry import (
    ClippingRange,
    DepthRange,
    DepthRenderCamera,
    GeometryInstance,
    HalfSpace,
    MakeRenderEngineVtk,
    PerceptionProperties,
    RenderCameraCore,
    RenderEngineVtkParams,
    RenderLabel,
    SceneGraph,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import CameraInfo

from drake_push.sensing.descriptor import DescriptorConfig, proximity_descriptor
from drake_push.sensing.lidar import (
    OS0_32_ELEVATIONS_DEG,
    LidarConfig,
    SensorMount,
    add_lidar,
    beam_spacing_on_plane,
)
from drake_push.sensing.lidar_beams import beam_directions, lidar_points, sample_ranges
from drake_push.sensing.raycast import raycast, scene_primitives
from drake_push.sensing.rendering import (
    RENDER_PIXEL_OFFSET,
    pixel_intrinsics,
    points_in_boxes,
    robot_boxes,
)
from drake_push.sim.world import ObjectPlacement, WorldConfig, add_world

EMPTY = 0.31


def build(obj="box", placement=ObjectPlacement(gap=0.15), **lidar_overrides):
    """(diagram, context, world, lidar) for one scene, noise-free unless overridden."""
    lidar_overrides.setdefault("range_noise", 0.0)
    builder = DiagramBuilder()
    world = add_world(builder, WorldConfig(object=obj, placement=placement))
    lidar = add_lidar(builder, world, LidarConfig(**lidar_overrides))
    diagram = builder.Build()
    return diagram, diagram.CreateDefaultContext(), world, lidar


def query_object(lidar, context):
    return lidar.get_query_object_input_port().Eval(lidar.GetMyContextFromRoot(context))


def analytic_cloud(lidar, world):
    """The emulated beams ray-cast in closed form against the scene, self-filtered like the
    sensor, noise-free."""
    lookup = lidar.lookup
    t, _ = raycast(lookup.origin, lookup.beam_dir, scene_primitives(world))
    cfg = lidar.config
    ok = np.isfinite(t) & (t >= cfg.min_range) & (t <= cfg.max_range)
    points = lookup.origin + t[ok, None] * lookup.beam_dir[ok]
    return points[~points_in_boxes(points, robot_boxes(world, cfg.self_filter_margin))]


@pytest.fixture(scope="module")
def box_scene():
    return build()


def test_beam_table_is_the_os0_32_uniform_model():
    assert len(OS0_32_ELEVATIONS_DEG) == 32
    assert OS0_32_ELEVATIONS_DEG[0] == 43.88 and OS0_32_ELEVATIONS_DEG[-1] == -45.4
    spacing = -np.diff(OS0_32_ELEVATIONS_DEG)
    assert np.all(spacing > 2.7) and np.all(spacing < 3.1)
    dirs = beam_directions(OS0_32_ELEVATIONS_DEG, 1024)
    assert dirs.shape == (32, 1024, 3)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=-1), 1.0)
    np.testing.assert_allclose(np.degrees(np.arcsin(dirs[:, 0, 2])), OS0_32_ELEVATIONS_DEG)


@pytest.mark.parametrize("field, value, message", [
    ("range_noise", -0.01, "lidar.range_noise"),
    ("columns", 0, "lidar.columns"),
    ("dropout_probability", 1.5, "lidar.dropout_probability"),
    ("dropout_mode", "repeat", "lidar.dropout_mode"),
    ("interpolation", "cubic", "lidar.interpolation"),
    ("min_range", 40.0, "lidar.min_range"),
    ("period", 0.0, "lidar.period"),
    ("elevations_deg", [], "lidar.elevations_deg"),
    ("mount", SensorMount(xyz=[0.0, 0.0]), "lidar.mount.xyz"),
    ("seed", -1, "lidar.seed"),
    ("vertical_pitch_deg", 0.0, "lidar.vertical_pitch_deg"),
    ("backend", "optix", "lidar.backend"),
])
def test_config_validate_names_the_field(field, value, message):
    with pytest.raises(ValueError, match=message.replace(".", r"\.")):
        LidarConfig(**{field: value}).validate()


def test_config_loads_from_yaml():
    config = yaml_load_typed(schema=LidarConfig, data="range_noise: 0.02\nmount:\n"
                             "  rpy_deg: [0, 30, 0]\ndropout_mode: empty\n",
                             defaults=LidarConfig())
    assert config.range_noise == 0.02 and config.mount.rpy_deg == [0.0, 30.0, 0.0]
    assert config.dropout_mode == "empty" and config.columns == 1024
    assert yaml_load_typed(schema=LidarConfig, data=yaml_dump_typed(config)) == config


def test_renderer_pixel_convention():
    """RenderEngineVtk draws pixel (i, j) along the ray through (i + 0.5, j + 0.5) of K; with
    `pixel_intrinsics` the rendered depth of an oblique plane matches the closed form."""
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    scene_graph.AddRenderer("r", MakeRenderEngineVtk(RenderEngineVtkParams()))
    source = scene_graph.RegisterSource("test")
    floor = scene_graph.RegisterAnchoredGeometry(
        source, GeometryInstance(RigidTransform(), HalfSpace(), "floor"))
    props = PerceptionProperties()
    props.AddProperty("label", "id", RenderLabel(1))
    scene_graph.AssignRole(source, floor, props)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    qo = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    info = CameraInfo(40, 30, 30.0, 30.0, 17.3, 12.6)
    camera = DepthRenderCamera(RenderCameraCore("r", info, ClippingRange(0.01, 50.0),
                                                RigidTransform()), DepthRange(0.02, 40.0))
    R_WC = RotationMatrix(RollPitchYaw(math.radians(-120), 0, math.radians(20))).multiply(
        RotationMatrix.MakeZRotation(math.radians(30)))
    depth = np.asarray(qo.RenderDepthImage(camera, scene_graph.world_frame_id(),
                                           RigidTransform(R_WC, [0, 0, 1.0])).data)[..., 0]

    def closed_form(K):
        u, v = np.meshgrid(np.arange(40), np.arange(30))
        rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(u.shape)], -1)
        t = -1.0 / (rays @ R_WC.matrix().T)[..., 2]  # the floor z = 0 seen from z = 1
        return np.where(t > 0, t, np.inf)

    K = pixel_intrinsics(info)
    assert K[0, 2] == pytest.approx(17.3 - RENDER_PIXEL_OFFSET)
    ok = np.isfinite(depth) & (closed_form(K) < 30)
    assert ok.sum() > 1000
    assert np.abs(depth[ok] - closed_form(K)[ok]).max() < 1e-4
    documented = np.array([[30.0, 0, 17.3], [0, 30.0, 12.6], [0, 0, 1]])
    assert np.abs(depth[ok] - closed_form(documented)[ok]).max() > 1e-2


def test_default_mount_cameras_and_beams(box_scene):
    _, _, _, lidar = box_scene
    np.testing.assert_allclose(lidar.X_RL.translation(), [0.20, 0.0, 0.60])
    forward = lidar.X_RL.rotation().matrix()[:, 0]
    assert math.degrees(math.asin(-forward[2])) == pytest.approx(45.0)
    assert len(lidar.cameras) == 2  # the ROI spans +-64 deg of azimuth
    assert 5000 < lidar.lookup.size < 8000
    for cam in lidar.cameras:
        assert cam.width * cam.height < 40000


def test_beam_spacing_on_the_projection_plane(box_scene):
    """Ring spacing where the forward column meets the top-plate plane (h_b) inside the ROI:
    3.2-4.2 cm for the default mount, above the paper's g_x = 2 cm (see LidarConfig)."""
    _, _, _, lidar = box_scene
    spacing = beam_spacing_on_plane(lidar.config, lidar.X_RL, 0.0)
    assert len(spacing) >= 6
    assert 0.03 < spacing.min() < spacing.max() < 0.045


def test_box_face_closed_form(box_scene):
    """Box 0.40 m wide, face at x = 0.45: 0.14 m in the 8 columns it covers, 0.31 elsewhere."""
    _, context, world, lidar = box_scene
    points = lidar.scan(query_object(lidar, context))
    d = proximity_descriptor(points)
    covered = np.arange(2, 10)
    np.testing.assert_allclose(d[covered], 0.14, atol=0.01)
    np.testing.assert_allclose(np.delete(d, covered), EMPTY, atol=1e-12)
    face = points[(np.abs(points[:, 1]) < 0.19) & (points[:, 2] > -0.45) & (points[:, 2] < 0.29)
                  & (points[:, 0] < 0.5)]
    assert len(face) > 300
    np.testing.assert_allclose(face[:, 0], 0.45, atol=1e-3)


def test_no_self_returns_and_no_floor_in_roi(box_scene):
    _, context, world, lidar = box_scene
    points = lidar.scan(query_object(lidar, context))
    assert not points_in_boxes(points, robot_boxes(world)).any()
    floor = points[points[:, 2] < -0.49]
    assert len(floor) > 100 and np.all(np.abs(floor[:, 2] + 0.5) < 1e-3)


@pytest.mark.parametrize("obj, placement", [
    ("cylinder", ObjectPlacement(gap=0.15)),
    ("box", ObjectPlacement(gap=0.10, yaw_deg=30.0)),
    ("box", ObjectPlacement(gap=0.05, lateral=0.05, yaw_deg=-35.0)),
])
def test_descriptor_matches_analytic_ray_cast(obj, placement):
    """Cylinder and rotated boxes vs the same beams cast in closed form."""
    _, context, world, lidar = build(obj, placement)
    points = lidar.scan(query_object(lidar, context))
    reference = analytic_cloud(lidar, world)
    got, expected = proximity_descriptor(points), proximity_descriptor(reference)
    np.testing.assert_allclose(got, expected, atol=0.01)
    assert (expected < EMPTY - 0.01).sum() >= 8  # the object is really in the ROI


def test_ranges_match_analytic_ray_cast_per_beam():
    _, context, world, lidar = build("cylinder", ObjectPlacement(gap=0.05, yaw_deg=10))
    flat = np.concatenate([d.ravel() for d in lidar.render_depths(query_object(lidar, context))])
    ranges, dirs = sample_ranges(flat, lidar.lookup)
    t, hit = raycast(lidar.lookup.origin, lidar.lookup.beam_dir, scene_primitives(world))
    both = np.isfinite(ranges) & np.isfinite(t)
    assert both.mean() > 0.95
    error = np.abs(ranges[both] - t[both])
    assert np.median(error) < 5e-4
    assert np.percentile(error, 95) < 5e-3


@pytest.mark.parametrize("interpolation", ["bilinear", "nearest"])
def test_scan_equals_the_reference_pipeline(interpolation):
    """`scan` (self-filter on precomputed distances along each ray) returns what
    `lidar_points(sample_ranges(...))` (self-filter on the points) does, noise included."""
    _, context, world, lidar = build("cylinder", ObjectPlacement(gap=0.0, lateral=0.1),
                                     range_noise=0.01, interpolation=interpolation,
                                     max_range=1.2)
    qo = query_object(lidar, context)
    flat = np.concatenate([d.ravel() for d in lidar.render_depths(qo)])
    ranges, dirs = sample_ranges(flat, lidar.lookup, interpolation)
    noise = np.random.default_rng(3).normal(0.0, 0.01, ranges.shape)
    cfg = lidar.config
    expected = lidar_points(ranges, dirs, lidar.lookup.origin, cfg.min_range, cfg.max_range,
                            noise, robot_boxes(world, cfg.self_filter_margin))
    got = lidar.scan(qo, np.random.default_rng(3))
    assert got.shape == expected.shape and len(got) > 1000
    np.testing.assert_allclose(got, expected, atol=1e-12)
    # the robot was in view: without the self-filter there are more returns
    unfiltered = lidar_points(ranges, dirs, lidar.lookup.origin, cfg.min_range, cfg.max_range,
                              noise)
    assert len(unfiltered) > len(got) + 100


def test_vertical_pitch_sets_the_image_rows():
    _, context, _, lidar = build(vertical_pitch_deg=1.0)
    _, _, _, default = build()
    for cam, ref in zip(lidar.cameras, default.cameras):
        assert cam.width == ref.width and cam.height < 0.55 * ref.height
        assert cam.focal_y == pytest.approx(1 / math.tan(math.radians(1.0)))
    d = proximity_descriptor(lidar.scan(query_object(lidar, context)))
    np.testing.assert_allclose(d[2:10], 0.14, atol=0.01)
    np.testing.assert_allclose(np.delete(d, np.arange(2, 10)), EMPTY)


COARSE_ROWS_SCENES = [(obj, ObjectPlacement(gap=g, yaw_deg=y, lateral=l))
                      for obj in ("box", "cylinder", "nonuniform_box")
                      for g, y, l in ((0.15, 0, 0), (0.05, 30, 0), (0.0, -35, 0.1),
                                      (0.10, 10, -0.1))]


def test_coarser_rows_keep_the_descriptor_within_a_bound():
    """`vertical_pitch_deg: 0.75` (opt-in; 2/3 of the default's image rows, cheaper renders,
    `benchmarks/bench_lidar_frame.py`) is not bit-identical to the default 0.5 deg, which the
    shipped CPMs were trained on. Measured on these 12 noise-free scenes: every descriptor
    column within 1.24 cm of the default's (most within 0.5 cm), and within 2.3 cm of an ideal
    ray cast, where the default's worst is 3.5 cm (nonuniform box at 30 deg: a sliver of its
    silhouette)."""
    worst_default = worst_raycast = worst_raycast_default = 0.0
    for obj, placement in COARSE_ROWS_SCENES:
        _, context, world, default = build(obj, placement)
        _, coarse_context, _, coarse = build(obj, placement, vertical_pitch_deg=0.75)
        assert [c.height for c in coarse.cameras] == [116, 116]
        d0 = proximity_descriptor(default.scan(query_object(default, context)))
        d1 = proximity_descriptor(coarse.scan(query_object(coarse, coarse_context)))
        ideal = proximity_descriptor(analytic_cloud(default, world))
        worst_default = max(worst_default, np.abs(d1 - d0).max())
        worst_raycast = max(worst_raycast, np.abs(d1 - ideal).max())
        worst_raycast_default = max(worst_raycast_default, np.abs(d0 - ideal).max())
    assert 0.0 < worst_default <= 0.0125
    assert worst_raycast <= 0.0235 < worst_raycast_default <= 0.036


def test_nearest_interpolation_also_matches_the_box():
    _, context, _, lidar = build(interpolation="nearest")
    d = proximity_descriptor(lidar.scan(query_object(lidar, context)))
    np.testing.assert_allclose(d[2:10], 0.14, atol=0.01)
    np.testing.assert_allclose(np.delete(d, np.arange(2, 10)), EMPTY)


def test_range_noise_is_seeded_and_has_the_configured_sigma():
    _, context, _, lidar = build(range_noise=0.01)
    qo = query_object(lidar, context)
    clean = lidar.scan(qo)
    a = lidar.scan(qo, np.random.default_rng(3))
    b = lidar.scan(qo, np.random.default_rng(3))
    c = lidar.scan(qo, np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert len(a) == len(clean)  # no return crosses a range limit here
    r_clean = np.linalg.norm(clean - lidar.lookup.origin, axis=1)
    r_noisy = np.linalg.norm(a - lidar.lookup.origin, axis=1)
    assert np.std(r_noisy - r_clean) == pytest.approx(0.01, rel=0.1)


def test_min_and_max_range_limit_the_returns():
    _, context, _, lidar = build(min_range=0.3, max_range=0.8)
    points = lidar.scan(query_object(lidar, context))
    r = np.linalg.norm(points - lidar.lookup.origin, axis=1)
    assert len(points) > 1000
    assert r.min() >= 0.3 and r.max() <= 0.8


def test_periodic_frames_and_dropout():
    """10 Hz frames from a periodic event; a dropped frame holds the previous cloud or is
    empty; each new Context restarts the seeded generator."""
    diagram, context, _, lidar = build(range_noise=0.01, dropout_probability=1.0,
                                       dropout_mode="empty")
    calls = []
    scan = lidar.scan
    lidar.scan = lambda *args: calls.append(1) or scan(*args)
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(0.35)
    assert len(calls) == 0
    assert lidar.get_point_cloud_output_port().Eval(lidar.GetMyContextFromRoot(context)).size() == 0

    diagram, context, _, lidar = build(range_noise=0.01)
    calls = []
    scan = lidar.scan
    lidar.scan = lambda *args: calls.append(1) or scan(*args)
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(0.35)
    assert len(calls) == 4  # t = 0, 0.1, 0.2, 0.3 over 35 plant steps
    cloud = lidar.get_point_cloud_output_port().Eval(lidar.GetMyContextFromRoot(context)).xyzs().T
    assert len(cloud) > 5000
    fresh = diagram.CreateDefaultContext()
    Simulator(diagram, fresh).AdvanceTo(0.35)
    again = lidar.get_point_cloud_output_port().Eval(lidar.GetMyContextFromRoot(fresh)).xyzs().T
    np.testing.assert_array_equal(cloud, again)


def test_hold_dropout_keeps_the_previous_cloud():
    diagram, context, _, lidar = build(range_noise=0.01, dropout_probability=0.5, seed=1)
    lidar_context = lidar.GetMyContextFromRoot(context)
    simulator = Simulator(diagram, context)
    clouds = []
    for k in range(12):
        simulator.AdvanceTo(0.1 * k + 0.05)
        clouds.append(lidar.get_point_cloud_output_port().Eval(lidar_context).xyzs().T.copy())
    repeats = sum(np.array_equal(a, b) for a, b in zip(clouds, clouds[1:]))
    assert 2 <= repeats <= 9
    first = next(k for k, c in enumerate(clouds) if len(c))
    assert all(len(c) > 5000 for c in clouds[first:])  # once filled, never emptied


def test_coverage_outside_the_field_of_view_is_an_error():
    with pytest.raises(ValueError, match="coverage"):
        # A box around the spin axis (45 deg up-forward), more than 45 deg from every beam.
        build(coverage=DescriptorConfig(x_min=1.5, x_max=1.7, y_min=-0.1, y_max=0.1,
                                        z_min=1.9, z_max=2.1, g_x=0.1, g_y=0.1))
