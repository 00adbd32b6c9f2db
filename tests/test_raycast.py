"""Tests of drake_push.sensing.raycast and of the LiDAR's `backend: raycast`.

References: distances worked out by hand, the box primitive for the same box given as a convex
mesh, every ray cast without the bounding-sphere skip, and the depth renders (an independent
implementation) for the convex prisms and unions of boxes of the object family.
"""

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import (
    Box,
    Convex,
    GeometryInstance,
    Mesh,
    PerceptionProperties,
    RenderLabel,
    Sphere,
)
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_push.cli import main
from drake_push.sensing.descriptor import proximity_descriptor
from drake_push.sensing.lidar import LidarConfig, add_lidar
from drake_push.sensing.raycast import (
    Primitive,
    _cast_one,
    primitive_of_shape,
    raycast,
    scene_primitives,
)
from drake_push.sensing.rendering import RENDERER_NAME, points_in_boxes, robot_boxes
from drake_push.sensing.visual import VisualSensorsConfig, add_visual_sensors
from drake_push.sim.family_io import generate_family
from drake_push.sim.world import ObjectPlacement, WorldConfig, add_world

CUBE_FACES = [(1, 3, 2), (1, 4, 3), (5, 6, 7), (5, 7, 8), (1, 2, 6), (1, 6, 5),
              (2, 3, 7), (2, 7, 6), (3, 4, 8), (3, 8, 7), (4, 1, 5), (4, 5, 8)]


def cube_obj(center, half) -> str:
    """OBJ lines of an axis-aligned box (outward-facing triangles)."""
    c, h = np.asarray(center, float), np.asarray(half, float)
    corners = [(-1, -1, -1), (1, -1, -1), (1, 1, -1), (-1, 1, -1),
               (-1, -1, 1), (1, -1, 1), (1, 1, 1), (-1, 1, 1)]
    return "\n".join("v " + " ".join(f"{v:.9g}" for v in c + h * np.array(s))
                     for s in corners)


def write_obj(path, boxes) -> str:
    lines = []
    for k, (center, half) in enumerate(boxes):
        lines.append(cube_obj(center, half))
        lines += [f"f {a + 8 * k} {b + 8 * k} {c + 8 * k}" for a, b, c in CUBE_FACES]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def random_rays(n, seed=0, origin=(0.0, 0.0, 1.5)):
    rng = np.random.default_rng(seed)
    dirs = rng.normal(size=(n, 3))
    dirs[:, 2] = -np.abs(dirs[:, 2]) - 0.3
    return np.asarray(origin, float), dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


