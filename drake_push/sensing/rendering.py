"""Headless rendering for the visual sensors: a RenderEngineVtk in the world's SceneGraph, a
rendered floor, render labels, and the robot's own volume for self-filtering.

The plant's parser already gives every visual geometry the perception role with the render label
RenderLabel(body index) (MultibodyPlant.RegisterVisualGeometry); `add_renderer` checks that the
pushed object and the robot have such geometry, and adds what the plant lacks: the floor
is a collision-only half space in `drake_push.sim.world`, so a perception-only floor is added
here (label = the world body's index, 0). RenderEngineVtk uses EGL on Linux, so no display is
needed. `drake_push.sensing.raycast` casts rays through the same scene in closed form: the
reference the rendered sensors are tested against, and the LiDAR's `backend: raycast`.

Frames: base frame R (`base_link`), floor at z = -TOP_PLATE_HEIGHT in R, z = 0 in the world.

Mesa's llvmpipe (the CPU renderer behind EGL on machines without a GPU) rasterises in a pool of
worker threads by default. The sensors' images are small (0.04-0.1 Mpx), so waking the workers
on another core costs more than it saves, and a campaign already runs one process per core:
importing this module sets LP_NUM_THREADS=0 (render in the calling thread) unless it is already
set. Measured on 2 cores: `tactile_record` 7.9x real time instead of 7.4x (mean of 3 runs each).
"""

import os
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    GeometryInstance,
    HalfSpace,
    MakeRenderEngineVtk,
    PerceptionProperties,
    RenderEngineVtkParams,
    RenderLabel,
    Rgba,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform

from drake_push.sim.world import World, shape_half_extents

# Before any renderer exists: Mesa reads it when it creates its first llvmpipe screen.
os.environ.setdefault("LP_NUM_THREADS", "0")

RENDERER_NAME = "drake_push_vtk"
"""Name of the RenderEngineVtk that all drake-push cameras use."""
RENDER_PIXEL_OFFSET = 0.5
"""RenderEngineVtk (Drake 1.51.1) draws pixel (i, j) along the ray through the image point
(i + 0.5, j + 0.5) of its CameraInfo's intrinsics, half a pixel from the integer pixel centres
that Drake's CameraInfo documents (measured; tests/test_lidar.py checks it). Use
`pixel_intrinsics` for the K that maps pixel indices to rays."""
FLOOR_SOURCE_NAME = "drake_push_rendering"
FLOOR_RGBA = (0.55, 0.55, 0.52, 1.0)

# Drake's reserved labels (RenderLabel.kEmpty etc.) all lie at the top of the int16 range.
_RESERVED_LABEL_MIN = 32764


def add_renderer(world: World, name: str = RENDERER_NAME, add_floor: bool = True) -> str:
    """Adds a headless RenderEngineVtk called `name` to the world's SceneGraph (once) and a
    perception-only floor; returns `name`. Call after `add_world`, before building the Diagram.

    Raises ValueError if the pushed object or the robot has no perception geometry (no visual
    geometry in its model), because then the cameras could not see it.
    """
    scene_graph = world.scene_graph
    if not scene_graph.HasRenderer(name):
        scene_graph.AddRenderer(name, MakeRenderEngineVtk(RenderEngineVtkParams()))
    if add_floor:
        _add_floor(scene_graph)
    if not object_labels(world):
        raise ValueError(f"object model {world.object_path} has no visual geometry with the "
                         "perception role; the cameras cannot see it")
    if next(perception_geometries(world, world.base), None) is None:
        raise ValueError("the robot model has no visual geometry with the perception role")
    return name


def _add_floor(scene_graph: SceneGraph) -> None:
    inspector = scene_graph.model_inspector()
    for source_id in inspector.GetAllSourceIds():
        if inspector.GetName(source_id) == FLOOR_SOURCE_NAME:
            return
    source_id = scene_graph.RegisterSource(FLOOR_SOURCE_NAME)
    geometry_id = scene_graph.RegisterAnchoredGeometry(
        source_id, GeometryInstance(RigidTransform(), HalfSpace(), "floor_visual"))
    props = PerceptionProperties()
    props.AddProperty("phong", "diffuse", Rgba(*FLOOR_RGBA))
    props.AddProperty("label", "id", RenderLabel(0))
    scene_graph.AssignRole(source_id, geometry_id, props)


