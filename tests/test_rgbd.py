"""Tests of drake_push.sensing.rgbd: the D435i camera, its intrinsics, noise and renders.

Closed-form references: analytic ray casts (`raycast.raycast`) through every pixel of the
camera against the scene's boxes, cylinders and floor.
"""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_push.sensing.lidar import SensorMount
from drake_push.sensing.raycast import raycast, scene_primitives
from drake_push.sensing.rendering import (
    RayBoxIntervals,
    label_mask,
    merge_intervals,
    object_labels,
    points_in_boxes,
    robot_boxes,
)
from drake_push.sensing.rgbd import (
    RgbdCameraConfig,
    add_rgbd_camera,
    depth_hole_mask,
    depth_noise_sigma,
    noisy_depth,
)
from drake_push.sensing.segmentation import CameraModel
from drake_push.sim.world import ObjectPlacement, WorldConfig, add_world


def build(obj="box", placement=ObjectPlacement(gap=0.15), **overrides):
    builder = DiagramBuilder()
    world = add_world(builder, WorldConfig(object=obj, placement=placement))
    camera = add_rgbd_camera(builder, world, RgbdCameraConfig(**overrides))
    diagram = builder.Build()
    return diagram, diagram.CreateDefaultContext(), world, camera


def closed_form_depth(camera, world):
    """(depth (H, W) along the optical axis, index of the primitive hit (H, W), primitives)."""
    model = CameraModel(camera.K, camera.X_RC, camera.config.width, camera.config.height)
    rays = model.rays_R().reshape(-1, 3)
    primitives = scene_primitives(world)
    t, hit = raycast(camera.X_RC.translation(), rays, primitives)
    shape = (camera.config.height, camera.config.width)
    return t.reshape(shape), hit.reshape(shape), primitives


@pytest.fixture(scope="module", params=[(256, 144), (424, 240)], ids=["256x144", "424x240"])
def box_scene(request):
    width, height = request.param
    return build(depth_noise_scale=0.0, width=width, height=height, render_color=True,
                 render_label=True)


def test_default_mode_and_intrinsics_from_the_published_fov():
    config = RgbdCameraConfig().validate()
    assert (config.width, config.height) == (256, 144)  # the smallest depth mode
    assert not config.render_color and not config.render_label  # depth only by default
    assert config.effective_min_depth == pytest.approx(0.28 * 256 / 848)
    config = RgbdCameraConfig(width=424, height=240).validate()
    info = config.camera_info()
    assert info.focal_x() == pytest.approx(212 / math.tan(math.radians(43.5)))
    assert info.focal_y() == pytest.approx(120 / math.tan(math.radians(29.0)))
    assert 2 * math.degrees(math.atan(212 / info.focal_x())) == pytest.approx(87.0)
    assert config.effective_min_depth == pytest.approx(0.14)
    assert RgbdCameraConfig(width=848, height=480).effective_min_depth == pytest.approx(0.28)
    for width, height in ((480, 270), (256, 144)):
        RgbdCameraConfig(width=width, height=height).validate()


@pytest.mark.parametrize("overrides, message", [
    (dict(width=320, height=240), "rgbd.width x rgbd.height"),
    (dict(hfov_deg=200.0), "rgbd.hfov_deg"),
    (dict(min_depth=20.0), "rgbd.min_depth"),
    (dict(depth_noise_scale=-1.0), "rgbd.depth_noise_scale"),
    (dict(period=-0.1), "rgbd.period"),
    (dict(render_color=1), "rgbd.render_color"),
    (dict(hole_probability=1.5), "rgbd.hole_probability"),
    (dict(hole_block_px=0), "rgbd.hole_block_px"),
    (dict(mount=SensorMount(rpy_deg=[0.0, float("nan"), 0.0])), r"rgbd.mount.rpy_deg\[1\]"),
])
def test_config_validate_names_the_field(overrides, message):
    with pytest.raises(ValueError, match=message.replace(".", r"\.")):
        RgbdCameraConfig(**overrides).validate()


