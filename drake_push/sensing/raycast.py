"""Closed-form ray casting of a drake-push scene: the floor, the robot and the pushed object.

Drake has no ray casting (drake#15260). The scenes of drake-push hold few and simple shapes
(boxes, cylinders, convex prisms, the floor's half space), so rays can be cast against them in
closed form. This serves two purposes:
- the reference that the rendered sensors are tested against (`scene_primitives`, `raycast`:
  the scene at its default state);
- the LiDAR's `backend: raycast` (`SceneCaster`: the same scene at each frame's poses, read
  from the SceneGraph's QueryObject), which needs no depth renders (docs/index.md, "Visual
  sensors and the descriptor").

Shapes: Box, Cylinder, HalfSpace, and Convex or Mesh geometry whose mesh is convex (cast
against its convex hull's planes; a Mesh whose volume is less than its hull's is refused).
Other shapes raise ValueError.

Frames: every ray, origin and pose is in the robot's base frame R (m) unless named otherwise;
`Primitive.X_RG` poses a shape's own frame G in R.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    Box,
    Convex,
    Cylinder,
    HalfSpace,
    Mesh,
    QueryObject,
    ReadObjToTriangleSurfaceMesh,
    RenderLabel,
    Role,
)
from pydrake.math import RigidTransform

from drake_push.sensing.rendering import perception_geometries
from drake_push.sim.world import World, hull_vertices, shape_half_extents

CONVEX_VOLUME_TOLERANCE = 1e-6
"""A Mesh is cast against its convex hull when its volume is within this fraction of the
hull's (it is convex)."""


@dataclass
class Primitive:
    """A shape posed in R for `raycast`: kind "box" (half extents a), "cylinder" (radius
    a[0], half length a[2], axis z), "halfspace" (boundary z = 0, outward normal +z) or
    "convex" (the solid n · x <= c of the rows [n, c] of `planes`, (K, 4) in G; a the half
    extents of a box centred on G's origin that holds it), in the frame X_RG (4 x 4); `label` is
    its render label. Every kind but the half space lies within |a| of G's origin."""

    kind: str
    X_RG: np.ndarray
    a: np.ndarray
    label: int
    planes: np.ndarray | None = None


def hull_planes(hull) -> np.ndarray:
    """(K, 4) rows [n, c], n the outward unit normal of a face of a convex hull (a Drake
    PolygonSurfaceMesh, `shape.GetConvexHull()`) and c = n · (a vertex of the face), in the
    shape's frame (m)."""
    planes = []
    for face in range(hull.num_elements()):
        n = np.asarray(hull.face_normal(face), dtype=float)
        vertex = np.asarray(hull.vertex(hull.element(face).vertex(0)), dtype=float)
        planes.append([*n, float(n @ vertex)])
    return np.array(planes)


def _hull_volume(planes: np.ndarray, hull) -> float:
    """Volume of the convex hull (the divergence theorem over its faces: Σ c · area / 3)."""
    return sum(planes[face, 3] * hull.area(face) for face in range(hull.num_elements())) / 3.0


def _mesh_volume(shape: Mesh) -> float:
    """Volume of a Mesh's closed triangle surface (Σ v0 · (v1 × v2) / 6)."""
    source = shape.source()
    if not source.is_path() or shape.extension() != ".obj":
        raise ValueError(f"ray casting reads a Mesh from an .obj file, got "
                         f"{source.description()!r}")
    mesh = ReadObjToTriangleSurfaceMesh(str(source.path()), shape.scale3())
    v = np.array([mesh.vertex(i) for i in range(mesh.num_vertices())])
    tri = np.array([[e.vertex(k) for k in range(3)] for e in mesh.triangles()])
    return float(np.einsum("ij,ij->i", v[tri[:, 0]], np.cross(v[tri[:, 1]], v[tri[:, 2]])).sum()
                 / 6.0)


def primitive_of_shape(shape, X_RG: RigidTransform, label: int = 0, name: str = "") -> Primitive:
    """The `Primitive` of a Drake shape posed at X_RG; ValueError for a shape that cannot be
    cast (naming `name`, the geometry)."""
    X = X_RG.GetAsMatrix4()
    if isinstance(shape, HalfSpace):
        return Primitive("halfspace", X, np.zeros(3), label)
    if isinstance(shape, Box):
        return Primitive("box", X, shape_half_extents(shape), label)
    if isinstance(shape, Cylinder):
        return Primitive("cylinder", X, shape_half_extents(shape), label)
    if isinstance(shape, (Convex, Mesh)):
        hull = shape.GetConvexHull()
        planes = hull_planes(hull)
        if isinstance(shape, Mesh):
            hull_volume, volume = _hull_volume(planes, hull), _mesh_volume(shape)
            if abs(hull_volume - volume) > CONVEX_VOLUME_TOLERANCE * hull_volume:
                raise ValueError(f"geometry {name!r}: its Mesh is not convex (volume "
                                 f"{volume:.6g} m^3, its convex hull's {hull_volume:.6g} m^3), "
                                 f"which closed-form ray casting cannot cast; use lidar.backend "
                                 f"'render'")
        return Primitive("convex", X, np.abs(hull_vertices(shape)).max(axis=0), label, planes)
    raise ValueError(f"geometry {name!r}: closed-form ray casting cannot cast a "
                     f"{type(shape).__name__} (boxes, cylinders, half spaces and convex meshes "
                     f"only); use lidar.backend 'render'")


