"""The pushing world: a discrete hydroelastic MultibodyPlant with the floor, the omnidirectional
base with its compliant bumper, and one object placed just ahead of the bumper.

World frame W: floor at z = 0, the base starts at the origin facing +x.
Base frame R (`base_link`): centre of the top plate, 0.50 m above the floor; the bumper face is the
plane x = BUMPER_FACE_X of R.
"""


import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddRigidHydroelasticProperties,
    Box,
    Capsule,
    CollisionFilterDeclaration,
    Convex,
    Cylinder,
    Ellipsoid,
    GeometryId,
    GeometrySet,
    HalfSpace,
    Mesh,
    ProximityProperties,
    RoleAssign,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import ModelInstanceIndex, PdControllerGains
from pydrake.systems.framework import DiagramBuilder

from drake_push.resources import data_dir
from drake_push.sim.objects import (
    check_model_file,
    resolve_object_model,
    rigid_hydroelastic_links,
)
from drake_push.validation import check, check_choice, check_finite

BUMPER_FACE_X = 0.30
"""x of the bumper face in the base frame R (m); also the start of the paper's ROI."""
BUMPER_HALF_WIDTH = 0.30
"""Half the bumper's extent along y of R (m)."""
TOP_PLATE_HEIGHT = 0.50
"""Height of the base frame R above the floor (m)."""
BASE_JOINTS = ("base_x", "base_y", "base_yaw")


class _HalfSpaceDeformableNotice(logging.Filter):
    """Drops Drake's notice that the floor (a rigid HalfSpace) cannot take part in deformable
    contact: the world has no deformable bodies, so it says nothing about these simulations."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "half spaces are not currently supported for deformable" not in record.getMessage()


logging.getLogger("drake").addFilter(_HalfSpaceDeformableNotice())

_CONTACT_APPROXIMATIONS = ("lagged", "similar", "sap", "tamsi")
_CONTACT_MODELS = ("hydroelastic_with_fallback", "hydroelastic")  # the skin needs hydroelastic
_CONTACT_SURFACES = ("polygon", "triangle")


@dataclass
class FrictionPair:
    """The Coulomb friction of the two contacts that matter, as the paper states them."""

    object_ground: float = 0.30
    object_robot: float = 0.35

    def validate(self) -> None:
        for name in ("object_ground", "object_robot"):
            value = getattr(self, name)
            check_finite(f"friction.{name}", value)
            check(0 < value <= 2, f"friction.{name} must be in (0, 2], got {value}")


FRICTION_SETS = {
    "mu1": FrictionPair(object_ground=0.30, object_robot=0.35),
    "mu2": FrictionPair(object_ground=0.20, object_robot=0.50),
}
"""The paper's friction sets S_mu1 and S_mu2."""


def friction_pair(name_or_pair: str | FrictionPair) -> FrictionPair:
    """A FrictionPair from a set name (`mu1`, `mu2`), "OG,OR" numbers, or a FrictionPair."""
    if isinstance(name_or_pair, FrictionPair):
        return name_or_pair
    if name_or_pair in FRICTION_SETS:
        return FRICTION_SETS[name_or_pair]
    try:
        ground, robot = (float(v) for v in str(name_or_pair).split(","))
    except ValueError:
        raise ValueError(
            f"unknown friction set {name_or_pair!r}: expected one of {sorted(FRICTION_SETS)} "
            "or 'OBJECT_GROUND,OBJECT_ROBOT' (e.g. '0.3,0.35')") from None
    pair = FrictionPair(object_ground=ground, object_robot=robot)
    pair.validate()
    return pair


def friction_name(friction: str) -> str:
    """The set name ("mu1", "mu2") of a friction given as a set name or as the set's numbers
    "OG,OR"; any other friction as written (the inverse of `friction_pair` on the sets)."""
    if friction in FRICTION_SETS:
        return friction
    try:
        ground, robot = (float(v) for v in str(friction).split(","))
    except ValueError:
        return str(friction)
    for name, pair in FRICTION_SETS.items():
        if math.isclose(ground, pair.object_ground, abs_tol=1e-9) \
                and math.isclose(robot, pair.object_robot, abs_tol=1e-9):
            return name
    return str(friction)


def combine_friction(mu_a: float, mu_b: float) -> float:
    """Drake's rule for the friction of a contact between two geometries: 2·μa·μb / (μa + μb)."""
    return 2.0 * mu_a * mu_b / (mu_a + mu_b)