def test_axis_parallel_rays_by_hand():
    """Rays with exactly zero components (either sign) meet a box face at the distance worked
    out by hand, and miss it when they pass beside it."""
    box = Primitive("box", RigidTransform([1.0, 0.0, 0.0]).GetAsMatrix4(),
                    np.array([0.1, 0.2, 0.3]), 1)
    dirs = np.array([[1.0, 0.0, 0.0], [1.0, -0.0, -0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    t, hit = raycast(np.zeros(3), dirs, [box])
    np.testing.assert_allclose(t, [0.9, 0.9, np.inf, np.inf])
    np.testing.assert_array_equal(hit, [0, 0, -1, -1])
    # From above, straight down onto the top face of the box (z = 0.3), and beside it.
    t, _ = raycast(np.array([1.05, 0.15, 2.0]), np.array([[0.0, 0.0, -1.0]]), [box])
    assert t[0] == pytest.approx(1.7)
    t, _ = raycast(np.array([1.25, 0.0, 2.0]), np.array([[0.0, 0.0, -1.0]]), [box])
    assert t[0] == np.inf


def test_cylinder_and_floor_by_hand():
    cylinder = Primitive("cylinder", RigidTransform([2.0, 0.0, 0.5]).GetAsMatrix4(),
                         np.array([0.25, 0.25, 0.5]), 1)
    floor = Primitive("halfspace", np.eye(4), np.zeros(3), 0)
    origin = np.array([0.0, 0.0, 0.5])
    dirs = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    t, hit = raycast(origin, dirs, [floor, cylinder])
    np.testing.assert_allclose(t, [1.75, 0.5, np.inf])
    np.testing.assert_array_equal(hit, [1, 0, -1])


@pytest.mark.parametrize("rpy, centre", [((0, 0, 0), (0, 0, 0)), ((0.3, -0.2, 0.9), (0, 0, 0)),
                                         ((0.3, -0.2, 0.9), (0.5, -0.4, 0.3))])
def test_a_convex_mesh_box_casts_like_the_box(tmp_path, rpy, centre):
    """The hull planes of a box mesh give the box primitive's distances on every ray, also for
    a mesh whose vertices lie off its frame's origin (the rays skipped outside its bounding
    sphere must not include any that hit it)."""
    half = np.array([0.3, 0.2, 0.4])
    path = write_obj(tmp_path / "box.obj", [(np.asarray(centre, float), half)])
    X = RigidTransform(RollPitchYaw(*rpy), [0.5, -0.2, 0.6])
    convex = primitive_of_shape(Convex(path), X)
    assert convex.kind == "convex" and len(convex.planes) >= 6
    np.testing.assert_allclose(np.linalg.norm(convex.planes[:, :3], axis=1), 1.0)
    box = Primitive("box", X.multiply(RigidTransform(centre)).GetAsMatrix4(), half, 0)
    origin, dirs = random_rays(4000, seed=1)
    t_convex, _ = raycast(origin, dirs, [convex])
    t_box, _ = raycast(origin, dirs, [box])
    assert np.isfinite(t_box).sum() > 150
    np.testing.assert_array_equal(np.isfinite(t_convex), np.isfinite(t_box))
    np.testing.assert_allclose(t_convex[np.isfinite(t_box)], t_box[np.isfinite(t_box)],
                               atol=1e-9)
    mesh = primitive_of_shape(Mesh(path), X)  # a convex Mesh is cast by its hull as well
    np.testing.assert_allclose(mesh.planes, convex.planes)


def test_bounding_sphere_skip_keeps_every_hit():
    """`raycast` skips the rays outside each primitive's bounding sphere; casting every ray
    against every primitive gives the same distances."""
    rng = np.random.default_rng(4)
    prims = [Primitive("halfspace", np.eye(4), np.zeros(3), 0)]
    for k in range(6):
        X = RigidTransform(RollPitchYaw(*rng.uniform(-1, 1, 3)),
                           [*rng.uniform(-1, 1, 2), rng.uniform(0.2, 0.8)]).GetAsMatrix4()
        prims.append(Primitive("box" if k % 2 else "cylinder", X, rng.uniform(0.05, 0.3, 3), k))
    origin, dirs = random_rays(5000, seed=2)
    t, hit = raycast(origin, dirs, prims)
    every = np.stack([np.nan_to_num(_cast_one(p, origin, dirs), nan=np.inf) for p in prims])
    np.testing.assert_array_equal(t, every.min(axis=0))
    hits = np.isfinite(t)
    np.testing.assert_array_equal(hit[hits], every.argmin(axis=0)[hits])
    assert (hit > 0).sum() > 500


def test_a_non_convex_mesh_and_other_shapes_are_refused(tmp_path):
    path = write_obj(tmp_path / "two_boxes.obj", [((0, 0, 0), (0.1, 0.1, 0.1)),
                                                  ((0.5, 0, 0), (0.1, 0.1, 0.1))])
    with pytest.raises(ValueError, match=r"'two_boxes'.*not convex.*lidar\.backend 'render'"):
        primitive_of_shape(Mesh(path), RigidTransform(), name="two_boxes")
    with pytest.raises(ValueError, match="'ball'.*cannot cast a Sphere"):
        primitive_of_shape(Sphere(0.1), RigidTransform(), name="ball")


def build(obj, backend, placement, **overrides):
    builder = DiagramBuilder()
    world = add_world(builder, WorldConfig(object=obj, placement=placement))
    overrides.setdefault("range_noise", 0.0)
    lidar = add_lidar(builder, world, LidarConfig(backend=backend, **overrides))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    query = lidar.get_query_object_input_port().Eval(lidar.GetMyContextFromRoot(context))
    return diagram, context, world, lidar, query


@pytest.mark.parametrize("obj, placement", [
    ("box", ObjectPlacement(gap=0.10, yaw_deg=30.0)),
    ("cylinder", ObjectPlacement(gap=0.05, lateral=0.05)),
])
def test_raycast_backend_returns_the_analytic_cloud(obj, placement):
    """Noise-free, the backend gives the scene's closed-form returns, self-filtered, with no
    renderer in the SceneGraph."""
    _, _, world, lidar, query = build(obj, "raycast", placement)
    assert not world.scene_graph.HasRenderer(RENDERER_NAME)
    points = lidar.scan(query)
    lookup = lidar.lookup
    t, _ = raycast(lookup.origin, lookup.beam_dir, scene_primitives(world))
    ok = np.isfinite(t) & (t >= 0.3) & (t <= 35.0)
    expected = lookup.origin + t[ok, None] * lookup.beam_dir[ok]
    expected = expected[~points_in_boxes(expected, robot_boxes(world, 0.005))]
    assert len(points) == len(expected) > 1000
    np.testing.assert_allclose(points, expected, atol=1e-9)


@pytest.fixture(scope="module")
def family_objects(tmp_path_factory):
    out = tmp_path_factory.mktemp("family")
    generate_family(6, 3, out)
    return {path.stem.split("_", 2)[2]: str(path) for path in sorted(out.glob("**/*.sdf"))}


@pytest.mark.parametrize("shape", ["hexagonal_prism", "triangular_prism", "l_shape", "box"])
def test_raycast_backend_agrees_with_the_renders_on_the_family(family_objects, shape):
    """On the family's convex prisms (Mesh visuals) and unions of boxes the descriptor of the
    cast returns stays within 6 mm of the rendered one; the returns agree in number."""
    placement = ObjectPlacement(gap=0.05, yaw_deg=20.0)
    cast = build(family_objects[shape], "raycast", placement)
    rendered = build(family_objects[shape], "render", placement)
    a, b = cast[3].scan(cast[4]), rendered[3].scan(rendered[4])
    assert abs(len(a) - len(b)) <= 5
    da, db = proximity_descriptor(a), proximity_descriptor(b)
    assert (db < 0.30).sum() >= 4  # the object is in the ROI
    np.testing.assert_allclose(da, db, atol=0.006)


def test_raycast_backend_in_a_simulation_draws_the_seeded_noise():
    """In a Simulator the frame at t = 0.2 s is `scan` with frame 2's generator, and its noise
    along the beams has the configured σ: mean |noise| = σ·sqrt(2/π) = 7.98 mm for 1 cm."""
    diagram, context, _, lidar, _ = build("box", "raycast", ObjectPlacement(gap=0.1),
                                          range_noise=0.01, seed=3)
    Simulator(diagram, context).AdvanceTo(0.25)
    lidar_context = lidar.GetMyContextFromRoot(context)
    cloud = np.asarray(lidar.get_point_cloud_output_port().Eval(lidar_context).xyzs()).T
    query = lidar.get_query_object_input_port().Eval(lidar_context)
    noisy, clean = lidar.scan(query, lidar.frame_generator(2)), lidar.scan(query)
    # (the scene settles by less than 10 µm from the frame's 0.2 s to 0.25 s)
    np.testing.assert_allclose(cloud, noisy, atol=1e-5)
    assert len(noisy) == len(clean) > 1000
    assert 0.0075 < np.linalg.norm(noisy - clean, axis=1).mean() < 0.0085


def test_visual_sensors_add_a_renderer_only_when_a_sensor_renders():
    for rgbd_enabled, renders in ((False, False), (True, True)):
        builder = DiagramBuilder()
        world = add_world(builder, WorldConfig())
        sensors = add_visual_sensors(builder, world, VisualSensorsConfig(
            rgbd_enabled=rgbd_enabled, lidar=LidarConfig(backend="raycast")))
        assert world.scene_graph.HasRenderer(RENDERER_NAME) == renders
        assert (sensors.renderer_name is not None) == renders


def test_run_with_the_raycast_backend_pushes_the_cylinder_as_the_renders_do():
    """`drake-push run --override sensors.lidar.backend=raycast`: the LiDAR CPM pushes the
    cylinder towards (1.0, 0.3) for 45 s as in the recorded render run
    (tests/data/behaviour_summaries.json): the same end, the closest approach within 5 mm of
    it, l̂ within 5 mm RMS of the skin's label."""
    recorded = json.loads((Path(__file__).parent / "data" / "behaviour_summaries.json")
                          .read_text())["lidar-cylinder"]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(["run", "--system", "lidar", "--object", "cylinder", "--friction", "mu1",
                     "--target", "1.0", "0.3", "--max-time", "45", "--json",
                     "--override", "sensors.lidar.backend=raycast"])
    assert code == 0
    summary = json.loads(out.getvalue().strip().splitlines()[-1])
    assert summary["end_reason"] == recorded["end_reason"] == "timeout"
    assert summary["min_distance"] == pytest.approx(recorded["min_distance"], abs=0.005)
    assert summary["l_rmse"] < 0.005


def test_the_caster_refuses_geometry_it_would_not_see():
    """An extra perception geometry (a crate beside the object) would be rendered but not
    cast: add_lidar with backend raycast is a ValueError naming it."""
    builder = DiagramBuilder()
    world = add_world(builder, WorldConfig())
    scene_graph = world.scene_graph
    source = scene_graph.RegisterSource("extra")
    crate = scene_graph.RegisterAnchoredGeometry(
        source, GeometryInstance(RigidTransform([1.0, 0.5, 0.2]), Box(0.2, 0.2, 0.4), "crate"))
    properties = PerceptionProperties()
    properties.AddProperty("label", "id", RenderLabel(100))
    scene_graph.AssignRole(source, crate, properties)
    with pytest.raises(ValueError, match="geometry 'crate' also has the perception role"):
        add_lidar(builder, world, LidarConfig(backend="raycast"))
