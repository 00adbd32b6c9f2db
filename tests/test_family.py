"""The procedural object family: inertia functions (hand values and Drake), seeded sampling,
validated config, the SDFormat files as Drake loads them, rejection and resampling."""

import json
import math
from collections import Counter

import numpy as np
import pytest
from pydrake.geometry import (
    AddRigidHydroelasticProperties,
    Convex,
    HalfSpace,
    Mesh,
    ProximityProperties,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import CalcSpatialInertia, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from drake_push.resources import data_dir
from drake_push.sim import family_io
from drake_push.sim.family import (
    BUMPER_BOTTOM,
    BUMPER_TOP,
    CLASSES,
    LEADING_HALF_WIDTH,
    FamilyConfig,
    ObjectSpec,
    Part,
    SampleRejected,
    leading_span,
    sample_spec,
    tip_margin,
)
from drake_push.sim.family_io import (
    COLORS,
    NOVEL_CLASSES,
    family_specs,
    generate_family,
    obj_text,
)
from drake_push.sim.inertia import (
    MassProperties,
    point_mass,
    polygon_moments,
    solid_box,
    solid_cylinder,
    solid_prism,
    spatial_inertia,
    union_of_boxes,
)
from drake_push.sim.planar import convex_hull, convex_margin, regular_polygon
from drake_push.sim.prism_mesh import prism_tetrahedra
from drake_push.sim.world import FrictionPair, ObjectPlacement, WorldConfig, add_world

SIM_CLASSES = ["box", "cylinder", "l_shape", "t_shape"]
PRISMS = ["triangular_prism", "hexagonal_prism"]


def central(m: SpatialInertia) -> np.ndarray:
    """Drake's inertia about the centre of mass."""
    return m.Shift(m.get_com()).CalcRotationalInertia().CopyToFullMatrix3()


# ---------------------------------------------------------------- inertia: hand values


def test_box_and_cylinder_by_hand():
    box = solid_box(12.0, (1.0, 2.0, 3.0), center=(1, 2, 3))
    assert np.diag(box.inertia) == pytest.approx([13.0, 10.0, 5.0])
    assert box.com == pytest.approx([1, 2, 3])
    cylinder = solid_cylinder(2.0, 0.5, 1.0)
    assert np.diag(cylinder.inertia) == pytest.approx([2 * (0.75 + 1) / 12] * 2 + [0.25])


def test_polygon_moments_by_hand():
    # Right triangle with legs b (x) and h (y): area bh/2, centroid (b/3, h/3), about it
    # ∫y² = b h³/36, ∫x² = h b³/36, ∫xy = -b² h²/72.
    b, h = 0.6, 0.3
    for vertices in ([(0, 0), (b, 0), (0, h)], [(0, 0), (0, h), (b, 0)]):  # both windings
        area, centroid, planar = polygon_moments(vertices)
        assert area == pytest.approx(b * h / 2)
        assert centroid == pytest.approx([b / 3, h / 3])
        assert planar == pytest.approx(np.array([[b * h ** 3 / 36, b * b * h * h / 72],
                                                 [b * b * h * h / 72, h * b ** 3 / 36]]))


def test_square_prism_is_a_box_and_two_cubes_are_one_box():
    square = [(-0.2, -0.3), (0.2, -0.3), (0.2, 0.3), (-0.2, 0.3)]
    prism = solid_prism(5.0, square, 0.8)
    box = solid_box(5.0, (0.4, 0.6, 0.8), center=(0, 0, 0.4))
    assert prism.com == pytest.approx(box.com)
    assert prism.inertia == pytest.approx(box.inertia)
    cubes = union_of_boxes(2.0, [((1, 1, 1), (-0.5, 0, 0)), ((1, 1, 1), (0.5, 0, 0))])
    assert cubes.inertia == pytest.approx(solid_box(2.0, (2, 1, 1)).inertia)


def test_l_union_of_boxes_equals_the_prism_of_its_outline():
    # L: a 0.8 x 0.2 bar along x plus a 0.2 x 0.4 bar on top of its left end, 1 m high.
    boxes = [((0.8, 0.2, 1.0), (0.4, 0.1, 0.5)), ((0.2, 0.4, 1.0), (0.1, 0.4, 0.5))]
    outline = [(0, 0), (0.8, 0), (0.8, 0.2), (0.2, 0.2), (0.2, 0.6), (0, 0.6)]
    union, prism = union_of_boxes(7.0, boxes), solid_prism(7.0, outline, 1.0)
    assert union.com == pytest.approx(prism.com)
    assert union.inertia == pytest.approx(prism.inertia)
    assert union.inertia[0, 1] != 0  # the L has a product of inertia


def test_point_ballast_by_parallel_axis():
    body = solid_box(1.0, (0.4, 0.4, 0.4)) + point_mass(1.0, (1.0, 0.0, 0.0))
    assert body.com == pytest.approx([0.5, 0, 0])
    i_box = 1.0 / 12 * 0.32
    # each 1 kg is 0.5 m from the composite centre along x: +0.25 kg·m² each about y and z.
    assert np.diag(body.inertia) == pytest.approx([i_box, i_box + 0.5, i_box + 0.5])
    assert body.is_physically_valid()
    assert not MassProperties(1.0, np.zeros(3), np.diag([1.0, 1.0, 3.0])).is_physically_valid()


# ---------------------------------------------------------------- inertia: against Drake


def test_box_and_cylinder_match_drake():
    ours = solid_box(3.0, (0.3, 0.5, 0.9))
    drake = SpatialInertia.SolidBoxWithMass(3.0, 0.3, 0.5, 0.9)
    assert ours.inertia == pytest.approx(central(drake))
    ours = solid_cylinder(4.0, 0.25, 0.7)
    drake = SpatialInertia.SolidCylinderWithMass(4.0, 0.25, 0.7, [0, 0, 1])
    assert ours.inertia == pytest.approx(central(drake))


@pytest.mark.parametrize("sides, rotation", [(3, 0.3), (6, 0.1), (5, 1.0)])
def test_prism_matches_drake_convex_mesh(tmp_path, sides, rotation):
    polygon = regular_polygon(sides, 0.4, rotation) + [0.05, -0.02]
    path = tmp_path / "prism.obj"
    path.write_text(obj_text(polygon, 0.7))
    density = 300.0
    drake = CalcSpatialInertia(Convex(str(path)), density)
    area = polygon_moments(polygon)[0]
    ours = solid_prism(density * area * 0.7, polygon, 0.7, z_bottom=-0.35)
    assert drake.get_mass() == pytest.approx(ours.mass, rel=1e-9)
    assert drake.get_com() == pytest.approx(ours.com, abs=1e-9)
    assert central(drake) == pytest.approx(ours.inertia, rel=1e-8, abs=1e-8)  # .obj: 9 digits


def test_composite_matches_drake_sum():
    a = solid_box(2.0, (0.2, 0.3, 0.4), center=(0.1, -0.2, 0.3))
    b = point_mass(3.0, (-0.3, 0.4, 0.2))
    drake = spatial_inertia(a)
    drake += spatial_inertia(b)
    ours = spatial_inertia(a + b)
    assert ours.CopyToFullMatrix6() == pytest.approx(drake.CopyToFullMatrix6())
    assert ours.IsPhysicallyValid()


# ---------------------------------------------------------------- the prisms' tetrahedral mesh


@pytest.mark.parametrize("sides", [3, 6])
def test_prism_tetrahedra_fill_the_prism_conformingly(sides):
    polygon = regular_polygon(sides, 0.4, 0.2)
    height = 0.7
    vertices, tetrahedra = prism_tetrahedra(polygon, height)
    corners = vertices[tetrahedra]
    volumes = np.einsum("ij,ij->i", np.cross(corners[:, 1] - corners[:, 0],
                                             corners[:, 2] - corners[:, 0]),
                        corners[:, 3] - corners[:, 0]) / 6
    assert volumes.min() > 0  # positively oriented, none degenerate
    assert volumes.sum() == pytest.approx(polygon_moments(polygon)[0] * height, rel=1e-9)
    faces = Counter(tuple(sorted(t[list(f)])) for t in tetrahedra
                    for f in ((0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)))
    boundary = [f for f, count in faces.items() if count == 1]
    assert set(faces.values()) <= {1, 2}  # every inner face shared by exactly two
    area = sum(0.5 * np.linalg.norm(np.cross(vertices[b] - vertices[a], vertices[c] - vertices[a]))
               for a, b, c in boundary)
    perimeter = sum(np.linalg.norm(np.roll(polygon, -1, axis=0) - polygon, axis=1))
    assert area == pytest.approx(2 * polygon_moments(polygon)[0] + perimeter * height)
    inside = [v for v in vertices if abs(v[2]) < 0.5 * height - 1e-9
              and convex_margin(convex_hull(polygon), v[:2]) > 1e-9]
    assert len(inside) > 10  # interior vertices: Drake's pressure field needs them


def test_offset_com_triangular_prism_rests_still_on_the_floor(tmp_path):
    """A compliant Convex (one interior vertex) carries the offset centre of mass on one floor
    polygon and creeps; the tetrahedral mesh does not (here: < 0.2 mm in 2 s)."""
    config = FamilyConfig(triangle_side=[0.8, 0.9], mass=[7.0, 9.0], object_ground=[0.15, 0.2])
    spec = next(s for s in _draws("triangular_prism", 40, seed=3, config=config)[0]
                if np.hypot(*s.com[:2]) > 0.1)
    path = family_io.write_object(spec, tmp_path, config)[0]
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=0.01, discrete_contact_approximation="lagged",
        contact_model="hydroelastic_with_fallback"), builder)
    Parser(plant).AddModels(str(path))
    floor = ProximityProperties()
    AddRigidHydroelasticProperties(properties=floor)
    floor.AddProperty("material", "coulomb_friction", CoulombFriction(0.2, 0.2))
    plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(), HalfSpace(), "floor",
                                    floor)
    plant.Finalize()
    simulator = Simulator(builder.Build())
    body = plant.GetBodyByName(spec.name)
    context = plant.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(0.5)  # settle
    start = plant.EvalBodyPoseInWorld(context, body).translation().copy()
    simulator.AdvanceTo(2.5)
    moved = plant.EvalBodyPoseInWorld(context, body).translation() - start
    assert np.linalg.norm(moved[:2]) < 2e-4, moved
    results = plant.get_contact_results_output_port().Eval(context)
    assert results.num_point_pair_contacts() == 0
    assert results.hydroelastic_contact_info(0).contact_surface().num_faces() > 10


