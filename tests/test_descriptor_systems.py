"""Tests of drake_push.sensing.descriptor_systems and drake_push.sensing.visual.

Closed form: the paper box (0.40 m wide, yaw 0) placed with gap 0.15 has its face at x = 0.45,
so the 8 columns it covers read 0.45 - 0.31 = 0.14 and the others the empty 0.31. The LiDAR and
RGB-D paths must agree within 2 cm per column on the box, the cylinder and rotated boxes, with
the default camera (256 x 144, depth only, edges of the ROI-clipped mask) and with the paper's
colour edges at 424 x 240.
"""

import cv2
import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.perception import PointCloud
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

from drake_push.sensing.descriptor import (
    DescriptorConfig,
    backproject,
    edge_pixels,
    roi_filter,
    transform_points,
)
from drake_push.sensing.descriptor_systems import (
    LidarDescriptor,
    RgbdDescriptor,
    RgbdDescriptorConfig,
    rgbd_edge_points,
    roi_pixels,
)
from drake_push.sensing.lidar import LidarConfig
from drake_push.sensing.lidar_beams import to_point_cloud
from drake_push.sensing.rendering import label_mask, object_labels, robot_boxes
from drake_push.sensing.rgbd import RgbdCameraConfig
from drake_push.sensing.segmentation import CameraModel
from drake_push.sensing.visual import VisualSensorsConfig, add_visual_sensors
from drake_push.sim.world import ObjectPlacement, WorldConfig, add_world

CFG = DescriptorConfig()
EMPTY = CFG.empty_descriptor()
COVERED = np.arange(2, 10)


def noise_free(rgbd=None, **overrides):
    return VisualSensorsConfig(lidar=LidarConfig(range_noise=0.0),
                               rgbd=RgbdCameraConfig(depth_noise_scale=0.0, **(rgbd or {})),
                               **overrides)


PAPER_COLOUR = dict(rgbd=dict(width=424, height=240, render_color=True),
                    rgbd_descriptor=RgbdDescriptorConfig(edge_source="color"))
"""The paper's RGB-D path: Canny on the masked colour image (at 424 x 240)."""


def build(obj="box", placement=ObjectPlacement(gap=0.15), config=None):
    builder = DiagramBuilder()
    world = add_world(builder, WorldConfig(object=obj, placement=placement))
    sensors = add_visual_sensors(builder, world, config or noise_free())
    diagram = builder.Build()
    return diagram, world, sensors


def descriptors_after_first_frame(diagram, sensors):
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.006)
    context = simulator.get_context()
    lidar = sensors.lidar_descriptor.Eval(
        sensors.lidar_descriptor_system.GetMyContextFromRoot(context))
    rgbd = sensors.rgbd_descriptor.Eval(
        sensors.rgbd_descriptor_system.GetMyContextFromRoot(context))
    return np.array(lidar), np.array(rgbd), simulator


def face_points(x=0.45, n=500):
    y = np.linspace(-0.199, 0.199, n)
    z = np.linspace(-0.39, 0.29, 12)
    yy, zz = np.meshgrid(y, z)
    return np.column_stack([np.full(yy.size, x), yy.ravel(), zz.ravel()])


# ---------------------------------------------------------------------------------------------
# LidarDescriptor

def lidar_descriptor_of(points):
    system = LidarDescriptor(CFG)
    context = system.CreateDefaultContext()
    system.get_point_cloud_input_port().FixValue(context, to_point_cloud(points) if not isinstance(
        points, PointCloud) else points)
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.0)
    return np.array(system.get_descriptor_output_port().Eval(context))


def test_lidar_descriptor_system_closed_form():
    d = lidar_descriptor_of(face_points())
    np.testing.assert_allclose(d[COVERED], 0.14, atol=1e-6)
    np.testing.assert_allclose(np.delete(d, COVERED), 0.31)


@pytest.mark.parametrize("points", [
    np.empty((0, 3)),
    np.full((50, 3), np.nan),
    np.full((50, 3), np.inf),
    face_points(x=0.9),  # beyond x_max
    face_points(x=0.299),  # behind the bumper face (PointCloud is float32: 0.30 is 0.3000000119)
    face_points() - [0.0, 0.0, 0.7],  # below z_min (the floor band)
], ids=["empty", "nan", "inf", "beyond-roi", "behind-bumper", "below-z"])
def test_lidar_descriptor_system_empty_inputs(points):
    np.testing.assert_allclose(lidar_descriptor_of(points), EMPTY)


