"""The visual sensors of a pushing system, added to a Diagram in one call.

    sensors = add_visual_sensors(builder, world, VisualSensorsConfig())
    builder.Connect(sensors.lidar_descriptor, cpm.get_descriptor_input_port())

adds a headless RenderEngineVtk (and a rendered floor) to the world's SceneGraph (unless no
sensor renders: the LiDAR alone with `lidar.backend: raycast`), the OS0-32
`Lidar` and its `LidarDescriptor`, and the D435i `RgbdCamera` and its `RgbdDescriptor`, all on
the robot's `sensor_mount` and all at 10 Hz. The plant must already be finalized (`add_world`
does that) and the Diagram not yet built.

Timing: the sensors capture at `offset + k · period`; the descriptor Systems read the frame
`processing_delay` later, so `lidar_descriptor` / `rgbd_descriptor` hold the descriptor of the
frame captured at t from t + processing_delay on. A disabled sensor costs nothing and its ports
are None.
"""

import math
from dataclasses import dataclass, field

from pydrake.systems.framework import DiagramBuilder, OutputPort

from drake_push.sensing.descriptor import DescriptorConfig
from drake_push.sensing.descriptor_systems import (
    LidarDescriptor,
    RgbdDescriptor,
    RgbdDescriptorConfig,
)
from drake_push.sensing.lidar import Lidar, LidarConfig, add_lidar
from drake_push.sensing.rendering import RENDERER_NAME, add_renderer, object_labels, robot_boxes
from drake_push.sensing.rgbd import RgbdCamera, RgbdCameraConfig, add_rgbd_camera
from drake_push.sensing.segmentation import CameraModel
from drake_push.sim.world import World
from drake_push.validation import check_bool


@dataclass
class VisualSensorsConfig:
    """Which visual sensors a system carries and how they are set up."""

    lidar_enabled: bool = True
    rgbd_enabled: bool = True
    lidar: LidarConfig = field(default_factory=LidarConfig)
    rgbd: RgbdCameraConfig = field(default_factory=RgbdCameraConfig)
    descriptor: DescriptorConfig = field(default_factory=DescriptorConfig)
    """ROI and voxel grid of both descriptors."""
    rgbd_descriptor: RgbdDescriptorConfig = field(default_factory=RgbdDescriptorConfig)
    processing_delay: float = 0.005
    """Time from a sensor frame to its descriptor (s); must be less than the sensor period."""

    def validate(self) -> "VisualSensorsConfig":
        for name in ("lidar_enabled", "rgbd_enabled"):
            check_bool(f"visual_sensors.{name}", getattr(self, name))
        self.lidar.validate()
        self.rgbd.validate()
        self.descriptor.validate()
        self.rgbd_descriptor.validate()
        delay = self.processing_delay
        if not isinstance(delay, (int, float)) or not math.isfinite(delay) or delay < 0:
            raise ValueError(f"visual_sensors.processing_delay must be a number >= 0 s, got "
                             f"{delay!r}")
        for name in ("lidar", "rgbd"):
            period = getattr(self, name).period
            if getattr(self, f"{name}_enabled") and not delay < period:
                raise ValueError(f"visual_sensors.processing_delay must be < {name}.period = "
                                 f"{period} s, got {delay}")
        if self.rgbd_enabled and self.rgbd_descriptor.segmenter == "label" \
                and not self.rgbd.render_label:
            raise ValueError("visual_sensors.rgbd_descriptor.segmenter 'label' needs "
                             "rgbd.render_label = true")
        if self.rgbd_enabled and self.rgbd_descriptor.edge_source == "color" \
                and not self.rgbd.render_color:
            raise ValueError("visual_sensors.rgbd_descriptor.edge_source 'color' needs "
                             "rgbd.render_color = true")
        return self


