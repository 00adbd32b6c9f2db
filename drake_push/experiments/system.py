"""Whole pushing systems: their YAML configuration and the Diagram that wires them.

A system YAML (`systems/*.yaml`) is loaded into `SystemConfig` with
`pydrake.common.yaml.yaml_load_typed`; unknown keys are errors. `build_system` turns a config and
a target into one Diagram: world (plant + scene graph), OmniBase, TactileSkin and the RPS, with
the RPS `contact` input wired to the system's `contact_source` — the skin, or the CPM on a visual
sensor's descriptor — and, when asked, the visual sensors recording.
"""

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_file, yaml_load_typed
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain

from drake_push.control.rps import ReactivePushingController, RpsParams, contact_point_error
from drake_push.resources import data_dir
from drake_push.sensing.tactile import TactileSkin, TactileSkinConfig
from drake_push.sensing.visual import VisualSensors, VisualSensorsConfig, add_visual_sensors
from drake_push.sim.omni_base import OmniBase, OmniBaseConfig
from drake_push.sim.world import World, WorldConfig, add_world

CONTACT_SOURCES = ("tactile", "lidar", "rgbd")
"""What feeds the RPS `contact` input: the tactile skin, or the CPM on the LiDAR's or the RGB-D
camera's descriptor (the skin is then still simulated, as the logged truth)."""


@dataclass
class CpmConfig:
    """The Contact Perception Module of a substitute system."""

    model_dir: str = ""
    """Folder of a trained CPM (`drake-push train`); empty selects the model shipped with
    drake-push."""
    warmup: str = "none"
    """Output before 20 descriptors exist: "none" (no contact) or "pad" (see the CPM system)."""

    def validate(self) -> None:
        if self.warmup not in ("none", "pad"):
            raise ValueError(f"cpm.warmup must be 'none' or 'pad', got {self.warmup!r}")

    def resolved_model_dir(self) -> Path:
        """The model folder to load, checked to exist."""
        path = Path(self.model_dir).expanduser() if self.model_dir else data_dir("models") / "cpm"
        if not (path / "model.json").is_file():
            where = f"cpm.model_dir {str(path)!r}" if self.model_dir else \
                f"the shipped model folder {str(path)!r}"
            raise ValueError(f"no trained CPM in {where} (expected model.json, cle.pt, cte.pt; "
                             "train one with `drake-push train`)")
        return path


@dataclass
class TrialLimits:
    """When a trial ends (the paper's rules)."""

    max_time: float = 300.0
    """Simulated time limit (s)."""
    max_contact_lost: float = 150.0
    """Cumulative time without contact after the first contact that ends a trial (s)."""
    success_distance: float = 0.05
    """The true contact point within this distance of the target is a success (m)."""
    record_period: float = 0.1
    """Period of the recorded time series (s)."""

    def validate(self) -> None:
        for name in ("max_time", "max_contact_lost", "success_distance", "record_period"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"trial.{name} must be a positive number, got {value!r}")