# ---------------------------------------------------------------- config and sampling


@pytest.mark.parametrize("field, value, message", [
    ("box_width", [-0.1, 1.0], r"family.box_width must be positive, got min -0.1"),
    ("mass", [0.0, 40.0], r"family.mass must be positive, got min 0.0"),
    ("cylinder_radius", [0.5, 0.4], r"family.cylinder_radius has min 0.5 > max 0.4"),
    ("com_offset_fraction", 0.6, r"family.com_offset_fraction must be in \[0, 0.5\) .*outside"),
    ("height", [0.3, 1.0], r"family.height must rise above the bumper top \(0.45 m\)"),
    ("classes", ["box", "sphere"], r"family.classes must be a non-empty list of"),
    ("object_ground", [0.2, float("nan")], r"family.object_ground must be a finite number"),
    ("hexagon_radius", [0.2], r"family.hexagon_radius must be a \[min, max\] pair"),
])
def test_impossible_family_config_names_the_field(field, value, message):
    config = FamilyConfig()
    setattr(config, field, value)
    with pytest.raises(ValueError, match=message):
        config.validate()
    with pytest.raises(ValueError, match=message):
        generate_family(1, 0, "unused", config)


def test_bumper_heights_are_the_robots():
    plant = MultibodyPlant(0.01)
    scene_graph = SceneGraph()
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    (base,) = Parser(plant).AddModels(str(data_dir("urdf") / "omni_base.urdf"))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    bumper = plant.GetBodyByName("bumper", base)
    (geometry,) = plant.GetCollisionGeometriesForBody(bumper)
    inspector = scene_graph.model_inspector()
    z = (plant.EvalBodyPoseInWorld(context, bumper).translation()[2]
         + inspector.GetPoseInFrame(geometry).translation()[2])
    half = 0.5 * inspector.GetShape(geometry).height()
    assert (z - half, z + half) == pytest.approx((BUMPER_BOTTOM, BUMPER_TOP))