def perception_geometries(world: World, model_instance):
    """(body, GeometryId) of each perception-role geometry of a model instance's bodies."""
    plant = world.plant
    inspector = world.scene_graph.model_inspector()
    for body_index in plant.GetBodyIndices(model_instance):
        body = plant.get_body(body_index)
        frame_id = plant.GetBodyFrameIdIfExists(body_index)
        if frame_id is None:
            continue
        for geometry_id in inspector.GetGeometries(frame_id, Role.kPerception):
            yield body, geometry_id


def object_labels(world: World) -> tuple[int, ...]:
    """Render-label values (int) of the pushed object's perception geometry, sorted."""
    inspector = world.scene_graph.model_inspector()
    labels = set()
    for _, geometry_id in perception_geometries(world, world.object):
        props = inspector.GetPerceptionProperties(geometry_id)
        label = props.GetPropertyOrDefault("label", "id", RenderLabel.kDontCare)
        value = int(label)
        if value < _RESERVED_LABEL_MIN:
            labels.add(value)
    return tuple(sorted(labels))


def label_mask(label_image, labels) -> np.ndarray:
    """(H, W) bool mask of the pixels of a label image whose label is in `labels`.

    `label_image` is a Drake ImageLabel16I or an (H, W) / (H, W, 1) integer array; `labels` an int
    or a sequence of ints (e.g. `object_labels(world)`).
    """
    data = np.asarray(label_image.data if hasattr(label_image, "data") else label_image)
    if data.ndim == 3 and data.shape[2] == 1:
        data = data[..., 0]
    if data.ndim != 2:
        raise ValueError(f"label image must have shape (H, W), got {data.shape}")
    return np.isin(data, np.atleast_1d(np.asarray(labels, dtype=data.dtype)))


def pixel_intrinsics(info) -> np.ndarray:
    """3 x 3 K of a rendered image in pixel-index coordinates: the ray of pixel (u, v) is
    ((u - cx) / fx, (v - cy) / fy, 1) in the camera frame. `info` is a CameraInfo."""
    return np.array([[info.focal_x(), 0.0, info.center_x() - RENDER_PIXEL_OFFSET],
                     [0.0, info.focal_y(), info.center_y() - RENDER_PIXEL_OFFSET],
                     [0.0, 0.0, 1.0]])


def base_frame_pose(world: World, frame_name: str) -> RigidTransform:
    """X_RF: pose of the robot's frame `frame_name` (welded to `base_link`) in the base frame R."""
    plant = world.plant
    context = plant.CreateDefaultContext()
    base = plant.GetBodyByName("base_link", world.base).body_frame()
    frame = plant.GetFrameByName(frame_name, world.base)
    return plant.CalcRelativeTransform(context, base, frame)


def robot_boxes(world: World, margin: float = 0.0) -> np.ndarray:
    """(K, 2, 3) axis-aligned boxes [lo, hi] in R bounding the robot's perception geometry,
    grown by `margin` (m): the robot's own volume, used to drop self-returns."""
    plant = world.plant
    context = plant.CreateDefaultContext()
    base_frame = plant.GetBodyByName("base_link", world.base).body_frame()
    inspector = world.scene_graph.model_inspector()
    boxes = []
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    for body, geometry_id in perception_geometries(world, world.base):
        X_RB = plant.CalcRelativeTransform(context, base_frame, body.body_frame())
        X_RG = X_RB.multiply(inspector.GetPoseInFrame(geometry_id))
        corners = X_RG.multiply((signs * shape_half_extents(inspector.GetShape(geometry_id))).T).T
        boxes.append([corners.min(axis=0) - margin, corners.max(axis=0) + margin])
    return np.array(boxes, dtype=float).reshape(-1, 2, 3)