def _label(inspector, geometry_id) -> int:
    return int(inspector.GetPerceptionProperties(geometry_id).GetPropertyOrDefault(
        "label", "id", RenderLabel.kDontCare))


def model_primitives(world: World, models) -> list[Primitive]:
    """The perception geometry of the model instances `models` at the world's default state
    (the base at the world origin, the object at its initial pose) as `Primitive`s in R."""
    plant = world.plant
    context = plant.CreateDefaultContext()
    X_WR = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("base_link", world.base))
    X_RW = X_WR.inverse()
    inspector = world.scene_graph.model_inspector()
    primitives = []
    for model in models:
        for body, geometry_id in perception_geometries(world, model):
            X_RG = X_RW.multiply(plant.EvalBodyPoseInWorld(context, body)).multiply(
                inspector.GetPoseInFrame(geometry_id))
            primitives.append(primitive_of_shape(inspector.GetShape(geometry_id), X_RG,
                                                 _label(inspector, geometry_id),
                                                 inspector.GetName(geometry_id)))
    return primitives


def scene_primitives(world: World) -> list[Primitive]:
    """The floor, then the robot's and the pushed object's perception geometry, at the world's
    default state, as `Primitive`s in R (`model_primitives`)."""
    plant = world.plant
    X_WR = plant.EvalBodyPoseInWorld(plant.CreateDefaultContext(),
                                     plant.GetBodyByName("base_link", world.base))
    floor = Primitive("halfspace", X_WR.inverse().GetAsMatrix4(), np.zeros(3), 0)
    return [floor] + model_primitives(world, (world.base, world.object))