def _draws(shape_class, count, seed=1, config=None):
    config = config or FamilyConfig()
    rng = np.random.default_rng(seed)
    specs, reasons = [], []
    for k in range(count):
        try:
            specs.append(sample_spec(rng, shape_class, config, f"obj_{k:04d}_{shape_class}"))
        except SampleRejected as rejection:
            reasons.append(rejection.reason)
    return specs, reasons


@pytest.mark.parametrize("shape_class", CLASSES)
def test_sampled_specs_are_in_range_and_physical(shape_class):
    config = FamilyConfig()
    specs, reasons = _draws(shape_class, 60)
    assert len(specs) >= 12  # triangles: about one draw in four is accepted
    assert set(reasons) <= {"tips_over", "com_unreachable", "misses_bumper"}
    for spec in specs:
        props = spec.mass_properties()
        assert props.is_physically_valid() and spatial_inertia(props).IsPhysicallyValid()
        assert props.mass == pytest.approx(spec.mass)
        assert props.com == pytest.approx(spec.com, abs=1e-12)  # the ballast realises it
        assert config.mass[0] <= spec.mass <= config.mass[1]
        assert config.height[0] <= spec.height <= config.height[1]
        assert spec.height > BUMPER_TOP
        footprint = np.vstack(spec.footprints())
        extent = footprint.max(0) - footprint.min(0)
        assert np.all(np.abs(spec.com[:2]) <= config.com_offset_fraction * extent + 1e-12)
        assert 0 <= spec.ballast_fraction <= 0.95
        assert tip_margin(spec) >= config.tip_margin
        pair = spec.friction
        assert config.object_ground[0] <= pair.object_ground <= config.object_ground[1]
        assert config.object_robot[0] <= pair.object_robot <= config.object_robot[1]
    widths = [s.dimensions.get("width", 0) for s in specs]
    if shape_class == "box":  # narrower and wider than the 0.6 m bumper
        assert min(widths) < 0.3 and max(widths) > 0.8
    if shape_class == "cylinder":
        radii = [s.dimensions["radius"] for s in specs]
        assert min(radii) < 0.2 and max(radii) > 0.3
    masses = [s.mass for s in specs]
    assert min(masses) < 3 and max(masses) > 15  # log-uniform over 0.5-40 kg