def solve_friction(pair: FrictionPair) -> tuple[float, float, float]:
    """Per-geometry (μ_object, μ_ground, μ_bumper) whose combinations are exactly `pair`.

    Inverting the combination rule, μ_other = μ_o·t / (2μ_o − t) for a target t; choosing μ_o as
    the larger target keeps both solutions positive and finite.
    """
    pair.validate()
    mu_object = max(pair.object_ground, pair.object_robot)

    def other(target: float) -> float:
        return mu_object * target / (2.0 * mu_object - target)

    return mu_object, other(pair.object_ground), other(pair.object_robot)


@dataclass
class ObjectPlacement:
    """Initial pose of the object relative to the base (which starts at the world origin)."""

    gap: float = 0.01
    """Distance from the bumper face to the object's nearest point along x (m)."""
    lateral: float = 0.0
    """y of the centre of the object's footprint (m)."""
    yaw_deg: float = 0.0
    """Yaw of the object about z (degrees)."""

    def validate(self) -> None:
        for name in ("gap", "lateral", "yaw_deg"):
            check_finite(f"placement.{name}", getattr(self, name))
        check(0 <= self.gap <= 1.0, f"placement.gap must be in [0, 1] m, got {self.gap}")
        check(abs(self.lateral) <= 1.0,
               f"placement.lateral must be in [-1, 1] m, got {self.lateral}")


BUMPER_COMPLIANCES = ("compliant", "rigid")
"""`WorldConfig.bumper_compliance` values."""


def _default_plant_config() -> MultibodyPlantConfig:
    return MultibodyPlantConfig(
        time_step=0.01,
        discrete_contact_approximation="lagged",
        contact_model="hydroelastic_with_fallback",
    )


@dataclass
class WorldConfig:
    """Everything that defines the physical world of one trial."""

    plant: MultibodyPlantConfig = field(default_factory=_default_plant_config)
    object: str = "box"
    """A catalogue name (see `drake_push.sim.objects.OBJECTS`) or a URDF/SDFormat file path."""
    friction: FrictionPair = field(default_factory=FrictionPair)
    placement: ObjectPlacement = field(default_factory=ObjectPlacement)
    base_damping_linear: float = 2.0e4
    """Velocity gain kd of the in-plant x/y actuators (N·s/m)."""
    base_damping_angular: float = 2.0e3
    """Velocity gain kd of the in-plant yaw actuator (N·m·s/rad)."""
    bumper_compliance: str = "compliant"
    """The bumper's hydroelastic model: 'compliant' (E = 5 MPa, `urdf/omni_base.urdf`) or
    'rigid' (needs a compliant object, whose compliance alone shapes the contact surface: the
    plant 0.65–0.86 times the time; docs/results/README.md, "A rigid bumper")."""

    def validate(self) -> None:
        check_finite("plant.time_step", self.plant.time_step)
        check(0 < self.plant.time_step <= 0.05,
               f"plant.time_step must be in (0, 0.05] s (a discrete plant), got "
               f"{self.plant.time_step}")
        check(self.plant.discrete_contact_approximation in _CONTACT_APPROXIMATIONS,
               f"plant.discrete_contact_approximation must be one of {_CONTACT_APPROXIMATIONS}, "
               f"got {self.plant.discrete_contact_approximation!r}")
        # Drake throws a RuntimeError for these, or aborts the process for the last two.
        check(self.plant.contact_model in _CONTACT_MODELS,
              f"plant.contact_model must be one of {_CONTACT_MODELS} (the tactile skin reads "
              f"hydroelastic contact surfaces), got {self.plant.contact_model!r}")
        check(self.plant.contact_surface_representation in _CONTACT_SURFACES,
              f"plant.contact_surface_representation must be one of {_CONTACT_SURFACES}, got "
              f"{self.plant.contact_surface_representation!r}")
        for name in ("penetration_allowance", "stiction_tolerance"):
            value = getattr(self.plant, name)
            check_finite(f"plant.{name}", value)
            check(value > 0, f"plant.{name} must be > 0, got {value}")
        value = self.plant.sap_near_rigid_threshold
        check_finite("plant.sap_near_rigid_threshold", value)
        check(value >= 0, f"plant.sap_near_rigid_threshold must be >= 0, got {value}")
        self.friction.validate()
        self.placement.validate()
        for name in ("base_damping_linear", "base_damping_angular"):
            value = getattr(self, name)
            check_finite(name, value)
            check(value > 0, f"{name} must be > 0, got {value}")
        check_choice("bumper_compliance", self.bumper_compliance, BUMPER_COMPLIANCES)
        path = resolve_object_model(self.object)
        rigid = rigid_hydroelastic_links(path) if self.bumper_compliance == "rigid" else []
        check(not rigid, f"bumper_compliance 'rigid' needs a compliant object, but {path} "
                         f"declares rigid hydroelastic collision geometry (links {rigid}): two "
                         "rigid geometries have no contact surface for the skin")


