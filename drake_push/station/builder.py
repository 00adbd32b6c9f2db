"""The station builder: `build_system` turns a SystemConfig and a target into one Diagram —
world (plant + scene graph), OmniBase, TactileSkin and the RPS, with the RPS `contact` input wired
to the system's `contact_source` (the skin, or the CPM on a visual sensor's descriptor) and, when
asked, the visual sensors recording — and exports the ports a trial, a test or a tutorial reads,
by name (`system.diagram.GetOutputPort("base_pose")`).

.. pydrake_system::

    name: PushingSystem
    output_ports:
    - true_contact
    - estimated_contact (CPM systems)
    - contact_probabilities (CPM systems)
    - contact_sigma (CPM systems)
    - learned_contact, learned_used (cross-checked CPM systems)
    - base_pose
    - object_pose
    - twist
    - rps_mode
    - contact_distance
    - taxels
    - normal_force
    - force_profile
    - contact_centre
    - lidar_descriptor (with the LiDAR)
    - lidar_end_x (with the LiDAR)
    - lidar_cloud (with the LiDAR)
    - rgbd_descriptor (with the RGB-D camera)
    - rgbd_end_x (with the RGB-D camera)
    - rgbd_depth_image (with the RGB-D camera)

Output ports (frames: W the world, R the base frame, x forward, y left; all sampled state, so
each changes only at its system's updates, whose instants are in `drake_push.station.timing`):
    true_contact: [type, l] from the tactile skin, the truth: type 0 none / 1 point / 2 line,
        l the lateral contact position on the bumper in R (m).
    estimated_contact: [type, l] of the CPM, the skin's convention (only where a CPM drives).
    contact_probabilities: the CPM's softmax over (none, point, line) (only where a CPM drives).
    contact_sigma: [σ_l], the CPM's standard deviation of l (m; NaN for a model without
        uncertainty; only where a CPM drives).
    learned_contact, learned_used: with `cpm.estimator: cross_checked`, the CPM's own [type, l]
        and [1] where it drives ([0] where the geometric estimate does).
    base_pose: world [x, y, θ] of the base (m, m, rad).
    object_pose: world [x, y, yaw] of the object (m, m, rad).
    twist: the commanded base-frame twist [v_x, v_y, ω] after the velocity limits (m/s, m/s,
        rad/s), as the OmniBase applies it.
    rps_mode: [RpsMode] of the controller, as a float.
    contact_distance: [d], the true contact point's distance to the target (m; NaN without
        contact), at the controller's updates from the controller's own inputs.
    taxels: (12,) normal force on each taxel, right (−y) to left (+y) (N).
    normal_force: [f], the total bumper–object normal force (N).
    force_profile: the skin's filtered line force density along the bumper, right to left (N/m).
    contact_centre: [l_c], the continuous truth: the force-weighted centre of the skin's touched
        region (m in R; NaN without contact; `drake_push.sensing.tactile.force_weighted_centre`).
    lidar_descriptor / rgbd_descriptor: (S,) proximity-vector norms of the sensor's descriptor
        (m), whenever that sensor is carried (recorded or driving).
    lidar_end_x / rgbd_end_x: (S,) x in R of the same proximity vectors' ends (m), before the
        norm folds the first cell's front half (`drake_push.sensing.descriptor.descriptor_norms`);
        what the geometric estimator reads.
    lidar_cloud: PointCloud of the LiDAR frame, xyz in R (m).
    rgbd_depth_image: ImageDepth32F of the camera, depth along its optical axis (m).
"""

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_push.control.rps import ReactivePushingController
from drake_push.perception.cross_check import CrossCheckedContact
from drake_push.perception.geometric import GeometricContactEstimator
from drake_push.sensing.tactile import TactileSkin
from drake_push.sensing.visual import VisualSensors, add_visual_sensors
from drake_push.sim.omni_base import OmniBase
from drake_push.sim.world import World, add_world
from drake_push.station.config import SystemConfig
from drake_push.station.monitor import ContactDistanceMonitor
from drake_push.station.poses import add_base_pose, add_object_pose
from drake_push.station.timing import aligned_sensors, cpm_offset, omni_base_offset, sensing_offset

if TYPE_CHECKING:  # the CPM module imports torch, which only CPM systems need
    from drake_push.perception.cpm_system import ContactPerceptionModule


def _make_cpm(config: SystemConfig) -> "ContactPerceptionModule | GeometricContactEstimator":
    """The contact estimator of `config` (the CPM, or the geometric estimator with
    `cpm.estimator: geometric`), updating at `cpm_offset`."""
    if config.cpm.estimator == "geometric":
        return GeometricContactEstimator(config.sensors.descriptor, config.cpm.geometric,
                                         period=config.rps.control_period,
                                         offset=cpm_offset(config))
    # Imported here: the CPM imports torch (~1 s), which the skin-driven systems never need.
    from drake_push.perception.cpm_system import ContactPerceptionModule

    return ContactPerceptionModule.from_directory(
        config.cpm.resolved_model_dir(), descriptor_config=config.sensors.descriptor,
        period=config.rps.control_period, offset=cpm_offset(config), warmup=config.cpm.warmup)


