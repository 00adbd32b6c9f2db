"""What a pushing system is: `SystemConfig` and its sections, and the one loader of system data
into it: `layer` checks a mapping's keys (`check_keys`: unknown keys name the key and the known
ones, wrong types the key) and layers it over a typed default with
`pydrake.common.yaml.yaml_load_typed(data=..., defaults=...)`. A system file (`systems/*.yaml`,
holding only what differs from the defaults) is layered over `SystemConfig()`; `--override
PATH=VALUE` pairs become one such mapping layered over a loaded system
(`drake_push.station.overrides`)."""

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from pydrake.common.yaml import yaml_dump, yaml_load_file, yaml_load_typed
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from drake_push.control.rps import RpsParams
from drake_push.perception.geometric import GeometricEstimatorConfig
from drake_push.perception.window import WARMUPS
from drake_push.resources import data_dir
from drake_push.sensing.tactile import TactileSkinConfig
from drake_push.sensing.visual import VisualSensorsConfig
from drake_push.sim.omni_base import OmniBaseConfig
from drake_push.sim.world import WorldConfig
from drake_push.validation import check, check_bool, check_choice, check_finite, check_positive

CONTACT_SOURCES = ("tactile", "lidar", "rgbd")
"""What feeds the RPS `contact` input: the tactile skin, or the CPM on the LiDAR's or the RGB-D
camera's descriptor (the skin is then still simulated, as the logged truth)."""


ESTIMATORS = ("learned", "geometric", "cross_checked")
"""The contact estimators a substitute system can drive with (`CpmConfig.estimator`)."""


@dataclass
class CpmConfig:
    """The Contact Perception Module of a substitute system."""

    model_dir: str = ""
    """Folder of a trained CPM (`drake-push train`), or the name of a model shipped in
    drake-push's models/ (e.g. "cpm_dagger"); empty selects the default shipped model, "cpm"."""
    warmup: str = "none"
    """Output before 20 descriptors exist: one of `WARMUPS` (see the CPM system)."""
    estimator: str = "learned"
    """What turns the descriptor into the contact: "learned" (the CPM of `model_dir`),
    "geometric" (`drake_push.perception.geometric`, no model: the columns at the bumper face
    read with the 5 cm rule) or "cross_checked" (both; the CPM's estimate where it lies within
    `max_disagreement` of the geometric one, else the geometric one:
    `drake_push.perception.cross_check`)."""
    geometric: GeometricEstimatorConfig = field(default_factory=GeometricEstimatorConfig)
    """The geometric estimator's parameters (used with estimator: geometric or cross_checked)."""
    max_disagreement: float = 0.05
    """With estimator: cross_checked, the largest |l_CPM − l_geometric| (m) at which the CPM's
    estimate is used."""

    def validate(self) -> None:
        check_choice("cpm.warmup", self.warmup, WARMUPS)
        check_choice("cpm.estimator", self.estimator, ESTIMATORS)
        if self.estimator != "learned":
            self.geometric.validate()
        if self.estimator == "cross_checked":
            check_positive("cpm.max_disagreement", self.max_disagreement)

    @property
    def uses_model(self) -> bool:
        """Whether the estimator runs the CPM of `model_dir` (all but "geometric")."""
        return self.estimator != "geometric"

    def resolved_model_dir(self) -> Path:
        """The model folder to load, checked to exist: `model_dir` as a path, else a shipped
        model of that name."""
        path = Path(self.model_dir).expanduser() if self.model_dir else data_dir("models") / "cpm"
        shipped = data_dir("models") / self.model_dir
        is_name = bool(self.model_dir) and Path(self.model_dir).name == self.model_dir
        if is_name and not (path / "model.json").is_file() and (shipped / "model.json").is_file():
            path = shipped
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
            check_positive(f"trial.{name}", getattr(self, name))


