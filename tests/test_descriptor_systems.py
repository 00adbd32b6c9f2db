"""Tests of drake_push.sensing.descriptor_systems and drake_push.sensing.visual.

Closed form: the paper box (0.40 m wide, yaw 0) placed with gap 0.15 has its face at x = 0.45,
so the 8 columns it covers read 0.45 - 0.31 = 0.14 and the others the empty 0.31. The LiDAR and
RGB-D paths must agree within 2 cm per column on the box, the cylinder and rotated boxes.
"""

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.perception import PointCloud
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I, ImageRgba8U

from drake_push.sensing.descriptor import DescriptorConfig
from drake_push.sensing.descriptor_systems import (
    LidarDescriptor,
    RgbdDescriptor,
    RgbdDescriptorConfig,
    rgbd_edge_points,
)
from drake_push.sensing.lidar import LidarConfig, to_point_cloud
from drake_push.sensing.rendering import object_labels, robot_boxes
from drake_push.sensing.rgbd import RgbdCameraConfig
from drake_push.sensing.segmentation import CameraModel
from drake_push.sensing.visual import VisualSensorsConfig, add_visual_sensors
from drake_push.sim.world import ObjectPlacement, WorldConfig, add_world

CFG = DescriptorConfig()
EMPTY = CFG.empty_descriptor()
COVERED = np.arange(2, 10)


def noise_free(**overrides):
    return VisualSensorsConfig(lidar=LidarConfig(range_noise=0.0),
                               rgbd=RgbdCameraConfig(depth_noise_scale=0.0), **overrides)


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
    system.point_cloud_input.FixValue(context, to_point_cloud(points) if not isinstance(
        points, PointCloud) else points)
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.0)
    return np.array(system.descriptor_output.Eval(context))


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
    system.point_cloud_input.FixValue(context, to_point_cloud(face_points()))
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.04)
    np.testing.assert_allclose(system.descriptor_output.Eval(context), EMPTY)
    simulator.AdvanceTo(0.06)
    np.testing.assert_allclose(system.descriptor_output.Eval(context)[COVERED], 0.14)


# ---------------------------------------------------------------------------------------------
# RgbdDescriptor with fixed images

@pytest.fixture(scope="module")
def box_frame():
    """Noise-free colour, depth, label of the box scene and the camera model."""
    diagram, world, sensors = build()
    context = diagram.CreateDefaultContext()
    camera = sensors.rgbd_camera
    qo = camera.query_object_input.Eval(camera.GetMyContextFromRoot(context))
    images = camera.render_images(qo)
    model = CameraModel(camera.K, camera.X_RC, 424, 240)
    return images, model, world


def rgbd_descriptor_of(images, model, world, segmenter="depth", connect_label=True):
    color, depth, label = images
    system = RgbdDescriptor(model, CFG, RgbdDescriptorConfig(segmenter=segmenter),
                            labels=object_labels(world), exclude_boxes=robot_boxes(world))
    context = system.CreateDefaultContext()
    system.color_image_input.FixValue(context, color)
    system.depth_image_input.FixValue(context, depth)
    if connect_label:
        system.label_image_input.FixValue(context, label)
    Simulator(system, context).AdvanceTo(0.0)
    return (np.array(system.descriptor_output.Eval(context)),
            system.mask_output.Eval(context), system.edge_points_output.Eval(context))


@pytest.mark.parametrize("segmenter", ["depth", "label"])
def test_rgbd_descriptor_system_closed_form(box_frame, segmenter):
    images, model, world = box_frame
    d, mask, edges = rgbd_descriptor_of(images, model, world, segmenter,
                                        connect_label=segmenter == "label")
    np.testing.assert_allclose(d[COVERED], 0.14, atol=0.01)
    np.testing.assert_allclose(np.delete(d, COVERED), 0.31)
    assert mask.sum() > 20000 and len(edges) > 100