@dataclass
class SystemConfig:
    """A whole pushing system: what is wired and with which parameters."""

    description: str = ""
    contact_source: str = "tactile"
    """Which system feeds the RPS `contact` input; one of CONTACT_SOURCES."""
    world: WorldConfig = field(default_factory=WorldConfig)
    omni_base: OmniBaseConfig = field(default_factory=OmniBaseConfig)
    tactile: TactileSkinConfig = field(default_factory=TactileSkinConfig)
    rps: RpsParams = field(default_factory=RpsParams)
    trial: TrialLimits = field(default_factory=TrialLimits)
    record_sensors: bool = False
    """Carry the LiDAR and RGB-D camera of `sensors` as passive recorders (the paper's
    data-collection set-up): the trial series gain `lidar_descriptor` and `rgbd_descriptor`."""
    record_clouds: bool = False
    """With `record_sensors`, also keep the raw LiDAR clouds in the series."""
    sensors: VisualSensorsConfig = field(default_factory=VisualSensorsConfig)
    """The visual sensors. Their frame offsets are set by the system so that each descriptor is
    ready when the skin samples (see `sensing_offset`)."""
    cpm: CpmConfig = field(default_factory=CpmConfig)
    """The CPM, used when `contact_source` is "lidar" or "rgbd"."""

    def validate(self) -> None:
        if self.contact_source not in CONTACT_SOURCES:
            raise ValueError(f"contact_source must be one of {CONTACT_SOURCES}, got "
                             f"{self.contact_source!r}")
        self.world.validate()
        self.omni_base.validate()
        self.tactile.validate()
        self.rps.validate()
        self.trial.validate()
        for name in ("record_sensors", "record_clouds"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if self.record_sensors or self.contact_source != "tactile":
            self.sensors.validate()
        if self.contact_source != "tactile":
            self.cpm.validate()


def _section_fields(schema) -> dict | None:
    """{field name: type} of a config section type (a dataclass or a pydrake config struct
    such as MultibodyPlantConfig), else None."""
    if dataclasses.is_dataclass(schema):
        return {f.name: f.type for f in dataclasses.fields(schema)}
    fields = getattr(schema, "__fields__", None)
    if isinstance(fields, tuple) and all(hasattr(f, "name") for f in fields):
        return {f.name: f.type for f in fields}
    return None


_SCALARS = {float: ("a number", lambda v: isinstance(v, (int, float))),
            int: ("an integer", lambda v: isinstance(v, int)),
            bool: ("true or false", lambda v: isinstance(v, bool)),
            str: ("a string", lambda v: isinstance(v, str))}
"""What a scalar field of a system file must hold (the typed loader's own errors do not say
which field)."""


def _unknown_keys(data, schema, prefix: str = "") -> list[str]:
    """Problems with the keys of `data` against the section type `schema`, each naming the
    dotted key: keys that are not fields (with the fields it could have meant), sections given
    as something other than a mapping and scalars of the wrong type."""
    fields = _section_fields(schema)
    if fields is None:
        return []
    problems = []
    for key, value in data.items():
        kind = fields.get(key)
        if key not in fields:
            problems.append(f"unknown key {prefix}{key} (known in {schema.__name__}: "
                            f"{', '.join(fields)})")
        elif _section_fields(kind) is not None:
            if isinstance(value, dict):
                problems += _unknown_keys(value, kind, f"{prefix}{key}.")
            else:
                problems.append(f"{prefix}{key} must be a mapping of {kind.__name__} fields "
                                f"({', '.join(_section_fields(kind))}), got {value!r}")
        elif kind in _SCALARS:
            expected, valid = _SCALARS[kind]
            if not valid(value) or (kind is not bool and isinstance(value, bool)):
                problems.append(f"{prefix}{key} must be {expected}, got {value!r}")
    return problems


def available_systems() -> list[str]:
    """Names of the shipped system YAMLs."""
    return sorted(p.stem for p in data_dir("systems").glob("*.yaml"))


def load_system_config(name_or_path: str | Path) -> SystemConfig:
    """Loads a shipped system by name (`tactile`) or a system YAML file, and validates it."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = data_dir("systems") / f"{name_or_path}.yaml"
        if not path.is_file():
            raise ValueError(f"unknown system {str(name_or_path)!r}: expected one of "
                             f"{available_systems()} or a path to a .yaml file")
    elif not path.is_file():
        raise ValueError(f"system file {str(path)!r} does not exist")
    try:
        data = yaml_load_file(str(path))
    except Exception as error:  # PyYAML's parser errors share no base class with ours
        raise ValueError(f"invalid system file {path}: {error}".replace("\n", " ")) from None
    if not isinstance(data, dict):
        raise ValueError(f"invalid system file {path}: expected a mapping of SystemConfig "
                         f"fields ({', '.join(f.name for f in dataclasses.fields(SystemConfig))})"
                         f", got {'an empty file' if data is None else repr(data)}")
    problems = _unknown_keys(data, SystemConfig)
    if problems:
        raise ValueError(f"invalid system file {path}: {'; '.join(problems)}")
    try:
        config = yaml_load_typed(schema=SystemConfig, filename=str(path),
                                 defaults=SystemConfig())
    except (RuntimeError, ValueError, TypeError) as error:
        raise ValueError(f"invalid system file {path}: {error}") from None
    config.validate()
    return config


def sensing_offset(config: SystemConfig) -> float:
    """Offset (s) of the sensors' periodic sampling: one plant step before each controller
    update, so the controller acts on data one step old instead of one sensor period old.
    (The OmniBase, in turn, applies each new twist one plant step after the controller.)"""
    return max(0.0, config.tactile.period - config.world.plant.time_step)


class ContactDistanceMonitor(LeafSystem):
    """The true contact point's distance to the target, evaluated at the controller's update
    instants from the same inputs, so a trial's verdict and the controller's stop agree.

    Input ports: contact ([type, l], the truth), base_pose (world [x, y, θ]), target (world
    [x, y], m). Output port (state): distance (m; NaN while there is no contact).
    """

    def __init__(self, params: RpsParams):
        super().__init__()
        self._params = params
        self.contact_input_port = self.DeclareVectorInputPort("contact", 2)
        self.base_pose_input_port = self.DeclareVectorInputPort("base_pose", 3)
        self.target_input_port = self.DeclareVectorInputPort("target", 2)
        state = self.DeclareDiscreteState(np.array([np.nan]))
        self.distance_output_port = self.DeclareStateOutputPort("distance", state)
        self.DeclarePeriodicDiscreteUpdateEvent(params.control_period, 0.0, self._update)

    def _update(self, context, discrete_state):
        contact_type, l = self.contact_input_port.Eval(context)
        distance = np.nan
        if contact_type > 0:
            distance = float(np.linalg.norm(contact_point_error(
                self.base_pose_input_port.Eval(context), l, self.target_input_port.Eval(context),
                self._params)))
        discrete_state.set_value(0, [distance])


def aligned_sensors(config: SystemConfig) -> VisualSensorsConfig:
    """`config.sensors` with frame offsets such that each descriptor becomes ready at the skin's
    sampling instants, so a recorded sample pairs a descriptor with the contact it shows. A
    substitute system that does not record carries only the sensor it drives with."""
    sensors = config.sensors
    offset = max(0.0, sensing_offset(config) - sensors.processing_delay)
    sensors = dataclasses.replace(
        sensors, lidar=dataclasses.replace(sensors.lidar, offset=offset),
        rgbd=dataclasses.replace(sensors.rgbd, offset=offset))
    if not config.record_sensors:
        sensors = dataclasses.replace(sensors, lidar_enabled=config.contact_source == "lidar",
                                      rgbd_enabled=config.contact_source == "rgbd")
    return sensors


def _make_cpm(config: SystemConfig):
    """The CPM of `config`, sampling each descriptor half a plant step after it is ready, so
    its estimate is there for the controller's next update."""
    from drake_push.perception.cpm_system import ContactPerceptionModule

    return ContactPerceptionModule.from_directory(
        config.cpm.resolved_model_dir(), descriptor_config=config.sensors.descriptor,
        period=config.rps.control_period,
        offset=sensing_offset(config) + 0.5 * config.world.plant.time_step,
        warmup=config.cpm.warmup)


@dataclass
class PushingSystem:
    """A built pushing Diagram and handles into it."""

    diagram: Diagram
    world: World
    skin: TactileSkin
    controller: ReactivePushingController
    omni_base: OmniBase
    monitor: ContactDistanceMonitor
    config: SystemConfig
    sensors: VisualSensors | None = None
    """The visual sensors, when recorded or driving."""
    cpm: object = None
    """The ContactPerceptionModule feeding the RPS, for the "lidar" and "rgbd" sources."""


def build_system(config: SystemConfig, target, meshcat=None) -> PushingSystem:
    """Builds the Diagram of `config` pushing towards the world point `target` [x, y] (m).

    With `meshcat`, a MeshcatVisualizer is added (for live viewing or a recorded replay).
    """
    given = target
    try:
        target = np.asarray(target, dtype=float)
    except (TypeError, ValueError):
        target = np.zeros(0)
    if target.shape != (2,) or not np.all(np.isfinite(target)):
        raise ValueError(f"target must be two finite numbers [x, y] in metres, got "
                         f"{given!r}")
    config.validate()
    builder = DiagramBuilder()
    world = add_world(builder, config.world)
    plant = world.plant

    base_pose = builder.AddNamedSystem(
        "base_pose", MatrixGain(np.hstack([np.eye(3), np.zeros((3, 3))])))
    builder.Connect(plant.get_state_output_port(world.base), base_pose.get_input_port())

    skin = builder.AddNamedSystem(
        "tactile_skin", TactileSkin(world.bumper_geometries, world.object_geometries,
                                    config.tactile, offset=sensing_offset(config)))
    builder.Connect(plant.get_contact_results_output_port(), skin.contact_results_input_port)
    builder.Connect(base_pose.get_output_port(), skin.base_pose_input_port)

    controller = builder.AddNamedSystem("rps", ReactivePushingController(config.rps))
    target_source = builder.AddNamedSystem("target", ConstantVectorSource(target))
    builder.Connect(target_source.get_output_port(), controller.target_input)
    builder.Connect(base_pose.get_output_port(), controller.base_pose_input)

    sensors = cpm = None
    if config.record_sensors or config.contact_source != "tactile":
        sensors = add_visual_sensors(builder, world, aligned_sensors(config))
    if config.contact_source == "tactile":
        builder.Connect(skin.contact_output_port, controller.contact_input)
    else:
        cpm = builder.AddNamedSystem("cpm", _make_cpm(config))
        builder.Connect(getattr(sensors, f"{config.contact_source}_descriptor"),
                        cpm.descriptor_input)
        builder.Connect(cpm.contact_output, controller.contact_input)

    omni_base = builder.AddNamedSystem(
        "omni_base", OmniBase(config.omni_base, period=config.rps.control_period,
                              offset=config.world.plant.time_step))
    builder.Connect(controller.twist_output, omni_base.twist_input_port)
    builder.Connect(base_pose.get_output_port(), omni_base.base_pose_input_port)
    builder.Connect(omni_base.desired_state_output_port,
                    plant.get_desired_state_input_port(world.base))

    monitor = builder.AddNamedSystem("contact_distance", ContactDistanceMonitor(config.rps))
    builder.Connect(skin.contact_output_port, monitor.contact_input_port)
    builder.Connect(base_pose.get_output_port(), monitor.base_pose_input_port)
    builder.Connect(target_source.get_output_port(), monitor.target_input_port)

    if meshcat is not None:
        from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams

        MeshcatVisualizer.AddToBuilder(builder, world.scene_graph, meshcat,
                                       MeshcatVisualizerParams(publish_period=0.1))
    diagram = builder.Build()
    diagram.set_name(f"drake_push_{config.contact_source}")
    return PushingSystem(diagram=diagram, world=world, skin=skin, controller=controller,
                         omni_base=omni_base, monitor=monitor, config=config, sensors=sensors,
                         cpm=cpm)