def points_in_boxes(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """(N,) bool: which of the (N, 3) points lie inside any of the (K, 2, 3) boxes."""
    x, y, z = np.ascontiguousarray(np.asarray(points, dtype=float).T)
    inside = np.zeros(len(x), dtype=bool)
    boxes = np.asarray(boxes, dtype=float).reshape(-1, 2, 3)
    if not len(boxes):
        return inside
    lo, hi = boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)
    near = np.flatnonzero((x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
                          & (z >= lo[2]) & (z <= hi[2]))
    if near.size:
        p = np.column_stack([x[near], y[near], z[near]])
        hit = np.any(np.all((p[:, None, :] >= boxes[None, :, 0])
                            & (p[:, None, :] <= boxes[None, :, 1]), axis=2), axis=1)
        inside[near] = hit
    return inside


def merge_intervals(t_in: np.ndarray, t_out: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the union of the intervals [t_in[:, k], t_out[:, k]] (absent where t_in is inf;
    every row has at least one) as (P, J) disjoint intervals, J as small as the rows allow
    (unused slots are [inf, -inf], which contain nothing)."""
    order = np.argsort(t_in, axis=1)
    t_in = np.take_along_axis(t_in, order, axis=1)
    t_out = np.take_along_axis(t_out, order, axis=1)
    rows = np.arange(len(t_in))
    lo = np.full(t_in.shape, np.inf)
    hi = np.full(t_in.shape, -np.inf)
    lo[:, 0], hi[:, 0] = t_in[:, 0], t_out[:, 0]
    slot = np.zeros(len(t_in), dtype=int)  # the interval being extended, per row
    for k in range(1, t_in.shape[1]):
        a, b = t_in[:, k], t_out[:, k]
        present = np.isfinite(a)
        joins = present & (a <= hi[rows, slot])
        r, j = rows[joins], slot[joins]
        hi[r, j] = np.maximum(hi[r, j], b[joins])
        starts = present & ~joins
        slot[starts] += 1
        lo[rows[starts], slot[starts]] = a[starts]
        hi[rows[starts], slot[starts]] = b[starts]
    used = int(slot.max()) + 1 if len(slot) else 1
    return lo[:, :used], hi[:, :used]


@dataclass
class RayBoxIntervals:
    """Where fixed rays origin + t · dirs cross fixed boxes: for the rays `index` that meet any
    box at t >= 0, the union of their [t_in, t_out] (t_in clamped at 0) as (P, J) `lo`, `hi`.
    For sensors rigid with the robot, the robot's boxes then filter self-returns by distance
    along the ray alone (`contains`)."""

    index: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def build(cls, origin, dirs: np.ndarray, boxes: np.ndarray,
              dtype=np.float64) -> "RayBoxIntervals":
        origin = np.asarray(origin, dtype=float)
        dirs = np.asarray(dirs, dtype=float).reshape(-1, 3)
        boxes = np.asarray(boxes, dtype=float).reshape(-1, 2, 3)
        t_in = np.full((len(dirs), len(boxes)), np.inf)
        t_out = np.full((len(dirs), len(boxes)), -np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / dirs
            for k, (lo, hi) in enumerate(boxes):
                t1, t2 = (lo - origin) * inv, (hi - origin) * inv
                near = np.where(np.isnan(t1), -np.inf, np.minimum(t1, t2)).max(axis=1)
                far = np.where(np.isnan(t1), np.inf, np.maximum(t1, t2)).min(axis=1)
                hit = far >= np.maximum(near, 0.0)
                t_in[hit, k], t_out[hit, k] = np.maximum(near[hit], 0.0), far[hit]
        index = np.flatnonzero(np.isfinite(t_in).any(axis=1))
        if index.size:
            lo, hi = merge_intervals(t_in[index], t_out[index])
        else:
            lo, hi = np.zeros((0, 1)), np.zeros((0, 1))
        return cls(index, lo.astype(dtype), hi.astype(dtype))

    def contains(self, t: np.ndarray) -> np.ndarray:
        """(P,) bool: for the rays `index`, whether the distances t (P,) lie in a box."""
        t = t[:, None]
        return ((t >= self.lo) & (t <= self.hi)).any(axis=1)