def _spec(shape_class, parts, com=(0.0, 0.0, 0.4), friction=FrictionPair(0.3, 0.35)):
    return ObjectSpec(name="hand", shape_class=shape_class, dimensions={}, mass=10.0, com=com,
                      ballast_fraction=0.0, ballast_position=(0, 0, 0.4), friction=friction,
                      parts=parts)


def test_tip_margin_by_hand():
    # Pushed at h = 0.315 m with μ_g = 0.3 the zero-moment point is 0.0945 m ahead of the
    # centre of mass: a 0.4 m deep box keeps it 0.2 - 0.0945 m inside (the worst direction of
    # its cone is straight ahead); a cylinder of radius 0.25 with its centre of mass 5 cm
    # ahead, 0.25 - 0.05 - 0.0945 m (its 48-gon less 0.3 mm).
    h = 0.5 * (BUMPER_BOTTOM + BUMPER_TOP)
    box = _spec("box", (Part("box", (0, 0, 0.4), (0.4, 0.4, 0.8)),))
    assert tip_margin(box) == pytest.approx(0.2 - 0.3 * h, abs=1e-9)
    cylinder = _spec("cylinder", (Part("cylinder", (0, 0, 0.4), (0.25, 0.8)),),
                     com=(0.05, 0.0, 0.4))
    assert tip_margin(cylinder) == pytest.approx(0.25 - 0.05 - 0.3 * h, abs=1e-3)