def _add_estimator(builder: DiagramBuilder, config: SystemConfig, sensors: VisualSensors):
    """Adds the contact estimator of `config` fed by the sensor of `config.contact_source` and
    returns the System whose contact output feeds the RPS: the CPM or the geometric estimator
    (named "cpm"), or, with `cpm.estimator: cross_checked`, the CrossCheckedContact ("cpm")
    reading both ("cpm_learned", "cpm_geometric")."""
    def add(name: str, estimator):
        estimator = builder.AddNamedSystem(name, estimator)
        # the estimator's one input: the sensor's descriptor (CPM) or its ends (geometric)
        builder.Connect(getattr(sensors, f"{config.contact_source}_{estimator.SENSOR_OUTPUT}"),
                        estimator.get_input_port(0))
        return estimator

    if config.cpm.estimator != "cross_checked":
        return add("cpm", _make_cpm(config))
    learned = add("cpm_learned", _make_cpm(config))
    geometric = add("cpm_geometric", _make_cpm(dataclasses.replace(
        config, cpm=dataclasses.replace(config.cpm, estimator="geometric"))))
    chooser = builder.AddNamedSystem("cpm", CrossCheckedContact(config.cpm.max_disagreement))
    for source, name in ((learned.get_contact_output_port(), "learned_contact"),
                         (learned.get_contact_probabilities_output_port(),
                          "learned_probabilities"),
                         (learned.get_contact_sigma_output_port(), "learned_sigma"),
                         (geometric.get_contact_output_port(), "geometric_contact"),
                         (geometric.get_contact_probabilities_output_port(),
                          "geometric_probabilities")):
        builder.Connect(source, chooser.GetInputPort(name))
    builder.ExportOutput(learned.get_contact_output_port(), "learned_contact")
    builder.ExportOutput(chooser.get_learned_used_output_port(), "learned_used")
    return chooser


@dataclass
class PushingSystem:
    """A built pushing Diagram (its exported ports: see the module docstring) and handles into
    it."""

    diagram: Diagram
    world: World
    skin: TactileSkin
    controller: ReactivePushingController
    omni_base: OmniBase
    monitor: ContactDistanceMonitor
    config: SystemConfig
    sensors: VisualSensors | None = None
    """The visual sensors, when recorded or driving."""
    cpm: "ContactPerceptionModule | GeometricContactEstimator | None" = None
    """The contact estimator feeding the RPS, for the "lidar" and "rgbd" sources: the
    ContactPerceptionModule, or the GeometricContactEstimator (`cpm.estimator: geometric`)."""

    def output_port_names(self) -> list[str]:
        """Names of the Diagram's exported output ports."""
        return [self.diagram.get_output_port(i).get_name()
                for i in range(self.diagram.num_output_ports())]


def _checked_target(target) -> np.ndarray:
    given = target
    try:
        target = np.asarray(target, dtype=float)
    except (TypeError, ValueError):
        target = np.zeros(0)
    if target.shape != (2,) or not np.all(np.isfinite(target)):
        raise ValueError(f"target must be two finite numbers [x, y] in metres, got "
                         f"{given!r}")
    return target


def _export_sensors(builder: DiagramBuilder, sensors: VisualSensors) -> None:
    ports = {"lidar_descriptor": sensors.lidar_descriptor, "lidar_cloud": sensors.lidar_cloud,
             "rgbd_descriptor": sensors.rgbd_descriptor, "lidar_end_x": sensors.lidar_end_x,
             "rgbd_end_x": sensors.rgbd_end_x,
             "rgbd_depth_image": None if sensors.rgbd_camera is None
             else sensors.rgbd_camera.get_depth_image_output_port()}
    for name, port in ports.items():
        if port is not None:
            builder.ExportOutput(port, name)