def test_config_yaml_round_trip():
    config = yaml_load_typed(schema=RgbdCameraConfig,
                             data="width: 848\nheight: 480\nmin_depth: 0.3\n",
                             defaults=RgbdCameraConfig())
    assert (config.width, config.height, config.min_depth) == (848, 480, 0.3)
    assert yaml_load_typed(schema=RgbdCameraConfig, data=yaml_dump_typed(config)) == config


def test_noise_model():
    """sigma = z^2 * 0.08 / (f * 0.05): 1.4 cm at 2 m for 848 x 480 (Intel's ~1.5 cm)."""
    f848 = RgbdCameraConfig(width=848, height=480).camera_info().focal_x()
    assert depth_noise_sigma(2.0, f848) == pytest.approx(4 * 0.08 / (f848 * 0.05))
    assert 0.012 < depth_noise_sigma(2.0, f848) < 0.016
    depth = np.full((200, 300), 1.0, np.float32)
    depth[0, :10] = 0.0
    depth[1, :10] = np.inf
    depth[2, :10] = 0.1
    out = noisy_depth(depth, 223.4, np.random.default_rng(0), min_depth=0.14)
    assert np.all(out[0, :10] == np.inf) and np.all(out[1, :10] == np.inf)
    assert np.all(out[2, :10] == 0.0)
    body = out[10:]
    assert np.std(body) == pytest.approx(depth_noise_sigma(1.0, 223.4), rel=0.05)
    assert abs(np.mean(body) - 1.0) < 1e-3
    np.testing.assert_array_equal(noisy_depth(depth, 223.4, None)[10:], 1.0)


def test_depth_and_label_match_the_closed_form(box_scene):
    _, context, world, camera = box_scene
    qo = camera.get_query_object_input_port().Eval(camera.GetMyContextFromRoot(context))
    color, depth, label = camera.render(qo)
    width, height = camera.config.width, camera.config.height
    assert color.shape == (height, width, 4) and depth.shape == (height, width)
    # The pixel rays have unit z in the camera frame, so the ray parameter is the depth.
    expected_depth, hit, primitives = closed_form_depth(camera, world)
    ok = np.isfinite(depth) & np.isfinite(expected_depth)
    assert ok.mean() > 0.99
    error = np.abs(depth[ok] - expected_depth[ok])
    assert np.percentile(error, 99) < 2e-3
    labels = np.array([p.label for p in primitives])[hit]
    truth = np.isin(labels, object_labels(world))
    rendered = label_mask(label, object_labels(world))
    assert rendered.sum() > 20000 * (width * height) / (424 * 240)
    assert np.count_nonzero(rendered != truth) < 0.01 * rendered.sum()


def test_object_points_lie_on_the_box(box_scene):
    """Back-projected object pixels fall on the box's visible faces: x >= 0.45, |y| <= 0.2,
    z <= 0.3 in R."""
    _, context, world, camera = box_scene
    qo = camera.get_query_object_input_port().Eval(camera.GetMyContextFromRoot(context))
    _, depth, label = camera.render(qo)
    model = CameraModel(camera.K, camera.X_RC, camera.config.width, camera.config.height)
    mask = label_mask(label, object_labels(world))
    points = camera.X_RC.translation() + depth[mask][:, None] * model.rays_R()[mask]
    assert points[:, 0].min() == pytest.approx(0.45, abs=2e-3)
    assert np.abs(points[:, 1]).max() == pytest.approx(0.20, abs=3e-3)
    assert points[:, 2].max() == pytest.approx(0.30, abs=2e-3)


def test_min_depth_blanks_close_pixels():
    _, context, _, camera = build(min_depth=0.7, depth_noise_scale=0.0)
    qo = camera.get_query_object_input_port().Eval(camera.GetMyContextFromRoot(context))
    _, depth, _ = camera.render(qo)
    assert np.count_nonzero(depth == 0.0) > 1000
    finite = depth[(depth > 0) & np.isfinite(depth)]
    assert finite.min() >= 0.7