@dataclass
class VisualSensors:
    """Handles into the added sensors. Ports are None for a disabled sensor."""

    lidar: Lidar | None
    rgbd_camera: RgbdCamera | None
    lidar_descriptor_system: LidarDescriptor | None
    rgbd_descriptor_system: RgbdDescriptor | None
    lidar_cloud: OutputPort | None
    """PointCloud of the LiDAR frame, base frame R (m)."""
    lidar_descriptor: OutputPort | None
    """(S,) LiDAR proximity-vector norms (m)."""
    rgbd_descriptor: OutputPort | None
    """(S,) RGB-D edge proximity norms (m)."""
    lidar_end_x: OutputPort | None
    """(S,) x in R of the LiDAR proximity vectors' ends (m), before the norm."""
    rgbd_end_x: OutputPort | None
    """(S,) x in R of the RGB-D edge proximity vectors' ends (m), before the norm."""
    rgbd_mask: OutputPort | None
    """(H, W) bool mask of the segmented object."""
    renderer_name: str | None
    """The RenderEngineVtk the sensors render with; None when none renders (the LiDAR alone,
    with `backend: raycast`)."""


def add_visual_sensors(builder: DiagramBuilder, world: World,
                       config: VisualSensorsConfig = VisualSensorsConfig()) -> VisualSensors:
    """Adds the renderer, the LiDAR, the RGB-D camera and their descriptor Systems for `world`
    (whose plant is finalized) to `builder`; see the module docstring."""
    config.validate()
    renders = config.rgbd_enabled or (config.lidar_enabled and config.lidar.backend == "render")
    renderer = add_renderer(world, RENDERER_NAME) if renders else None
    lidar = rgbd = lidar_desc = rgbd_desc = None
    if config.lidar_enabled:
        lidar = add_lidar(builder, world, config.lidar, renderer or RENDERER_NAME)
        lidar_desc = builder.AddNamedSystem("lidar_descriptor", LidarDescriptor(
            config.descriptor, config.lidar.period,
            config.lidar.offset + config.processing_delay))
        builder.Connect(lidar.get_point_cloud_output_port(),
                        lidar_desc.get_point_cloud_input_port())
    if config.rgbd_enabled:
        rgbd = add_rgbd_camera(builder, world, config.rgbd, renderer)
        camera = CameraModel(rgbd.K, rgbd.X_RC, config.rgbd.width, config.rgbd.height)
        rgbd_desc = builder.AddNamedSystem("rgbd_descriptor", RgbdDescriptor(
            camera, config.descriptor, config.rgbd_descriptor, config.rgbd.period,
            config.rgbd.offset + config.processing_delay, labels=object_labels(world),
            exclude_boxes=robot_boxes(world)))
        if rgbd.get_color_image_output_port() is not None:
            builder.Connect(rgbd.get_color_image_output_port(),
                            rgbd_desc.get_color_image_input_port())
        builder.Connect(rgbd.get_depth_image_output_port(), rgbd_desc.get_depth_image_input_port())
        if rgbd.get_label_image_output_port() is not None:
            builder.Connect(rgbd.get_label_image_output_port(),
                            rgbd_desc.get_label_image_input_port())
    return VisualSensors(
        lidar=lidar, rgbd_camera=rgbd, lidar_descriptor_system=lidar_desc,
        rgbd_descriptor_system=rgbd_desc,
        lidar_cloud=None if lidar is None else lidar.get_point_cloud_output_port(),
        lidar_descriptor=None if lidar_desc is None else lidar_desc.get_descriptor_output_port(),
        rgbd_descriptor=None if rgbd_desc is None else rgbd_desc.get_descriptor_output_port(),
        lidar_end_x=None if lidar_desc is None else lidar_desc.get_proximity_end_x_output_port(),
        rgbd_end_x=None if rgbd_desc is None else rgbd_desc.get_proximity_end_x_output_port(),
        rgbd_mask=None if rgbd_desc is None else rgbd_desc.get_mask_output_port(),
        renderer_name=renderer)
