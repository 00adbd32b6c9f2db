"""Tests of drake_push.sensing.segmentation: label and depth segmenters.

Synthetic frames are ray-cast in closed form (`raycast.raycast`) through the default D435i
pixels, so the true object mask is known exactly; the push test renders a short simulated push
and scores the label-free DepthSegmenter against the simulator's label image.
"""

import copy

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_push.sensing.descriptor import DescriptorConfig
from drake_push.sensing.lidar import LidarConfig
from drake_push.sensing.raycast import Primitive, raycast, scene_primitives
from drake_push.sensing.rendering import (
    label_mask,
    object_labels,
    robot_boxes,
)
from drake_push.sensing.rgbd import RgbdCameraConfig, add_rgbd_camera, noisy_depth
from drake_push.sensing.segmentation import (
    CameraModel,
    DepthSegmenter,
    DepthSegmenterConfig,
    LabelSegmenter,
    discontinuity_far_side,
    mask_iou,
    regrow,
)
from drake_push.sensing.visual import VisualSensorsConfig, add_visual_sensors
from drake_push.sim.world import ObjectPlacement, WorldConfig, add_world


def camera_and_world(obj="box", placement=ObjectPlacement(gap=0.10), **camera):
    builder = DiagramBuilder()
    world = add_world(builder, WorldConfig(object=obj, placement=placement))
    camera = add_rgbd_camera(builder, world, RgbdCameraConfig(**camera))
    model = CameraModel(camera.K, camera.X_RC, camera.config.width, camera.config.height)
    return model, world, camera


def synthetic_frame(model, primitives, object_labels_, noise_seed=None, focal=None):
    """(colour, depth, true mask) ray-cast through every pixel; the noise is the camera's
    (focal length `model.K[0, 0]` unless given)."""
    focal = model.K[0, 0] if focal is None else focal
    t, hit = raycast(model.X_RC_matrix()[:3, 3], model.rays_R().reshape(-1, 3), primitives)
    depth = t.reshape(model.height, model.width).astype(np.float32)
    labels = np.array([p.label for p in primitives])[hit].reshape(depth.shape)
    truth = np.isin(labels, object_labels_) & np.isfinite(depth)
    if noise_seed is not None:
        depth = noisy_depth(depth, focal, np.random.default_rng(noise_seed), min_depth=0.14)
    color = np.zeros(depth.shape + (4,), np.uint8)
    return color, depth, truth


def shifted(primitive: Primitive, dy: float) -> Primitive:
    moved = copy.deepcopy(primitive)
    moved.X_RG[1, 3] += dy
    return moved


@pytest.fixture(scope="module")
def box_setup():
    model, world, _ = camera_and_world()
    return model, world, scene_primitives(world)


def test_label_segmenter():
    label = np.array([[0, 6, 6], [3, 6, 0]], np.int16)
    seg = LabelSegmenter([6])
    np.testing.assert_array_equal(seg.segment(None, None, label),
                                  [[False, True, True], [False, True, False]])
    np.testing.assert_array_equal(seg.segment(None, None, label[..., None]),
                                  seg.segment(None, None, label))
    with pytest.raises(ValueError, match="label image"):
        seg.segment(None, None, None)
    with pytest.raises(ValueError, match="render label"):
        LabelSegmenter([])


@pytest.mark.parametrize("field, value", [("floor_margin", -0.1), ("max_depth", 0.0),
                                          ("min_pixels", 0), ("track_radius", 2.0),
                                          ("edge_abs", float("inf"))])
def test_config_validate_names_the_field(field, value):
    with pytest.raises(ValueError, match=f"segmenter.{field}"):
        DepthSegmenterConfig(**{field: value}).validate()