def _cast_one(prim: Primitive, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """(N,) distances along the rays to the primitive's surface where they enter it from
    outside at t > 0 (inf elsewhere)."""
    R, p = prim.X_RG[:3, :3], prim.X_RG[:3, 3]
    o = R.T @ (origin - p)
    d = dirs @ R
    with np.errstate(divide="ignore", invalid="ignore"):
        if prim.kind == "halfspace":
            return np.where((o[2] > 0) & (d[:, 2] < 0), -o[2] / d[:, 2], np.inf)
        if prim.kind in ("box", "convex"):
            # Slabs: the ray is inside every face's plane for t in (near, far).
            if prim.kind == "box":
                faces = [(k, sign) for k in range(3) for sign in (-1.0, 1.0)]
            else:
                faces = range(len(prim.planes))
            near = np.full(len(d), -np.inf)
            far = np.full(len(d), np.inf)
            for face in faces:
                if prim.kind == "box":
                    k, sign = face
                    along, gap = sign * d[:, k], prim.a[k] - sign * o[k]
                else:
                    n, c = prim.planes[face, :3], prim.planes[face, 3]
                    along, gap = d @ n, c - n @ o
                t = gap / along
                entering, leaving = along < 0, along > 0
                np.fmax(near, np.where(entering, t, -np.inf), out=near)
                np.fmin(far, np.where(leaving, t, np.inf), out=far)
                if gap < 0:  # outside this face's plane: a ray parallel to it never enters
                    far[~(entering | leaving)] = -np.inf
            return np.where((far >= near) & (near > 0), near, np.inf)
        r, h = prim.a[0], prim.a[2]
        qa = d[:, 0] ** 2 + d[:, 1] ** 2
        qb = 2 * (o[0] * d[:, 0] + o[1] * d[:, 1])
        qc = o[0] ** 2 + o[1] ** 2 - r * r
        disc = qb * qb - 4 * qa * qc
        t_side = (-qb - np.sqrt(np.maximum(disc, 0))) / (2 * qa)
        z_side = o[2] + t_side * d[:, 2]
        t_side = np.where((disc >= 0) & (qa > 0) & (t_side > 0) & (np.abs(z_side) <= h),
                          t_side, np.inf)
        t_caps = np.full(len(d), np.inf)
        for cap in (-h, h):
            tc = (cap - o[2]) / d[:, 2]
            x, y = o[0] + tc * d[:, 0], o[1] + tc * d[:, 1]
            ok = (tc > 0) & (x * x + y * y <= r * r)
            t_caps = np.where(ok, np.minimum(t_caps, tc), t_caps)
        return np.minimum(t_side, t_caps)


def _candidates(prim: Primitive, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray | None:
    """Indices of the rays that pass within the primitive's bounding sphere (None: all rays,
    for a half space)."""
    if prim.kind == "halfspace":
        return None
    radius = float(np.linalg.norm(prim.a))
    w = prim.X_RG[:3, 3] - origin
    along = dirs @ w
    miss = along * along
    np.subtract(w @ w, miss, out=miss)  # squared distance of the centre from each ray's line
    return np.flatnonzero((miss <= radius * radius) & (along >= -radius))


def raycast(origin, dirs: np.ndarray, primitives: list[Primitive]
            ) -> tuple[np.ndarray, np.ndarray]:
    """(t (N,), hit (N,)) of the rays origin + t · dirs (N, 3) in R: the nearest positive
    distance to any primitive (inf if none) and the index of that primitive (-1 if none).
    Unit `dirs` are assumed only by the bounding-sphere test that skips rays which cannot hit a
    primitive."""
    origin = np.asarray(origin, dtype=float)
    dirs = np.asarray(dirs, dtype=float)
    best = np.full(len(dirs), np.inf)
    hit = np.full(len(dirs), -1)
    for index, prim in enumerate(primitives):
        rays = _candidates(prim, origin, dirs)
        if rays is not None and not rays.size:
            continue
        t = _cast_one(prim, origin, dirs if rays is None else dirs[rays])
        t[np.isnan(t)] = np.inf
        closer = np.flatnonzero(t < (best if rays is None else best[rays]))
        target = closer if rays is None else rays[closer]
        best[target], hit[target] = t[closer], index
    return best, hit


class SceneCaster:
    """A world's floor, robot and pushed object, cast along fixed rays of a sensor rigid with
    the robot, at the poses of each frame.

    The robot's geometry is rigid with R (its bodies are welded to `base_link`; checked), so
    its distances along the rays are cast once; the floor (the world's z = 0) and the object's
    geometries are cast at each call, posed from the QueryObject. Perception geometry of any
    other model is a ValueError: it would be rendered but not cast.
    """

    def __init__(self, world: World, origin, dirs: np.ndarray):
        self.origin = np.asarray(origin, dtype=float).copy()
        self.dirs = np.asarray(dirs, dtype=float).reshape(-1, 3).copy()
        plant, inspector = world.plant, world.scene_graph.model_inspector()
        base_link = plant.GetBodyByName("base_link", world.base)
        self.base_frame_id = plant.GetBodyFrameIdOrThrow(base_link.index())
        self._object = []  # (GeometryId, Primitive posed at identity in G)
        for _, geometry_id in perception_geometries(world, world.object):
            self._object.append((geometry_id, primitive_of_shape(
                inspector.GetShape(geometry_id), RigidTransform(),
                _label(inspector, geometry_id), inspector.GetName(geometry_id))))
        if not self._object:
            raise ValueError(f"object model {world.object_path} has no visual geometry with "
                             f"the perception role, so the ray caster could not see it")
        welded = set(plant.GetBodiesWeldedTo(base_link))
        cast = {geometry_id for geometry_id, _ in self._object}
        for body, geometry_id in perception_geometries(world, world.base):
            if body not in welded:
                raise ValueError(f"the ray caster needs a rigid robot: body {body.name()!r} "
                                 f"carries perception geometry but is not welded to base_link")
            cast.add(geometry_id)
        for geometry_id in inspector.GetAllGeometryIds(Role.kPerception):
            floor = isinstance(inspector.GetShape(geometry_id), HalfSpace) and \
                inspector.GetFrameId(geometry_id) == inspector.world_frame_id()
            if geometry_id not in cast and not floor:
                raise ValueError(f"the ray caster sees the floor, the robot and the object "
                                 f"only, but geometry {inspector.GetName(geometry_id)!r} also "
                                 f"has the perception role; use lidar.backend 'render'")
        self.robot_t = raycast(self.origin, self.dirs, model_primitives(world, (world.base,)))[0]
        """(N,) distance along each ray to the robot's own geometry (inf where it misses)."""

    def primitives(self, query_object: QueryObject) -> list[Primitive]:
        """The floor and the object's geometries posed in R at the QueryObject's poses."""
        X_RW = query_object.GetPoseInWorld(self.base_frame_id).inverse()
        prims = [Primitive("halfspace", X_RW.GetAsMatrix4(), np.zeros(3), 0)]
        for geometry_id, prim in self._object:
            X_RG = X_RW.multiply(query_object.GetPoseInWorld(geometry_id))
            prims.append(Primitive(prim.kind, X_RG.GetAsMatrix4(), prim.a, prim.label,
                                   prim.planes))
        return prims

    def ranges(self, query_object: QueryObject) -> np.ndarray:
        """(N,) distance along each ray to the nearest surface of the floor, the robot or the
        object (m; inf where a ray meets none)."""
        t, _ = raycast(self.origin, self.dirs, self.primitives(query_object))
        return np.minimum(t, self.robot_t)