@dataclass
class World:
    """Handles into a built world."""

    plant: MultibodyPlant
    scene_graph: SceneGraph
    base: ModelInstanceIndex
    object: ModelInstanceIndex
    object_body_name: str
    bumper_geometries: frozenset[GeometryId]
    object_geometries: frozenset[GeometryId]
    object_mass: float
    friction: FrictionPair
    object_path: Path


def hull_vertices(shape) -> np.ndarray:
    """The vertices (n, 3) of a Mesh's or Convex's convex hull, in the shape's frame (m)."""
    hull = shape.GetConvexHull()
    return np.array([hull.vertex(i) for i in range(hull.num_vertices())])


def shape_half_extents(shape) -> np.ndarray:
    """Half-sizes (x, y, z) of a shape's axis-aligned bounding box in its own frame (m)."""
    if isinstance(shape, Box):
        return 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
    if isinstance(shape, Cylinder):
        return np.array([shape.radius(), shape.radius(), 0.5 * shape.length()])
    if isinstance(shape, Sphere):
        return np.full(3, shape.radius())
    if isinstance(shape, Capsule):
        return np.array([shape.radius(), shape.radius(), shape.radius() + 0.5 * shape.length()])
    if isinstance(shape, Ellipsoid):
        return np.array([shape.a(), shape.b(), shape.c()])
    if isinstance(shape, (Mesh, Convex)):
        vertices = hull_vertices(shape)
        return 0.5 * (np.max(vertices, axis=0) - np.min(vertices, axis=0))
    raise ValueError(f"cannot place an object with geometry of type {type(shape).__name__}")


def _geometry_corners(shape, X_BG: RigidTransform) -> np.ndarray:
    if isinstance(shape, (Mesh, Convex)):
        return X_BG.multiply(hull_vertices(shape).T).T
    half = shape_half_extents(shape)
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    return X_BG.multiply((signs * half).T).T


def _replace_friction(scene_graph: SceneGraph, source_id, geometry_id, mu: float) -> None:
    inspector = scene_graph.model_inspector()
    props = ProximityProperties(inspector.GetProximityProperties(geometry_id))
    friction = CoulombFriction(mu, mu)
    if props.HasProperty("material", "coulomb_friction"):
        props.UpdateProperty("material", "coulomb_friction", friction)
    else:
        props.AddProperty("material", "coulomb_friction", friction)
    scene_graph.AssignRole(source_id, geometry_id, props, RoleAssign.kReplace)


def _make_rigid_hydroelastic(scene_graph: SceneGraph, source_id, geometry_id) -> None:
    """Replaces a geometry's hydroelastic properties by rigid hydroelastic ones, keeping its
    material (friction, dissipation)."""
    props = ProximityProperties(scene_graph.model_inspector().GetProximityProperties(geometry_id))
    for name in list(props.GetPropertiesInGroup("hydroelastic")):
        props.RemoveProperty("hydroelastic", name)
    AddRigidHydroelasticProperties(properties=props)
    scene_graph.AssignRole(source_id, geometry_id, props, RoleAssign.kReplace)


def _ensure_hydroelastic(scene_graph: SceneGraph, source_id, geometry_id) -> None:
    """Give a user object's geometry compliant hydroelastic properties if it has none, so no
    contact falls back to point contact."""
    inspector = scene_graph.model_inspector()
    props = ProximityProperties(inspector.GetProximityProperties(geometry_id))
    if props.HasProperty("hydroelastic", "compliance_type"):
        return
    half = shape_half_extents(inspector.GetShape(geometry_id))
    AddCompliantHydroelasticProperties(
        resolution_hint=float(min(0.05, max(0.01, 0.2 * np.min(half)))),
        hydroelastic_modulus=1e7, properties=props)
    scene_graph.AssignRole(source_id, geometry_id, props, RoleAssign.kReplace)