def test_leading_span_by_hand():
    box = _spec("box", (Part("box", (0, 0, 0.4), (0.5, 0.4, 0.8)),))
    assert leading_span(box) == pytest.approx((-0.2, 0.2))
    radius = 0.5
    for rotation, expected in ((math.pi, 0.0), (math.pi / 2, -0.75 * radius)):
        polygon = tuple(map(tuple, regular_polygon(3, radius, rotation)))
        prism = _spec("triangular_prism", (Part("prism", (0, 0, 0.4), (0.8,), polygon),))
        lo, hi = leading_span(prism)
        assert lo - 1e-9 <= expected <= hi + 1e-9 and hi - lo < 0.05  # the leading vertex
    # a vertex 0.375 m off the bumper's centre line: the bumper would miss it
    assert leading_span(prism)[1] < -LEADING_HALF_WIDTH


def test_high_ground_friction_tips_narrow_boxes_over():
    # μ_g·h = 0.9·0.315 m > half the depth of a 0.3-0.4 m deep box: every draw would tip.
    config = FamilyConfig(box_depth=[0.3, 0.4], object_ground=[0.9, 1.0])
    specs, reasons = _draws("box", 10, config=config)
    assert not specs and reasons == ["tips_over"] * 10


def test_colors_cover_the_classes():
    assert set(COLORS) == set(CLASSES)


# ---------------------------------------------------------------- SDFormat files as loaded


@pytest.fixture(scope="module")
def family(tmp_path_factory):
    """Three objects of every class, generated once: the classes the simulator's object path
    loads through `generate_family`, the prisms written directly."""
    out = tmp_path_factory.mktemp("family")
    result = generate_family(12, 7, out, FamilyConfig(classes=SIM_CLASSES))
    files = [(out / o["file"], spec) for o, spec in zip(result.objects, result.specs)]
    for shape_class in PRISMS:
        for spec in _draws(shape_class, 20, seed=7)[0][:3]:
            files.append((family_io.write_object(spec, out, FamilyConfig())[0], spec))
    return out, result, files


def test_generate_family_with_prisms(tmp_path):
    result = generate_family(6, 0, tmp_path)
    assert [o["shape_class"] for o in result.objects] == list(CLASSES)


def test_every_file_loads_with_its_mass_com_inertia_and_hydroelastic_geometry(family):
    out, result, files = family
    assert [o["shape_class"] for o in result.objects] == SIM_CLASSES * 3
    assert sorted({spec.shape_class for _, spec in files}) == sorted(CLASSES)
    for path, spec in files:
        plant = MultibodyPlant(0.01)
        scene_graph = SceneGraph()
        plant.RegisterAsSourceForSceneGraph(scene_graph)
        Parser(plant).AddModels(str(path))
        plant.Finalize()
        body = plant.GetBodyByName(spec.name)
        props = spec.mass_properties()
        assert body.default_mass() == pytest.approx(spec.mass, rel=1e-9)
        assert body.default_com() == pytest.approx(spec.com, abs=1e-9)
        loaded = body.default_spatial_inertia()
        assert loaded.IsPhysicallyValid()
        assert central(loaded) == pytest.approx(props.inertia, rel=1e-9, abs=1e-12)
        inspector = scene_graph.model_inspector()
        geometries = plant.GetCollisionGeometriesForBody(body)
        assert len(geometries) == len(spec.parts)
        for geometry in geometries:
            properties = inspector.GetProximityProperties(geometry)
            assert properties.GetProperty("hydroelastic", "hydroelastic_modulus") == 1e7
            friction = properties.GetProperty("material", "coulomb_friction")
            assert friction.dynamic_friction() == pytest.approx(
                max(spec.friction.object_ground, spec.friction.object_robot))
            if spec.shape_class in PRISMS:  # the tetrahedral mesh beside the .sdf
                shape = inspector.GetShape(geometry)
                assert isinstance(shape, Mesh) and shape.extension() == ".vtk"