def test_rgbd_descriptor_empty_inputs(box_frame):
    images, model, world = box_frame
    color, depth, label = images
    for fill in (np.inf, np.nan, 0.0):
        blank = ImageDepth32F(424, 240)
        blank.mutable_data[:] = fill
        d, mask, edges = rgbd_descriptor_of((color, blank, label), model, world)
        np.testing.assert_allclose(d, EMPTY)
        assert not mask.any() and len(edges) == 0
    nothing = ImageLabel16I(424, 240)
    nothing.mutable_data[:] = 0
    d, mask, _ = rgbd_descriptor_of((color, depth, nothing), model, world, "label")
    np.testing.assert_allclose(d, EMPTY)
    with pytest.raises(ValueError, match="labels"):
        RgbdDescriptor(model, CFG, RgbdDescriptorConfig(segmenter="label"))


def test_rgbd_edge_points_need_a_mask(box_frame):
    (color, depth, _), model, _ = box_frame
    c, z = np.asarray(color.data), np.asarray(depth.data)[..., 0]
    assert rgbd_edge_points(c, z, np.zeros(z.shape, bool), model.K, model.X_RC).shape == (0, 3)


def test_rgbd_descriptor_rejects_other_image_sizes(box_frame):
    images, model, world = box_frame
    with pytest.raises(Exception, match="424 x 240"):
        rgbd_descriptor_of((ImageRgba8U(64, 48), ImageDepth32F(64, 48), images[2]), model,
                           world)


def test_object_beyond_the_roi_gives_the_empty_descriptor():
    diagram, _, sensors = build(placement=ObjectPlacement(gap=0.5))
    lidar, rgbd, _ = descriptors_after_first_frame(diagram, sensors)
    np.testing.assert_allclose(lidar, EMPTY)
    np.testing.assert_allclose(rgbd, EMPTY)


# ---------------------------------------------------------------------------------------------
# The whole visual-sensor stack

def test_box_closed_form_through_both_paths():
    diagram, _, sensors = build()
    lidar, rgbd, _ = descriptors_after_first_frame(diagram, sensors)
    for d in (lidar, rgbd):
        np.testing.assert_allclose(d[COVERED], 0.14, atol=0.01)
        np.testing.assert_allclose(np.delete(d, COVERED), 0.31)


@pytest.mark.parametrize("obj, placement", [
    ("cylinder", ObjectPlacement(gap=0.15)),
    ("box", ObjectPlacement(gap=0.10, yaw_deg=30.0)),
    ("box", ObjectPlacement(gap=0.05, lateral=0.1, yaw_deg=20.0)),
    ("nonuniform_box", ObjectPlacement(gap=0.05, yaw_deg=45.0)),
])
def test_lidar_and_rgbd_paths_agree(obj, placement):
    diagram, _, sensors = build(obj, placement)
    lidar, rgbd, _ = descriptors_after_first_frame(diagram, sensors)
    assert (lidar < 0.30).sum() >= 8
    np.testing.assert_allclose(lidar, rgbd, atol=0.02)


def test_cylinder_matches_its_closed_form_profile():
    """Cylinder r = 0.25 with its front at x = 0.45: in each column the RGB-D path reads the
    nearest point of the circle x(y) = 0.70 - sqrt(r^2 - y^2), the LiDAR path at most one cell
    (2 cm) farther."""
    diagram, _, sensors = build("cylinder", ObjectPlacement(gap=0.15))
    lidar, rgbd, _ = descriptors_after_first_frame(diagram, sensors)
    lo = CFG.y_min + CFG.g_y * np.arange(CFG.S)
    nearest_y = np.clip(0.0, lo, lo + CFG.g_y)
    x = 0.70 - np.sqrt(np.maximum(0.25 ** 2 - nearest_y ** 2, 0.0))
    expected = np.where(np.abs(nearest_y) < 0.25, np.minimum(x, CFG.x_max), CFG.x_max) - 0.31
    np.testing.assert_allclose(rgbd, expected, atol=0.01)
    assert np.all(lidar >= expected - 0.005) and np.all(lidar <= expected + 0.02)


def test_ports_and_names():
    diagram, _, sensors = build()
    assert sensors.lidar_cloud.get_name() == "point_cloud"
    assert sensors.lidar_descriptor.get_name() == "descriptor"
    assert sensors.rgbd_descriptor.get_name() == "descriptor"
    assert sensors.rgbd_mask.get_name() == "mask"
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