def _connect_sigma(builder, config: SystemConfig, controller, cpm) -> None:
    """Feeds the CPM's σ_l to the uncertainty-aware RPS; refuses a system whose contact source
    cannot give one (the skin, or a model trained without uncertainty)."""
    if not config.rps.uncertainty.enabled:
        return
    if cpm is None:
        raise ValueError("rps.uncertainty.enabled needs a CPM with uncertainty (contact_source "
                         f"lidar or rgbd), but this system's contact source is "
                         f"{config.contact_source!r}")
    if config.cpm.estimator != "learned":
        raise ValueError("rps.uncertainty.enabled needs a CPM with uncertainty, but cpm.estimator "
                         f"is {config.cpm.estimator!r}, which estimates no σ_l (or, "
                         "cross-checked, none where the geometric estimate is used)")
    if not cpm.has_uncertainty:
        raise ValueError(f"rps.uncertainty.enabled needs a CPM with uncertainty, but the model "
                         f"in {str(config.cpm.resolved_model_dir())!r} was trained without it "
                         "(train one with `drake-push train --uncertainty ensemble`, or set "
                         "rps.uncertainty.enabled: false)")
    builder.Connect(cpm.get_contact_sigma_output_port(),
                    controller.get_contact_sigma_input_port())


def build_system(config: SystemConfig, target, meshcat=None) -> PushingSystem:
    """Builds the Diagram of `config` pushing towards the world point `target` [x, y] (m).

    With `meshcat`, a MeshcatVisualizer is added (for live viewing or a recorded replay).
    """
    target = _checked_target(target)
    config.validate()
    builder = DiagramBuilder()
    world = add_world(builder, config.world)
    plant = world.plant
    base_pose = add_base_pose(builder, world).get_output_port()
    object_pose = add_object_pose(builder, world)

    skin = builder.AddNamedSystem(
        "tactile_skin", TactileSkin(world.bumper_geometries, world.object_geometries,
                                    config.tactile, offset=sensing_offset(config)))
    builder.Connect(plant.get_contact_results_output_port(),
                    skin.get_contact_results_input_port())
    builder.Connect(base_pose, skin.get_base_pose_input_port())

    controller = builder.AddNamedSystem("rps", ReactivePushingController(config.rps))
    target_source = builder.AddNamedSystem("target", ConstantVectorSource(target))
    builder.Connect(target_source.get_output_port(), controller.get_target_input_port())
    builder.Connect(base_pose, controller.get_base_pose_input_port())

    sensors = cpm = None
    if config.record_sensors or config.contact_source != "tactile":
        sensors = add_visual_sensors(builder, world, aligned_sensors(config))
    if config.contact_source == "tactile":
        builder.Connect(skin.get_contact_output_port(), controller.get_contact_input_port())
    else:
        cpm = _add_estimator(builder, config, sensors)
        builder.Connect(cpm.get_contact_output_port(), controller.get_contact_input_port())
    _connect_sigma(builder, config, controller, cpm)

    omni_base = builder.AddNamedSystem(
        "omni_base", OmniBase(config.omni_base, period=config.rps.control_period,
                              offset=omni_base_offset(config)))
    builder.Connect(controller.get_twist_output_port(), omni_base.get_twist_input_port())
    builder.Connect(base_pose, omni_base.get_base_pose_input_port())
    builder.Connect(omni_base.get_desired_state_output_port(),
                    plant.get_desired_state_input_port(world.base))

    monitor = builder.AddNamedSystem("contact_distance", ContactDistanceMonitor(config.rps))
    builder.Connect(skin.get_contact_output_port(), monitor.get_contact_input_port())
    builder.Connect(base_pose, monitor.get_base_pose_input_port())
    builder.Connect(target_source.get_output_port(), monitor.get_target_input_port())

    builder.ExportOutput(skin.get_contact_output_port(), "true_contact")
    if cpm is not None:
        builder.ExportOutput(cpm.get_contact_output_port(), "estimated_contact")
        builder.ExportOutput(cpm.get_contact_probabilities_output_port(),
                             "contact_probabilities")
        builder.ExportOutput(cpm.get_contact_sigma_output_port(), "contact_sigma")
    builder.ExportOutput(base_pose, "base_pose")
    builder.ExportOutput(object_pose.get_object_pose_output_port(), "object_pose")
    builder.ExportOutput(omni_base.get_limited_twist_output_port(), "twist")
    builder.ExportOutput(controller.get_mode_output_port(), "rps_mode")
    builder.ExportOutput(monitor.get_distance_output_port(), "contact_distance")
    builder.ExportOutput(skin.get_taxels_output_port(), "taxels")
    builder.ExportOutput(skin.get_normal_force_output_port(), "normal_force")
    builder.ExportOutput(skin.get_force_profile_output_port(), "force_profile")
    builder.ExportOutput(skin.get_contact_centre_output_port(), "contact_centre")
    if sensors is not None:
        _export_sensors(builder, sensors)

    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        MeshcatVisualizer.AddToBuilder(builder, world.scene_graph, meshcat,
                                       MeshcatVisualizerParams(publish_period=0.1))
    diagram = builder.Build()
    diagram.set_name(f"drake_push_{config.contact_source}")
    return PushingSystem(diagram=diagram, world=world, skin=skin, controller=controller,
                         omni_base=omni_base, monitor=monitor, config=config, sensors=sensors,
                         cpm=cpm)