def test_lidar_descriptor_samples_only_at_its_events():
    system = LidarDescriptor(CFG, period=0.1, offset=0.05)
    context = system.CreateDefaultContext()
    system.get_point_cloud_input_port().FixValue(context, to_point_cloud(face_points()))
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.04)
    np.testing.assert_allclose(system.get_descriptor_output_port().Eval(context), EMPTY)
    simulator.AdvanceTo(0.06)
    np.testing.assert_allclose(system.get_descriptor_output_port().Eval(context)[COVERED], 0.14)


# ---------------------------------------------------------------------------------------------
# RgbdDescriptor with fixed images

@pytest.fixture(scope="module", params=[(256, 144), (424, 240)], ids=["256x144", "424x240"])
def box_frame(request):
    """Noise-free colour, depth, label of the box scene and the camera model."""
    width, height = request.param
    diagram, world, sensors = build(config=noise_free(dict(
        width=width, height=height, render_color=True, render_label=True)))
    context = diagram.CreateDefaultContext()
    camera = sensors.rgbd_camera
    qo = camera.get_query_object_input_port().Eval(camera.GetMyContextFromRoot(context))
    images = camera.render_images(qo)
    model = CameraModel(camera.K, camera.X_RC, width, height)
    return images, model, world


def rgbd_system_after_one_frame(images, model, world, segmenter="depth", connect_label=True,
                                edge_source="roi_mask", connect_color=True):
    color, depth, label = images
    system = RgbdDescriptor(model, CFG, RgbdDescriptorConfig(segmenter=segmenter,
                                                             edge_source=edge_source),
                            labels=object_labels(world), exclude_boxes=robot_boxes(world))
    context = system.CreateDefaultContext()
    if connect_color:
        system.get_color_image_input_port().FixValue(context, color)
    system.get_depth_image_input_port().FixValue(context, depth)
    if connect_label:
        system.get_label_image_input_port().FixValue(context, label)
    Simulator(system, context).AdvanceTo(0.0)
    return system, context


def rgbd_outputs_after_one_frame(*args, **kwargs):
    """(descriptor, mask, edge points, proximity ends) of `rgbd_system_after_one_frame`."""
    system, context = rgbd_system_after_one_frame(*args, **kwargs)
    return (np.array(system.get_descriptor_output_port().Eval(context)),
            system.get_mask_output_port().Eval(context),
            system.get_edge_points_output_port().Eval(context),
            np.array(system.get_proximity_end_x_output_port().Eval(context)))


def rgbd_descriptor_of(*args, **kwargs):
    return rgbd_outputs_after_one_frame(*args, **kwargs)[:3]


@pytest.mark.parametrize("edge_source", ["roi_mask", "color"])
@pytest.mark.parametrize("segmenter", ["depth", "label"])
def test_rgbd_descriptor_system_closed_form(box_frame, segmenter, edge_source):
    images, model, world = box_frame
    d, mask, edges, end_x = rgbd_outputs_after_one_frame(
        images, model, world, segmenter, connect_label=segmenter == "label",
        edge_source=edge_source, connect_color=edge_source == "color")
    np.testing.assert_allclose(d[COVERED], 0.14, atol=0.01)
    np.testing.assert_allclose(np.delete(d, COVERED), 0.31)
    # The norms are |end_x - 0.31|: the ends port of the same frame holds them before the norm.
    np.testing.assert_allclose(np.abs(end_x - CFG.start_x), d)
    np.testing.assert_allclose(np.delete(end_x, COVERED), CFG.x_max)
    assert mask.sum() > 20000 * (model.width * model.height) / (424 * 240)
    assert len(edges) > 100 * model.width / 424
    # Every edge point of the ROI-clipped mask lies in the ROI (all of them count).
    if edge_source == "roi_mask":
        assert len(roi_filter(edges)) == len(edges)