def _world(path, placement=None):
    builder = DiagramBuilder()
    world = add_world(builder, WorldConfig(object=str(path),
                                           placement=placement or ObjectPlacement()))
    return world, builder.Build()


@pytest.mark.parametrize("shape_class", [*SIM_CLASSES, *PRISMS])
def test_the_simulators_object_path_loads_each_class(family, shape_class):
    _, _, files = family
    path, spec = next((p, s) for p, s in files if s.shape_class == shape_class)
    world, diagram = _world(path)
    body = world.plant.GetBodyByName(world.object_body_name)
    assert world.object_mass == pytest.approx(spec.mass, rel=1e-9)
    assert body.default_com() == pytest.approx(spec.com, abs=1e-9)
    assert central(body.default_spatial_inertia()) == pytest.approx(
        spec.mass_properties().inertia, rel=1e-9, abs=1e-12)
    context = diagram.CreateDefaultContext()
    X_WB = world.plant.EvalBodyPoseInWorld(world.plant.GetMyContextFromRoot(context), body)
    assert X_WB.translation()[2] == pytest.approx(0.0, abs=1e-9)  # standing on the floor


def test_manifest_is_strict_json_with_every_field(family):
    out, result, _ = family
    manifest = json.loads((out / "family.json").read_text())
    assert manifest["seed"] == 7 and manifest["n"] == 12
    assert manifest["objects"] == result.objects
    assert manifest["rejections"] == dict(sorted(result.rejections.items()))
    for entry in manifest["objects"]:
        assert (out / entry["file"]).is_file()
        assert {"shape_class", "dimensions", "mass", "com_offset", "friction", "file",
                "inertia"} <= set(entry)
    assert "NaN" not in (out / "family.json").read_text()


# ---------------------------------------------------------------- seeds and rejection


def test_same_seed_same_family_and_a_prefix_does_not_depend_on_n(tmp_path):
    config = FamilyConfig(classes=SIM_CLASSES)
    a = generate_family(6, 3, tmp_path / "a", config)
    b = generate_family(6, 3, tmp_path / "b", config)
    c = generate_family(4, 3, tmp_path / "c", config)
    d = generate_family(4, 4, tmp_path / "d", config)
    assert a.objects == b.objects
    assert (tmp_path / "a" / a.objects[5]["file"]).read_text() == \
        (tmp_path / "b" / b.objects[5]["file"]).read_text()
    assert c.objects == a.objects[:4]
    assert [o["mass"] for o in d.objects] != [o["mass"] for o in c.objects]


def test_an_object_drake_cannot_load_is_resampled_and_counted(tmp_path, monkeypatch):
    real, calls = family_io.sdf_text, []

    def first_one_broken(spec, uris, config):
        calls.append(spec.name)
        text = real(spec, uris, config)
        return text.replace("<mass>", "<mass>-") if len(calls) == 1 else text

    monkeypatch.setattr(family_io, "sdf_text", first_one_broken)
    result = generate_family(3, 0, tmp_path, FamilyConfig(classes=SIM_CLASSES))
    assert len(result.objects) == 3
    assert result.rejections["drake_cannot_load"] == 1
    assert sorted(p.name for p in tmp_path.glob("*.sdf")) == [o["file"] for o in result.objects]


def test_objects_that_would_start_touching_the_robot_are_rejected(tmp_path):
    with pytest.raises(ValueError, match=r"could not sample a usable box in 3 draws .*"
                                         r"'starts_in_contact': [1-3]"):
        generate_family(1, 0, tmp_path, FamilyConfig(classes=["box"]),
                        placement=ObjectPlacement(gap=0.0), max_attempts=3)
    assert not list(tmp_path.glob("*.sdf"))