@pytest.mark.parametrize("mode", [(256, 144), (424, 240)], ids=["256x144", "424x240"])
@pytest.mark.parametrize("obj, placement", [
    ("box", ObjectPlacement(gap=0.10)),
    ("cylinder", ObjectPlacement(gap=0.0, lateral=0.1)),
    ("nonuniform_box", ObjectPlacement(gap=0.02, yaw_deg=30)),
])
def test_depth_segmenter_on_closed_form_frames(obj, placement, mode):
    model, world, _ = camera_and_world(obj, placement, width=mode[0], height=mode[1])
    primitives = scene_primitives(world)
    labels = object_labels(world)
    seg = DepthSegmenter()
    seg.reset(model, exclude_boxes=robot_boxes(world))
    for noise in (None, 1):
        color, depth, truth = synthetic_frame(model, primitives, labels, noise)
        assert truth.sum() > 10000 * (mode[0] * mode[1]) / (424 * 240)
        assert mask_iou(seg.segment(color, depth), truth) > 0.95


def test_robot_exclusion_separates_an_object_touching_the_robot():
    """In contact (gap 0) the object's face meets the top plate's edge in depth; without the
    robot's boxes the plate joins the mask."""
    model, world, _ = camera_and_world("box", ObjectPlacement(gap=0.0))
    color, depth, truth = synthetic_frame(model, scene_primitives(world), object_labels(world))
    seg = DepthSegmenter()
    seg.reset(model, exclude_boxes=robot_boxes(world))
    assert mask_iou(seg.segment(color, depth), truth) > 0.97
    seg.reset(model)
    assert mask_iou(seg.segment(color, depth), truth) < 0.9


def _regrow_reference(mask, depth, keep, edge_abs, edge_rel):
    """The whole-image formulation of `regrow` (4-neighbour sums by convolution)."""
    import cv2

    m = mask.astype(np.float32)
    z = np.where(mask, depth, 0).astype(np.float32)
    cross = np.array([[0, 1, 0], [1, 0, 1], [0, 1, 0]], np.float32)
    count = cv2.filter2D(m, -1, cross, borderType=cv2.BORDER_CONSTANT)
    total = cv2.filter2D(z, -1, cross, borderType=cv2.BORDER_CONSTANT)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = total / count
        grow = keep & ~mask & (count > 0) & (np.abs(depth - mean) <= edge_abs + edge_rel * mean)
    return mask | grow


def _far_side_reference(z, edge_abs, edge_rel):
    far = np.zeros(z.shape, bool)
    for a, b, fa, fb in ((z[:, :-1], z[:, 1:], far[:, :-1], far[:, 1:]),
                         (z[:-1, :], z[1:, :], far[:-1, :], far[1:, :])):
        with np.errstate(invalid="ignore"):
            near = np.minimum(a, b)
            jump = (np.abs(a - b) > edge_abs + edge_rel * near) & np.isfinite(near)
        fa |= jump & (a > b)
        fb |= jump & (b > a)
    return far


def test_regrow_and_discontinuities_match_their_whole_image_definitions():
    rng = np.random.default_rng(2)
    for _ in range(200):
        h, w = rng.integers(3, 40, 2)
        depth = (1 + 0.05 * rng.standard_normal((h, w))).astype(np.float32)
        depth[rng.random((h, w)) < 0.1] = np.inf
        mask = rng.random((h, w)) < rng.random()
        keep = rng.random((h, w)) < 0.9
        np.testing.assert_array_equal(regrow(mask, depth, keep, 0.03, 0.03),
                                      _regrow_reference(mask, depth, keep, 0.03, 0.03))
        np.testing.assert_array_equal(discontinuity_far_side(depth, 0.03, 0.03),
                                      _far_side_reference(depth, 0.03, 0.03))


def test_tracking_and_seeding_give_the_same_mask(box_setup):
    """The tracking path (labels only, overlap with the previous mask) picks the component the
    seeding path (with statistics) picks on the same frame."""
    model, world, primitives = box_setup
    color, depth, truth = synthetic_frame(model, primitives, object_labels(world), 3)
    tracker = DepthSegmenter()
    tracker.reset(model, exclude_boxes=robot_boxes(world))
    first = tracker.segment(color, depth)
    assert tracker.tracking and mask_iou(first, truth) > 0.95
    np.testing.assert_array_equal(tracker.segment(color, depth), first)