def test_frames_are_captured_in_the_periodic_event_only():
    diagram, context, world, camera = build(render_color=True, render_label=True)
    calls = []
    render_images = camera.render_images
    camera.render_images = lambda *args: calls.append(1) or render_images(*args)
    simulator = Simulator(diagram, context)
    simulator.AdvanceTo(0.25)
    assert len(calls) == 3  # t = 0, 0.1, 0.2 over 25 plant steps
    camera_context = camera.GetMyContextFromRoot(context)
    depth = np.asarray(camera.get_depth_image_output_port().Eval(camera_context).data)[..., 0]
    label = np.asarray(camera.get_label_image_output_port().Eval(camera_context).data)[..., 0]
    color = np.asarray(camera.get_color_image_output_port().Eval(camera_context).data)
    assert np.isfinite(depth).mean() > 0.99
    assert label_mask(label, object_labels(world)).sum() > 5000
    assert color[..., :3].std() > 10
    assert len(calls) == 3  # evaluating the outputs renders nothing


def test_depth_noise_is_seeded_per_context():
    diagram, context, _, camera = build()
    Simulator(diagram, context).AdvanceTo(0.05)
    depth = camera.get_depth_image_output_port()
    first = np.array(depth.Eval(camera.GetMyContextFromRoot(context)).data)
    other = diagram.CreateDefaultContext()
    Simulator(diagram, other).AdvanceTo(0.05)
    second = np.array(depth.Eval(camera.GetMyContextFromRoot(other)).data)
    np.testing.assert_array_equal(first, second)
    diagram7, context7, _, camera7 = build(seed=7)
    Simulator(diagram7, context7).AdvanceTo(0.05)
    third = np.array(camera7.get_depth_image_output_port().Eval(
        camera7.GetMyContextFromRoot(context7)).data)
    finite = np.isfinite(first)
    assert np.abs(first[finite] - third[finite]).max() > 1e-3


def test_colour_and_label_images_are_optional():
    """By default only the depth image is rendered (and its port declared)."""
    _, context, _, camera = build()
    assert camera.get_color_image_output_port() is None
    assert camera.get_label_image_output_port() is None
    assert [camera.get_output_port(i).get_name() for i in range(camera.num_output_ports())] \
        == ["depth_image"]
    qo = camera.get_query_object_input_port().Eval(camera.GetMyContextFromRoot(context))
    color, depth, label = camera.render(qo)
    assert color is None and label is None and depth.shape == (144, 256)
    _, _, _, camera = build(render_color=True)
    assert camera.get_color_image_output_port() is not None
    assert camera.get_label_image_output_port() is None


def test_noise_is_added_in_place_with_the_same_result():
    depth = np.full((30, 40), 0.8, np.float32)
    depth[0, :5], depth[1, :5], depth[2, :5] = 0.0, np.inf, np.nan
    depth[3, :5] = 0.05  # below Min-Z
    expected = noisy_depth(depth, 134.9, np.random.default_rng(5), min_depth=0.0845,
                           max_depth=3.0)
    z = depth.copy()
    out = noisy_depth(z, 134.9, np.random.default_rng(5), min_depth=0.0845, max_depth=3.0,
                      out=z)
    assert out is z
    np.testing.assert_array_equal(z, expected)
    assert np.all(np.isinf(z[:3, :5])) and np.all(z[3, :5] == 0.0)
    assert np.abs(z[4:] - 0.8).max() > 1e-3  # noise was added


def test_an_invisible_object_is_an_error(tmp_path):
    urdf = tmp_path / "ghost.urdf"
    urdf.write_text("""<?xml version="1.0"?>
<robot name="ghost"><link name="ghost">
  <inertial><mass value="5"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
  </inertial>
  <collision><origin xyz="0 0 0.2"/><geometry><box size="0.4 0.4 0.4"/></geometry></collision>
</link></robot>
""")
    builder = DiagramBuilder()
    world = add_world(builder, WorldConfig(object=str(urdf)))
    with pytest.raises(ValueError, match="perception role"):
        add_rgbd_camera(builder, world)