def test_family_specs_hold_the_novel_classes_out(tmp_path):
    config = FamilyConfig()
    train = family_specs("train", 8, 0, tmp_path, config)
    novel = family_specs("novel", 4, 0, tmp_path, config)
    assert family_specs("train", 8, 0, tmp_path, config) == train
    manifest = json.loads((tmp_path / "train" / "family.json").read_text())
    assert {o["shape_class"] for o in manifest["objects"]}.isdisjoint(NOVEL_CLASSES)
    manifest = json.loads((tmp_path / "novel" / "family.json").read_text())
    assert {o["shape_class"] for o in manifest["objects"]} == set(NOVEL_CLASSES)
    radii = [math.hypot(*t.target) for t in train + novel]
    assert min(radii) >= 1.0 and max(radii) <= 3.0
    bearings = [math.degrees(math.atan2(t.target[1], t.target[0])) for t in train]
    assert max(bearings) - min(bearings) > 90  # not one sector: the whole ring
    assert all(t.friction.count(",") == 1 for t in train)
    with pytest.raises(ValueError, match="unknown family split 'holdout'"):
        family_specs("holdout", 1, 0, tmp_path)


# ---------------------------------------------------------------- the command


def test_objects_command_writes_files_manifest_and_contact_sheet(tmp_path, capsys):
    from drake_push.cli import main  # the top layer, imported where it is tested

    assert main(["objects", "--n", "4", "--seed", "2", "--out", str(tmp_path), "--classes",
                 ",".join(SIM_CLASSES), "--no-progress"]) == 0
    out = capsys.readouterr().out
    manifest = json.loads((tmp_path / "family.json").read_text())
    assert [o["shape_class"] for o in manifest["objects"]] == SIM_CLASSES
    assert all((tmp_path / o["file"]).is_file() for o in manifest["objects"])
    assert (tmp_path / "contact_sheet.png").read_bytes()[:4] == b"\x89PNG"
    rejected = sum(manifest["rejections"].values())
    assert f"wrote 4 objects (box, cylinder, l_shape, t_shape) to {tmp_path}" in out
    assert f"rejected and resampled {rejected} draws" in out


@pytest.mark.parametrize("argv, message", [
    (["--classes", "box,sphere"], "drake-push: error: family.classes must be a non-empty list"),
    (["--n", "0"], "argument --n: expected a positive integer, got '0'"),
])
def test_objects_command_bad_input_is_one_line_exit_2(tmp_path, capsys, argv, message):
    from drake_push.cli import main

    args = ["objects", "--n", "2", "--out", str(tmp_path), *argv]
    with pytest.raises(SystemExit) as exit_info:
        main(args)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) <= 3  # argparse adds its usage
    assert not list(tmp_path.glob("*.sdf"))


# ---------------------------------------------------------------- a short tactile push


def _meets_the_bumper_centre(spec) -> bool:
    """The part nearest the bumper spans the bumper's centre line (the world centres the
    footprint's bounding box on it). Otherwise (an L or T arm off to one side) the RPS first
    slides along the object to centre the contact, which turns a light object before it
    pushes it forward."""
    footprint = np.vstack(spec.footprints())
    centre = 0.5 * (footprint[:, 1].min() + footprint[:, 1].max())
    near = min(spec.parts, key=lambda p: p.footprint()[:, 0].min()).footprint()
    return near[:, 1].min() + 0.1 < centre < near[:, 1].max() - 0.1