def test_tracks_the_object_out_of_the_seed_region(box_setup):
    """Seeded on the box in front of the robot, the segmenter follows it sideways out of the
    ROI's centre and ignores a second box that then appears beside it, in front of the robot."""
    model, world, primitives = box_setup
    labels = object_labels(world)
    index = next(i for i, p in enumerate(primitives) if p.label in labels)
    seg = DepthSegmenter()
    seg.reset(model, exclude_boxes=robot_boxes(world))
    for k, dy in enumerate((0.0, 0.08, 0.16, 0.24, 0.32, 0.32)):
        scene = list(primitives)
        scene[index] = shifted(primitives[index], dy)
        if k == 5:  # 5 cm to the right of the tracked box
            scene.append(shifted(Primitive("box", primitives[index].X_RG.copy(),
                                           primitives[index].a.copy(), 99), dy - 0.45))
        color, depth, truth = synthetic_frame(model, scene, labels, noise_seed=k)
        assert mask_iou(seg.segment(color, depth), truth) > 0.9, dy
    assert seg.tracking


def test_reseeds_when_the_object_is_lost(box_setup):
    model, world, primitives = box_setup
    labels = object_labels(world)
    seg = DepthSegmenter()
    seg.reset(model, exclude_boxes=robot_boxes(world))
    color, depth, truth = synthetic_frame(model, primitives, labels)
    assert mask_iou(seg.segment(color, depth), truth) > 0.95
    empty = np.full(depth.shape, np.inf, np.float32)
    assert not seg.segment(color, empty).any()
    assert mask_iou(seg.segment(color, depth), truth) > 0.95


def test_invalid_depth_gives_an_empty_mask(box_setup):
    model, world, _ = box_setup
    shape = (model.height, model.width)
    seg = DepthSegmenter()
    with pytest.raises(ValueError, match="reset"):
        seg.segment(None, np.zeros(shape))
    seg.reset(model, roi=DescriptorConfig(), exclude_boxes=robot_boxes(world))
    for fill in (np.nan, np.inf, 0.0):
        assert not seg.segment(None, np.full(shape, fill)).any()
    with pytest.raises(ValueError, match="shape"):
        seg.segment(None, np.ones((10, 10)))


@pytest.mark.parametrize("obj, placement", [
    ("box", ObjectPlacement(gap=0.05)),
    ("cylinder", ObjectPlacement(gap=0.03, lateral=0.05)),
])
def test_depth_segmenter_while_pushing(obj, placement):
    """The robot drives forward at 0.05 m/s into the object for 2 s (contact after ~1 s); in
    every 10 Hz frame the label-free mask has IoU >= 0.9 with the label image."""
    builder = DiagramBuilder()
    world = add_world(builder, WorldConfig(object=obj, placement=placement))
    sensors = add_visual_sensors(builder, world, VisualSensorsConfig(
        lidar_enabled=False, lidar=LidarConfig(), rgbd=RgbdCameraConfig(render_label=True)))
    drive = builder.AddSystem(ConstantVectorSource([0.0, 0.0, 0.0, 0.05, 0.0, 0.0]))
    builder.Connect(drive.get_output_port(), world.plant.get_desired_state_input_port(world.base))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    camera = sensors.rgbd_camera
    camera_context = camera.GetMyContextFromRoot(context)
    processing_context = sensors.rgbd_descriptor_system.GetMyContextFromRoot(context)
    plant_context = world.plant.GetMyContextFromRoot(context)
    body = world.plant.GetBodyByName(world.object_body_name, world.object)
    x0 = world.plant.EvalBodyPoseInWorld(plant_context, body).translation()[0]
    ious = []
    for k in range(21):
        simulator.AdvanceTo(0.1 * k + 0.05)
        mask = sensors.rgbd_mask.Eval(processing_context)
        truth = label_mask(camera.get_label_image_output_port().Eval(camera_context),
                           object_labels(world))
        ious.append(mask_iou(mask, truth))
    moved = world.plant.EvalBodyPoseInWorld(plant_context, body).translation()[0] - x0
    assert moved > 0.02  # the object was pushed
    assert min(ious) >= 0.9, np.round(ious, 3)