def add_world(builder: DiagramBuilder, config: WorldConfig) -> World:
    """Adds the plant and scene graph for `config` to `builder` and finalizes the plant."""
    config.validate()
    object_path = resolve_object_model(config.object)
    plant, scene_graph = AddMultibodyPlant(config.plant, builder)
    parser = Parser(plant)
    (base,) = parser.AddModels(str(data_dir("urdf") / "omni_base.urdf"))
    parser.SetAutoRenaming(True)
    check_model_file(object_path)
    try:
        (obj,) = parser.AddModels(str(object_path))
    except ValueError:
        raise ValueError(f"object model {object_path} must define exactly one model") from None
    except (RuntimeError, SystemExit) as error:
        # pydrake turns some failed checks inside the parser (e.g. a shape of zero size that
        # check_model_file does not know) into SystemExit, which would end the process.
        raise ValueError(f"cannot load object model {object_path}: {error}") from None

    mu_object, mu_ground, mu_bumper = solve_friction(config.friction)
    floor_props = ProximityProperties()
    AddRigidHydroelasticProperties(properties=floor_props)
    floor_props.AddProperty("material", "coulomb_friction", CoulombFriction(mu_ground, mu_ground))
    floor_id = plant.RegisterCollisionGeometry(
        plant.world_body(), RigidTransform(), HalfSpace(), "floor", floor_props)

    source_id = plant.get_source_id()
    inspector = scene_graph.model_inspector()
    base_geometries = [g for b in plant.GetBodyIndices(base)
                       for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))]
    bumper_geometries = frozenset(
        plant.GetCollisionGeometriesForBody(plant.GetBodyByName("bumper", base)))
    if config.bumper_compliance == "rigid":
        for geometry_id in bumper_geometries:
            _make_rigid_hydroelastic(scene_graph, source_id, geometry_id)
    for geometry_id in base_geometries:
        _replace_friction(scene_graph, source_id, geometry_id, mu_bumper)

    object_bodies = [plant.get_body(b) for b in plant.GetBodyIndices(obj)]
    object_geometries = [g for body in object_bodies
                         for g in plant.GetCollisionGeometriesForBody(body)]
    if not object_geometries:
        raise ValueError(f"object model {object_path} has no collision geometry to push")
    for geometry_id in object_geometries:
        _ensure_hydroelastic(scene_graph, source_id, geometry_id)
        _replace_friction(scene_graph, source_id, geometry_id, mu_object)
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeBetween(
            GeometrySet(base_geometries), GeometrySet(floor_id)))

    for joint_name, kd in zip(BASE_JOINTS, (config.base_damping_linear,
                                            config.base_damping_linear,
                                            config.base_damping_angular)):
        actuator = plant.GetJointActuatorByName(f"{joint_name}_motor", base)
        actuator.set_controller_gains(PdControllerGains(p=0.0, d=kd))

    plant.Finalize()
    body = plant.GetUniqueFloatingBaseBodyOrThrow(obj)
    mass = sum(b.default_mass() for b in object_bodies)
    check(mass > 0, f"object model {object_path} must have a positive mass, got {mass}")
    plant.SetDefaultFloatingBaseBodyPose(body, _initial_object_pose(plant, inspector, object_bodies,
                                                            config.placement))
    return World(plant=plant, scene_graph=scene_graph, base=base, object=obj,
                 object_body_name=body.name(), bumper_geometries=bumper_geometries,
                 object_geometries=frozenset(object_geometries), object_mass=mass,
                 friction=config.friction, object_path=object_path)


def _initial_object_pose(plant, inspector, bodies, placement: ObjectPlacement) -> RigidTransform:
    """World pose of the object body that puts the object's collision geometry resting on the
    floor, `placement.gap` ahead of the bumper face, its footprint centred at `placement.lateral`."""
    R_WB = RotationMatrix.MakeZRotation(math.radians(placement.yaw_deg))
    corners = []
    for body in bodies:
        for geometry_id in plant.GetCollisionGeometriesForBody(body):
            X_BG = inspector.GetPoseInFrame(geometry_id)
            corners.append(_geometry_corners(inspector.GetShape(geometry_id), X_BG))
    p_BC = np.vstack(corners)
    p_WC = (R_WB.matrix() @ p_BC.T).T
    lo, hi = p_WC.min(axis=0), p_WC.max(axis=0)
    x0 = BUMPER_FACE_X + placement.gap - lo[0]
    y0 = placement.lateral - 0.5 * (lo[1] + hi[1])
    return RigidTransform(R_WB, [x0, y0, -lo[2]])