@pytest.mark.parametrize("shape_class", [*SIM_CLASSES, *PRISMS])
def test_tactile_push_of_a_family_object(family, shape_class):
    """15 s of the tactile RPS pushing one object of each class towards (3, 0): the skin
    sees the contact, the object slides forward upright, and every contact is hydroelastic.
    The object is the class's first in the fixture that meets the bumper near its centre."""
    import dataclasses

    from drake_push.experiments.trial import configure, run_trial
    from drake_push.station.config import load_system_config

    _, _, files = family
    path, spec = next((p, s) for p, s in files if s.shape_class == shape_class
                      and _meets_the_bumper_centre(s))
    pair = spec.friction
    config = configure(load_system_config("tactile"), path,
                       f"{pair.object_ground},{pair.object_robot}")
    config = dataclasses.replace(config, trial=dataclasses.replace(config.trial, max_time=15.0))
    point_pairs, hydroelastic, uprightness = [], [], []

    def observe(t, system, root):
        plant = system.world.plant
        context = plant.GetMyContextFromRoot(root)
        results = plant.get_contact_results_output_port().Eval(context)
        point_pairs.append(results.num_point_pair_contacts())
        hydroelastic.append(results.num_hydroelastic_contacts())
        body = plant.GetBodyByName(system.world.object_body_name)
        uprightness.append(plant.EvalBodyPoseInWorld(context, body).rotation().matrix()[2, 2])

    result = run_trial(config, [3.0, 0.0], observers=[observe])
    assert result.summary.end_reason == "timeout", result.summary.error
    touching = result.series["contact"][:, 0] > 0
    assert touching.mean() > 0.8  # from first contact (< 1.5 s) on
    assert touching[-50:].all()
    moved = result.series["object_pose"][-1] - result.series["object_pose"][0]
    # At up to 5 cm/s for ~14 s; the RPS may first slide along the object to centre the
    # contact (a light hexagon with its centre of mass 0.2 m aside: 0.34 m forward).
    assert moved[0] > 0.25
    assert sum(point_pairs) == 0, "a contact fell back to point contact"
    assert np.mean(np.array(hydroelastic[20:]) >= 2) > 0.9  # floor and bumper
    assert min(uprightness) > math.cos(math.radians(5))  # did not tip


def test_the_sensors_see_the_lowest_narrowest_box(tmp_path):
    """The family's heights clear the bumper for the sensors too: pushing a 0.55 m high,
    0.16 m wide box, the LiDAR's and the camera's descriptors (12 columns of 5 cm across the
    ROI) read it in the middle columns and nothing beside it."""
    import dataclasses

    from drake_push.experiments.trial import configure, run_trial
    from drake_push.station.config import load_system_config

    config = FamilyConfig(classes=["box"], height=[0.55, 0.56], box_width=[0.15, 0.16],
                          box_depth=[0.6, 0.8], object_ground=[0.15, 0.16])
    result = generate_family(1, 0, tmp_path, config)
    pair = result.specs[0].friction
    system = configure(load_system_config("tactile_record"),
                       tmp_path / result.objects[0]["file"],
                       f"{pair.object_ground},{pair.object_robot}")
    system = dataclasses.replace(system, trial=dataclasses.replace(system.trial, max_time=6.0))
    series = run_trial(system, [3.0, 0.0]).series
    touching = series["contact"][:, 0] > 0
    assert touching.mean() > 0.7
    for key in ("lidar_descriptor", "rgbd_descriptor"):
        descriptor = series[key][touching]
        assert descriptor[:, 4:8].mean() < 0.02, key  # the box, at the bumper
        assert descriptor[:, [0, 1, 10, 11]].min() > 0.3, key  # nothing beside it


def test_the_sensors_see_a_prism(family):
    """Drake's renderers refuse a mesh without normals ("OBJ has no normals"), which made every
    prism trial with a LiDAR or a camera an error. Each prism's mesh carries one outward normal
    per face, and the LiDAR and the RGB-D camera both see the prism placed 1 cm ahead of the
    bumper: the descriptor's nearest column is within 2 cm, and the two sensors agree column by
    column within 3 cm (measured: 2.2 cm at the outermost column, under 3 mm at the nearest)."""
    from drake_push.experiments.executors import run_spec
    from drake_push.experiments.spec import TrialSpec

    out, _, files = family
    path, spec = next((p, s) for p, s in files if s.shape_class == "hexagonal_prism")
    meshes = sorted(path.parent.glob(path.stem + "*.obj"))
    assert meshes and all("\nvn " in m.read_text() for m in meshes)
    series = run_spec(TrialSpec("tactile_record", str(path), "mu1", (2.0, 0.0), 0,
                                (("trial.max_time", 0.5),))).series
    lidar, rgbd = series["lidar_descriptor"][-1], series["rgbd_descriptor"][-1]
    assert lidar.min() < 0.02 and rgbd.min() < 0.02
    np.testing.assert_allclose(lidar, rgbd, atol=0.03)