def test_mask_outline_misses_the_middle_of_the_box_face(box_frame):
    """The outline of the whole mask has no edge on the face inside the ROI's z band (its
    lower edge stands on the floor, below z_min), so the middle columns read empty: why the
    default edge source clips the mask to the ROI first."""
    images, model, world = box_frame
    d, _, edges = rgbd_descriptor_of(images, model, world, edge_source="mask",
                                     connect_color=False)
    np.testing.assert_allclose(d[[2, 9]], 0.14, atol=0.01)  # the face's vertical sides
    np.testing.assert_allclose(d[3:9], 0.31)
    assert len(edges) > 100 * model.width / 424


def test_edge_sources_do_not_need_the_colour_image_except_color(box_frame):
    images, model, world = box_frame
    for source in ("mask", "roi_mask"):
        rgbd_descriptor_of(images, model, world, edge_source=source, connect_color=False)
    with pytest.raises(Exception, match="render_color"):
        rgbd_descriptor_of(images, model, world, edge_source="color", connect_color=False)


def test_roi_pixels_keep_the_masked_pixels_inside_the_roi(box_frame):
    (_, depth, _), model, _ = box_frame
    z = np.asarray(depth.data)[..., 0]
    rays = model.rays_R()
    origin = model.X_RC_matrix()[:3, 3]
    mask = np.ones(z.shape, bool)
    mask[:, : model.width // 2] = False
    inside = roi_pixels(mask, z, rays.astype(np.float32), origin, CFG)
    points = origin + np.where(np.isfinite(z), z, 0)[..., None] * rays
    expected = mask & (z > 0) & np.isfinite(z) & np.all(
        (points > [CFG.x_min, CFG.y_min, CFG.z_min])
        & (points < [CFG.x_max, CFG.y_max, CFG.z_max]), axis=-1)
    assert expected.sum() > 1000
    # float32 rays vs float64: at most a few pixels on the ROI's faces may differ
    assert np.count_nonzero(inside != expected) <= 0.002 * expected.sum()
    assert not roi_pixels(np.zeros(z.shape, bool), z, rays, origin, CFG).any()


def test_rgbd_descriptor_empty_inputs(box_frame):
    images, model, world = box_frame
    color, depth, label = images
    for fill in (np.inf, np.nan, 0.0):
        blank = ImageDepth32F(model.width, model.height)
        blank.mutable_data[:] = fill
        d, mask, edges = rgbd_descriptor_of((color, blank, label), model, world)
        np.testing.assert_allclose(d, EMPTY)
        assert not mask.any() and len(edges) == 0
    nothing = ImageLabel16I(model.width, model.height)
    nothing.mutable_data[:] = 0
    d, mask, _ = rgbd_descriptor_of((color, depth, nothing), model, world, "label")
    np.testing.assert_allclose(d, EMPTY)
    with pytest.raises(ValueError, match="labels"):
        RgbdDescriptor(model, CFG, RgbdDescriptorConfig(segmenter="label"))


def test_rgbd_edge_points_need_a_mask(box_frame):
    (color, depth, _), model, _ = box_frame
    c, z = np.asarray(color.data), np.asarray(depth.data)[..., 0]
    assert rgbd_edge_points(c, z, np.zeros(z.shape, bool), model.K, model.X_RC).shape == (0, 3)


def test_rgbd_edge_points_in_the_mask_window_equal_the_full_image(box_frame):
    """The edges are computed in the mask's bounding box; the result is the full image's."""
    (color, depth, label), model, world = box_frame
    c, z = np.asarray(color.data), np.asarray(depth.data)[..., 0]
    mask = label_mask(label, object_labels(world))
    inner = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    uv = edge_pixels(c, inner, 50, 150, 3)  # the whole image, as before the window
    uv = uv[mask[uv[:, 1], uv[:, 0]]]
    expected = transform_points(model.X_RC, backproject(z, uv, model.K))
    got = rgbd_edge_points(c, z, mask, model.K, model.X_RC)
    assert len(expected) > 100
    np.testing.assert_array_equal(got, expected)


def test_rgbd_descriptor_rejects_other_image_sizes(box_frame):
    images, model, world = box_frame
    with pytest.raises(Exception, match=f"{model.width} x {model.height}"):
        rgbd_descriptor_of((ImageRgba8U(64, 48), ImageDepth32F(64, 48), images[2]), model,
                           world)


def test_object_beyond_the_roi_gives_the_empty_descriptor():
    diagram, _, sensors = build(placement=ObjectPlacement(gap=0.5))
    lidar, rgbd, _ = descriptors_after_first_frame(diagram, sensors)
    np.testing.assert_allclose(lidar, EMPTY)
    np.testing.assert_allclose(rgbd, EMPTY)


# ---------------------------------------------------------------------------------------------
# The whole visual-sensor stack

RGBD_PATHS = {"default": {}, "paper-colour-424": PAPER_COLOUR}


@pytest.mark.parametrize("path", RGBD_PATHS)
def test_box_closed_form_through_both_paths(path):
    diagram, _, sensors = build(config=noise_free(**RGBD_PATHS[path]))
    lidar, rgbd, _ = descriptors_after_first_frame(diagram, sensors)
    for d in (lidar, rgbd):
        np.testing.assert_allclose(d[COVERED], 0.14, atol=0.01)
        np.testing.assert_allclose(np.delete(d, COVERED), 0.31)


@pytest.mark.parametrize("path", RGBD_PATHS)
@pytest.mark.parametrize("obj, placement", [
    ("cylinder", ObjectPlacement(gap=0.15)),
    ("box", ObjectPlacement(gap=0.10, yaw_deg=30.0)),
    ("box", ObjectPlacement(gap=0.05, lateral=0.1, yaw_deg=20.0)),
    ("nonuniform_box", ObjectPlacement(gap=0.05, yaw_deg=45.0)),
    ("box", ObjectPlacement(gap=0.0)),
    ("cylinder", ObjectPlacement(gap=0.0, lateral=0.1)),
])
def test_lidar_and_rgbd_paths_agree(obj, placement, path):
    diagram, _, sensors = build(obj, placement, noise_free(**RGBD_PATHS[path]))
    lidar, rgbd, _ = descriptors_after_first_frame(diagram, sensors)
    assert (lidar < 0.30).sum() >= 8
    np.testing.assert_allclose(lidar, rgbd, atol=0.02)


def cylinder_profile():
    lo = CFG.y_min + CFG.g_y * np.arange(CFG.S)
    nearest_y = np.clip(0.0, lo, lo + CFG.g_y)
    x = 0.70 - np.sqrt(np.maximum(0.25 ** 2 - nearest_y ** 2, 0.0))
    return np.where(np.abs(nearest_y) < 0.25, np.minimum(x, CFG.x_max), CFG.x_max) - 0.31


@pytest.mark.parametrize("path", ["roi_mask-424", "paper-colour-424"])
def test_cylinder_matches_its_closed_form_profile(path):
    """Cylinder r = 0.25 with its front at x = 0.45: in each column the RGB-D path reads the
    nearest point of the circle x(y) = 0.70 - sqrt(r^2 - y^2), the LiDAR path at most one cell
    (2 cm) farther (at 424 x 240, with either edge source)."""
    config = PAPER_COLOUR if path == "paper-colour-424" else dict(rgbd=dict(width=424,
                                                                             height=240))
    diagram, _, sensors = build("cylinder", ObjectPlacement(gap=0.15), noise_free(**config))
    lidar, rgbd, _ = descriptors_after_first_frame(diagram, sensors)
    expected = cylinder_profile()
    np.testing.assert_allclose(rgbd, expected, atol=0.01)
    assert np.all(lidar >= expected - 0.005) and np.all(lidar <= expected + 0.02)


def test_cylinder_profile_with_the_default_camera():
    """At 256 x 144 the circle is sampled every ~7 mm, so in the two steepest columns (1, 10:
    dx/dy = 1.3 at their inner edge) the nearest edge pixel can lie ~1 pixel inside the column:
    1.5 cm there, 1 cm elsewhere."""
    diagram, _, sensors = build("cylinder", ObjectPlacement(gap=0.15))
    _, rgbd, _ = descriptors_after_first_frame(diagram, sensors)
    expected = cylinder_profile()
    steep = [1, 10]
    np.testing.assert_allclose(rgbd[steep], expected[steep], atol=0.015)
    np.testing.assert_allclose(np.delete(rgbd, steep), np.delete(expected, steep), atol=0.01)


def test_ports_and_names():
    diagram, _, sensors = build()
    assert sensors.lidar_cloud.get_name() == "point_cloud"
    assert sensors.lidar_descriptor.get_name() == "descriptor"
    assert sensors.rgbd_descriptor.get_name() == "descriptor"
    assert sensors.rgbd_mask.get_name() == "mask"
    assert sensors.lidar_end_x.get_name() == sensors.rgbd_end_x.get_name() == "proximity_end_x"
    for name in ("lidar", "lidar_descriptor", "rgbd_camera", "rgbd_descriptor"):
        assert diagram.HasSubsystemNamed(name) if hasattr(diagram, "HasSubsystemNamed") \
            else diagram.GetSubsystemByName(name)
    assert sensors.lidar_descriptor.size() == CFG.S


def test_disabled_sensors_have_no_ports():
    _, _, sensors = build(config=noise_free(rgbd_enabled=False))
    assert sensors.rgbd_camera is None and sensors.rgbd_descriptor is None
    assert sensors.lidar_descriptor is not None
    _, _, sensors = build(config=noise_free(lidar_enabled=False))
    assert sensors.lidar is None and sensors.lidar_cloud is None
    assert sensors.rgbd_descriptor is not None


def test_descriptor_follows_the_frame_after_the_processing_delay():
    diagram, _, sensors = build(config=noise_free(processing_delay=0.02))
    simulator = Simulator(diagram)
    context = simulator.get_context()
    descriptor_context = sensors.lidar_descriptor_system.GetMyContextFromRoot(context)
    simulator.AdvanceTo(0.015)
    np.testing.assert_allclose(sensors.lidar_descriptor.Eval(descriptor_context), EMPTY)
    simulator.AdvanceTo(0.025)
    np.testing.assert_allclose(sensors.lidar_descriptor.Eval(descriptor_context)[COVERED], 0.14,
                               atol=0.01)


@pytest.mark.parametrize("config, message", [
    (VisualSensorsConfig(processing_delay=0.1), "processing_delay"),
    (VisualSensorsConfig(rgbd=RgbdCameraConfig(render_label=False),
                         rgbd_descriptor=RgbdDescriptorConfig(segmenter="label")),
     "render_label"),
    (VisualSensorsConfig(rgbd_descriptor=RgbdDescriptorConfig(segmenter="sam2")),
     "rgbd_descriptor.segmenter"),
    (VisualSensorsConfig(rgbd_descriptor=RgbdDescriptorConfig(canny_low=200.0)),
     "rgbd_descriptor.canny_low"),
    (VisualSensorsConfig(rgbd_descriptor=RgbdDescriptorConfig(edge_source="depth")),
     "rgbd_descriptor.edge_source"),
    (VisualSensorsConfig(rgbd_descriptor=RgbdDescriptorConfig(edge_source="color")),
     "render_color"),
    (VisualSensorsConfig(lidar_enabled="yes"), "visual_sensors.lidar_enabled"),
])
def test_config_validate_names_the_field(config, message):
    with pytest.raises(ValueError, match=message):
        config.validate()


def test_visual_sensors_config_loads_from_yaml():
    config = yaml_load_typed(schema=VisualSensorsConfig, data="""
rgbd_enabled: false
lidar:
  range_noise: 0.02
  mount: {xyz: [0.0, 0.0, 0.05], rpy_deg: [0, 40, 0]}
descriptor: {x_max: 0.70, g_x: 0.02}
rgbd_descriptor:
  segmenter: label
  depth_segmenter: {floor_margin: 0.04}
""", defaults=VisualSensorsConfig())
    assert not config.rgbd_enabled and config.lidar.range_noise == 0.02
    assert config.lidar.mount.rpy_deg == [0.0, 40.0, 0.0]
    assert config.descriptor.M == 20
    assert config.rgbd_descriptor.depth_segmenter.floor_margin == 0.04
    config.validate()
    default = VisualSensorsConfig()
    assert yaml_load_typed(schema=VisualSensorsConfig, data=yaml_dump_typed(default)) == default