def test_label_mask_and_robot_boxes(box_scene):
    _, _, world, _ = box_scene
    label = np.array([[0, 6], [3, 6]], np.int16)
    np.testing.assert_array_equal(label_mask(label, 6), [[False, True], [False, True]])
    np.testing.assert_array_equal(label_mask(label[..., None], [3, 6]), [[False, True],
                                                                         [True, True]])
    boxes = robot_boxes(world)
    assert boxes.shape[1:] == (2, 3) and len(boxes) >= 3
    # The bumper and the top plate end at the bumper face, x = 0.30 (the front wheels' visuals
    # reach x = 0.327 under the bumper, hidden from the sensors by the plate).
    assert np.isclose(boxes[:, 1, 0], 0.30).sum() >= 2
    assert points_in_boxes(np.array([[0.25, 0.0, -0.2], [0.35, 0.0, -0.2]]), boxes).tolist() \
        == [True, False]


def test_merge_intervals_and_ray_box_intervals():
    inf = np.inf
    t_in = np.array([[2.0, 0.5, inf], [0.0, 3.0, 1.0], [1.0, inf, inf]])
    t_out = np.array([[3.0, 2.5, -inf], [1.0, 4.0, 2.0], [1.5, -inf, -inf]])
    lo, hi = merge_intervals(t_in, t_out)
    assert lo.shape == (3, 2)
    np.testing.assert_array_equal(lo, [[0.5, inf], [0.0, 3.0], [1.0, inf]])
    np.testing.assert_array_equal(hi, [[3.0, -inf], [2.0, 4.0], [1.5, -inf]])
    # Distances along fixed rays inside boxes <=> the points inside the boxes.
    rng = np.random.default_rng(1)
    boxes = np.array([[[1.0, -0.5, -0.5], [2.0, 0.5, 0.5]], [[1.8, -0.2, -0.2], [3.0, 0.2, 0.2]],
                      [[4.0, -1.0, -1.0], [5.0, 1.0, 1.0]]])
    dirs = rng.normal([1.0, 0.0, 0.0], 0.15, (500, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    intervals = RayBoxIntervals.build(np.zeros(3), dirs, boxes)
    t = rng.uniform(0.0, 6.0, len(dirs))
    inside = points_in_boxes(t[:, None] * dirs, boxes)
    got = np.zeros(len(dirs), bool)
    got[intervals.index] = intervals.contains(t[intervals.index])
    np.testing.assert_array_equal(got, inside)
    assert inside.sum() > 50 and intervals.lo.shape[1] == 2  # disjoint boxes along some rays


def test_depth_hole_mask_blocks_and_rate():
    rng = np.random.default_rng(0)
    mask = depth_hole_mask((144, 256), rng, 0.3, 8)
    assert mask.shape == (144, 256)
    blocks = mask.reshape(18, 8, 32, 8)
    # each 8 x 8 block is all hole or all valid
    assert np.all(blocks.all(axis=(1, 3)) == blocks.any(axis=(1, 3)))
    assert abs(mask.mean() - 0.3) < 0.05  # 576 blocks: 3 sigma ~ 0.057
    assert not depth_hole_mask((10, 10), rng, 0.0, 8).any()
    assert depth_hole_mask((10, 13), rng, 1.0, 4).all()


def test_holes_blank_the_depth_with_the_frame_seed(box_scene):
    _, context, world, camera = box_scene
    qo = camera.get_query_object_input_port().Eval(camera.GetMyContextFromRoot(context))
    original = camera.config
    camera._config = dataclasses.replace(original, hole_probability=0.3, depth_noise_scale=0.0)
    try:
        _, depth, _ = camera.render(qo, camera.frame_generator(5))
        _, again, _ = camera.render(qo, camera.frame_generator(5))
        _, clean, _ = camera.render(qo, None)
    finally:
        camera._config = original
    holes = (depth == 0) & (clean > 0)
    assert 0.2 < holes.mean() < 0.4
    np.testing.assert_array_equal(depth, again)  # same frame seed, same holes
    np.testing.assert_array_equal(depth[~holes], clean[~holes])