def validate_simulator(config: SimulatorConfig) -> None:
    """The simulator settings a trial can run with (it starts at 0 s)."""
    check_choice("simulator.integration_scheme", config.integration_scheme,
                 GetIntegrationSchemes())
    for name in ("max_step_size", "accuracy"):
        check_positive(f"simulator.{name}", getattr(config, name))
    check_finite("simulator.target_realtime_rate", config.target_realtime_rate)
    check(config.target_realtime_rate >= 0, f"simulator.target_realtime_rate must be >= 0, "
          f"got {config.target_realtime_rate}")
    check(config.start_time == 0, f"simulator.start_time must be 0 (a trial starts at 0 s), got "
          f"{config.start_time!r}")
    check_bool("simulator.use_error_control", config.use_error_control)
    check_bool("simulator.publish_every_time_step", config.publish_every_time_step)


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
    data-collection set-up): the trial series gain `lidar_descriptor`, `rgbd_descriptor`,
    `lidar_end_x` and `rgbd_end_x`."""
    record_clouds: bool = False
    """With `record_sensors`, also keep the raw LiDAR clouds in the series."""
    sensors: VisualSensorsConfig = field(default_factory=VisualSensorsConfig)
    """The visual sensors. Their frame offsets are set by the system so that each descriptor is
    ready when the skin samples (see `sensing_offset`)."""
    cpm: CpmConfig = field(default_factory=CpmConfig)
    """The CPM, used when `contact_source` is "lidar" or "rgbd"."""
    simulator: SimulatorConfig = field(default_factory=SimulatorConfig)
    """Drake's simulator settings, applied with `ApplySimulatorConfig` (the plant is discrete, so
    the integrator only steps between events; the trial needs start_time 0)."""

    def validate(self) -> None:
        check_choice("contact_source", self.contact_source, CONTACT_SOURCES)
        self.world.validate()
        self.omni_base.validate()
        self.tactile.validate()
        self.rps.validate()
        self.trial.validate()
        for name in ("record_sensors", "record_clouds"):
            check_bool(name, getattr(self, name))
        validate_simulator(self.simulator)
        if self.record_sensors or self.contact_source != "tactile":
            self.sensors.validate()
        if self.contact_source != "tactile":
            self.cpm.validate()


def schema_fields(schema) -> dict | None:
    """{field name: type} of a config section type (a dataclass or a pydrake config struct
    such as MultibodyPlantConfig or SimulatorConfig), else None."""
    if dataclasses.is_dataclass(schema):
        return {f.name: f.type for f in dataclasses.fields(schema)}
    fields = getattr(schema, "__fields__", None)
    if isinstance(fields, tuple) and all(hasattr(f, "name") for f in fields):
        return {f.name: f.type for f in fields}
    return None


_SCALARS = {float: ("a number", lambda v: isinstance(v, (int, float))),
            int: ("an integer", lambda v: isinstance(v, int)),
            bool: ("true or false", lambda v: isinstance(v, bool)),
            str: ("a string", lambda v: isinstance(v, str)),
            list: ("a list", lambda v: isinstance(v, (list, tuple)))}
"""What a leaf field must hold (the typed loader's own errors do not say which field)."""


class KeyProblem(NamedTuple):
    """One problem `check_keys` found, for its caller to phrase."""

    key: str
    """The dotted key, e.g. "trial.max_tme"."""
    kind: str
    """"unknown" (no such field), "section" (a section given something other than a mapping) or
    "type" (a leaf given a value of the wrong type, a mapping included)."""
    schema: str
    """The section type that has no such field ("unknown") or that is expected ("section")."""
    expected: str
    """The known field names ("unknown", "section") or what the leaf must hold ("type")."""
    value: object


def _leaf_check(kind):
    """(expected, check, convert) of a leaf field type: a scalar, a list or an Optional."""
    args = typing.get_args(kind)
    if typing.get_origin(kind) in (typing.Union, types.UnionType) and type(None) in args:
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1 and _leaf_check(inner[0]) is not None:
            expected, valid, convert = _leaf_check(inner[0])
            return (f"{expected} or null", lambda v: v is None or valid(v),
                    lambda v: None if v is None else convert(v))
        return None
    kind = typing.get_origin(kind) or kind
    if kind not in _SCALARS:
        return None
    expected, valid = _SCALARS[kind]
    convert = {float: float, list: list}.get(kind, lambda v: v)
    return (expected, lambda v: valid(v) and (kind is bool or not isinstance(v, bool)), convert)


def check_keys(data: dict, schema=None, prefix: str = "") -> tuple[dict, list[KeyProblem]]:
    """The one key checker of system data (a system file's mapping, or overrides as one):
    `data` against the section type `schema` (default SystemConfig). Returns the data with each
    leaf converted to its field's type (an integer in a float field becomes a float, a tuple a
    list) and the problems found, each naming its dotted key."""
    schema = SystemConfig if schema is None else schema
    fields = schema_fields(schema)
    normal, problems = {}, []
    for key, value in data.items():
        dotted = f"{prefix}{key}"
        if key not in fields:
            problems.append(KeyProblem(dotted, "unknown", schema.__name__, ", ".join(fields),
                                       value))
            continue
        kind = fields[key]
        if schema_fields(kind) is not None:
            if isinstance(value, dict):
                normal[key], more = check_keys(value, kind, f"{dotted}.")
                problems += more
            else:
                problems.append(KeyProblem(dotted, "section", kind.__name__,
                                           ", ".join(schema_fields(kind)), value))
            continue
        leaf = _leaf_check(kind)
        if leaf is None:
            normal[key] = value
        elif leaf[1](value):
            normal[key] = leaf[2](value)
        else:
            problems.append(KeyProblem(dotted, "type", "", leaf[0], value))
    return normal, problems


def describe(problem: KeyProblem) -> str:
    """How a system file states `problem`."""
    if problem.kind == "unknown":
        return f"unknown key {problem.key} (known in {problem.schema}: {problem.expected})"
    if problem.kind == "section":
        return (f"{problem.key} must be a mapping of {problem.schema} fields "
                f"({problem.expected}), got {problem.value!r}")
    return f"{problem.key} must be {problem.expected}, got {problem.value!r}"


def layer(config: SystemConfig, data: dict, where: str) -> SystemConfig:
    """A copy of `config` with the mapping `data` (system-file keys) layered over it by
    `yaml_load_typed(data=..., defaults=config)`; `where` names the source in errors."""
    data, problems = check_keys(data)
    if problems:
        raise ValueError(f"{where}: {'; '.join(describe(p) for p in problems)}")
    try:
        return yaml_load_typed(schema=SystemConfig, data=yaml_dump(data), defaults=config)
    except (RuntimeError, ValueError, TypeError) as error:
        raise ValueError(f"{where}: {error}") from None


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
    config = layer(SystemConfig(), data, f"invalid system file {path}")
    config.validate()
    return config
