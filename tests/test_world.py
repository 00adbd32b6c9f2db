import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest

from drake_push.sim.objects import OBJECTS, resolve_object_model
from drake_push.sim.world import (
    BUMPER_FACE_X,
    FRICTION_SETS,
    FrictionPair,
    ObjectPlacement,
    WorldConfig,
    combine_friction,
    friction_pair,
    solve_friction,
)
from drake_push.station.config import load_system_config
from sim_helpers import constant_push

GRAVITY = 9.81


@pytest.mark.parametrize("pair", [*FRICTION_SETS.values(), FrictionPair(0.9, 0.1),
                                  FrictionPair(0.25, 0.25)])
def test_solved_friction_combines_to_the_requested_pair(pair):
    mu_object, mu_ground, mu_bumper = solve_friction(pair)
    assert combine_friction(mu_object, mu_ground) == pytest.approx(pair.object_ground, abs=1e-12)
    assert combine_friction(mu_object, mu_bumper) == pytest.approx(pair.object_robot, abs=1e-12)
    assert min(mu_object, mu_ground, mu_bumper) > 0


def test_design_example_friction_set_1():
    # docs/design.md: object 0.30, ground 0.30, bumper 0.42 gives set 1; ours picks μ_o = 0.35.
    assert combine_friction(0.30, 0.42) == pytest.approx(0.35)
    assert solve_friction(FRICTION_SETS["mu1"]) == pytest.approx((0.35, 0.2625, 0.35))


def test_friction_pair_parsing_and_errors():
    assert friction_pair("mu2") == FrictionPair(0.20, 0.50)
    assert friction_pair("0.4,0.6") == FrictionPair(0.4, 0.6)
    with pytest.raises(ValueError, match="unknown friction set 'mu9'"):
        friction_pair("mu9")
    with pytest.raises(ValueError, match=r"friction.object_ground must be in \(0, 2\]"):
        friction_pair("-0.1,0.3")


def test_object_resolution():
    for name in OBJECTS:
        assert resolve_object_model(name).is_file()
    with pytest.raises(ValueError, match="unknown object 'sphere': expected one of"):
        resolve_object_model("sphere")
    with pytest.raises(ValueError, match="does not exist"):
        resolve_object_model("/nonexistent/thing.urdf")


@pytest.mark.parametrize("field, value, message", [
    ("time_step", 0.0, r"plant.time_step must be in \(0, 0.05\]"),
    ("time_step", float("nan"), "plant.time_step must be a finite number"),
])
def test_bad_plant_config(field, value, message):
    config = WorldConfig()
    setattr(config.plant, field, value)
    with pytest.raises(ValueError, match=message):
        config.validate()


def test_bad_placement_and_contact_approximation():
    with pytest.raises(ValueError, match=r"placement.gap must be in \[0, 1\] m, got -0.1"):
        WorldConfig(placement=ObjectPlacement(gap=-0.1)).validate()
    config = WorldConfig()
    config.plant.discrete_contact_approximation = "magic"
    with pytest.raises(ValueError, match="discrete_contact_approximation must be one of"):
        config.validate()


def skin_readings(simulator, skin, samples: int, start: float = 2.0):
    """(normal forces (N), contacts [type, l (m)]) the skin reads at `samples` instants 0.1 s
    apart after `start` s of `simulator`'s push."""
    simulator.AdvanceTo(start)
    context = skin.GetMyContextFromRoot(simulator.get_context())
    forces, contacts = [], []
    for k in range(samples):
        simulator.AdvanceTo(start + 0.1 * (k + 1))
        forces.append(skin.get_normal_force_output_port().Eval(context)[0])
        contacts.append(skin.get_contact_output_port().Eval(context).copy())
    return np.array(forces), np.array(contacts)


@pytest.mark.parametrize("name, bumper", [("mu1", "compliant"), ("mu2", "compliant"),
                                          ("mu1", "rigid"), ("mu2", "rigid")])
def test_push_force_is_mu_m_g(name, bumper):
    """Pushing the 20 kg box face-on at constant speed, the bumper's normal force equals the
    object–ground friction μ·m·g (quasi-static sliding), whichever the bumper's compliance."""
    pair = FRICTION_SETS[name]
    simulator, world, skin = constant_push(WorldConfig(object="box", friction=pair,
                                                       bumper_compliance=bumper))
    forces, _ = skin_readings(simulator, skin, samples=20)
    expected = pair.object_ground * world.object_mass * GRAVITY
    assert world.object_mass == pytest.approx(20.0)
    assert np.mean(forces) == pytest.approx(expected, rel=0.05)
    assert np.max(np.abs(forces - expected)) < 0.1 * expected


@pytest.mark.parametrize("setting", ["time_step 0.02", "triangle surfaces", "tactile_fast"])
@pytest.mark.parametrize("name, object_name", [("mu1", "box"), ("mu2", "box"),
                                               ("mu1", "cylinder")])
def test_push_force_is_mu_m_g_with_another_plant_setting(setting, name, object_name):
    """The opt-in plant settings (docs/results/README.md: "A 20 ms plant step", "Triangle
    contact surfaces", and both of systems/tactile_fast.yaml's: a 20 ms step and a rigid bumper)
    keep the quasi-static push force μ·m·g of a constant-speed push, and the skin's reading of
    it: the box's face a centred line, the cylinder a centred point. With triangles the contact
    surfaces are triangle meshes, which the skin reads as it reads polygons."""
    pair = FRICTION_SETS[name]
    if setting == "tactile_fast":
        world_config = dataclasses.replace(load_system_config("tactile_fast").world,
                                           object=object_name, friction=pair)
        assert (world_config.plant.time_step, world_config.bumper_compliance) == (0.02, "rigid")
    else:
        world_config = WorldConfig(object=object_name, friction=pair)
        if setting == "time_step 0.02":
            world_config.plant.time_step = 0.02
        else:
            world_config.plant.contact_surface_representation = "triangle"
    simulator, world, skin = constant_push(world_config)
    assert world.plant.time_step() == world_config.plant.time_step
    assert WorldConfig().plant.time_step == 0.01  # the default's own config is untouched
    forces, contacts = skin_readings(simulator, skin, samples=20)
    results = world.plant.get_contact_results_output_port().Eval(
        world.plant.GetMyContextFromRoot(simulator.get_context()))
    surfaces = [results.hydroelastic_contact_info(i).contact_surface()
                for i in range(results.num_hydroelastic_contacts())]
    assert surfaces and all(surface.is_triangle() == (setting == "triangle surfaces")
                            for surface in surfaces)
    expected = pair.object_ground * world.object_mass * GRAVITY
    assert np.mean(forces) == pytest.approx(expected, rel=0.01)
    kind = 2 if object_name == "box" else 1  # the box's face is a line, the cylinder a point
    assert np.all(contacts[:, 0] == kind)
    assert np.all(np.abs(contacts[:, 1]) < 0.005)  # centred, as with the defaults


def test_a_rigid_bumper_has_no_pressure_field_and_reads_the_same_line():
    """With bumper_compliance 'rigid' the bumper–box contact surface has a pressure gradient on
    the box's side only (a compliant body has one, a rigid body none), and the skin still reads
    the box face-on as a line centred on the bumper (l = 0)."""
    for bumper in ("compliant", "rigid"):
        simulator, world, skin = constant_push(WorldConfig(object="box",
                                                           bumper_compliance=bumper))
        simulator.AdvanceTo(2.0)
        contact = skin.get_contact_output_port().Eval(
            skin.GetMyContextFromRoot(simulator.get_context()))
        assert contact[0] == 2 and contact[1] == pytest.approx(0.0, abs=0.01)
        plant_context = world.plant.GetMyContextFromRoot(simulator.get_context())
        results = world.plant.get_contact_results_output_port().Eval(plant_context)
        assert results.num_point_pair_contacts() == 0
        surfaces = [results.hydroelastic_contact_info(i).contact_surface()
                    for i in range(results.num_hydroelastic_contacts())]
        (surface,) = [s for s in surfaces if {s.id_M(), s.id_N()} & world.bumper_geometries]
        gradients = (surface.HasGradE_M(), surface.HasGradE_N())
        bumper_has_gradient, object_has_gradient = (
            gradients if surface.id_M() in world.bumper_geometries else gradients[::-1])
        assert bumper_has_gradient == (bumper == "compliant")
        assert object_has_gradient


def test_bad_bumper_compliance(tmp_path):
    with pytest.raises(ValueError, match=r"bumper_compliance must be one of \('compliant', "
                                         r"'rigid'\), got 'soft'"):
        WorldConfig(bumper_compliance="soft").validate()
    model = tmp_path / "stone.sdf"
    model.write_text("""<?xml version="1.0"?>
<sdf version="1.9" xmlns:drake="http://drake.mit.edu"><model name="stone"><link name="stone">
  <inertial><mass>3</mass><inertia><ixx>0.1</ixx><iyy>0.1</iyy><izz>0.1</izz></inertia>
  </inertial>
  <collision name="c"><geometry><box><size>0.3 0.3 0.3</size></box></geometry>
    <drake:proximity_properties><drake:rigid_hydroelastic/></drake:proximity_properties>
  </collision></link></model></sdf>""")
    WorldConfig(object=str(model)).validate()  # a rigid object against the compliant bumper
    with pytest.raises(ValueError, match=r"bumper_compliance 'rigid' needs a compliant object, "
                                         r"but .*stone.sdf declares rigid hydroelastic "
                                         r"collision geometry \(links \['stone'\]\)"):
        WorldConfig(object=str(model), bumper_compliance="rigid").validate()


@pytest.mark.parametrize("yaw", [0.0, 45.0])
def test_object_starts_just_ahead_of_the_bumper(yaw):
    simulator, world, _ = constant_push(
        WorldConfig(object="box", placement=ObjectPlacement(gap=0.02, yaw_deg=yaw)),
        world_velocity=(0, 0, 0))
    plant = world.plant
    context = plant.GetMyContextFromRoot(simulator.get_context())
    body = plant.GetBodyByName(world.object_body_name)
    X_WB = plant.EvalBodyPoseInWorld(context, body)
    half_diagonal = 0.2 * (math.cos(math.radians(yaw)) + math.sin(math.radians(yaw)))
    assert X_WB.translation()[0] - half_diagonal == pytest.approx(BUMPER_FACE_X + 0.02)
    assert X_WB.translation()[1] == pytest.approx(0.0, abs=1e-12)
    assert X_WB.translation()[2] == pytest.approx(0.0, abs=1e-12)


def test_user_model_without_hydroelastic_properties(tmp_path):
    """A user's URDF with a plain sphere is given compliant hydroelastic properties, so it is
    pushed with hydroelastic contact only (no point-contact fallback)."""
    model = tmp_path / "ball.urdf"
    model.write_text("""<?xml version="1.0"?>
<robot name="ball"><link name="ball">
  <inertial><origin xyz="0 0 0.15"/><mass value="3"/>
    <inertia ixx="0.027" ixy="0" ixz="0" iyy="0.027" iyz="0" izz="0.027"/></inertial>
  <collision><origin xyz="0 0 0.15"/><geometry><sphere radius="0.15"/></geometry></collision>
</link></robot>""")
    simulator, world, skin = constant_push(WorldConfig(object=str(model)))
    simulator.AdvanceTo(1.5)
    plant_context = world.plant.GetMyContextFromRoot(simulator.get_context())
    results = world.plant.get_contact_results_output_port().Eval(plant_context)
    assert results.num_point_pair_contacts() == 0
    assert results.num_hydroelastic_contacts() == 2  # floor and bumper
    contact = skin.get_contact_output_port().Eval(
        skin.GetMyContextFromRoot(simulator.get_context()))
    assert contact[0] == 1  # a ball touches the bumper at a point


def test_model_without_collision_geometry_is_refused(tmp_path):
    model = tmp_path / "ghost.urdf"
    model.write_text('<?xml version="1.0"?><robot name="ghost"><link name="ghost"><inertial>'
                     '<mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" '
                     'izz="1"/></inertial></link></robot>')
    with pytest.raises(ValueError, match="has no collision geometry"):
        constant_push(WorldConfig(object=str(model)))


def test_building_a_world_logs_no_deformable_half_space_notice():
    # Drake logs once per process that the floor half space cannot touch deformable bodies
    # (there are none); a fresh process shows whether the world's log filter drops it.
    # (Drake logs it when the first Context is made.)
    script = ("from pydrake.systems.framework import DiagramBuilder\n"
              "from drake_push.sim.world import WorldConfig, add_world\n"
              "builder = DiagramBuilder()\n"
              "add_world(builder, WorldConfig())\n"
              "builder.Build().CreateDefaultContext()\n"
              "print('built')\n")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0 and "built" in done.stdout, done.stderr
    assert "WARNING:drake" not in done.stderr, done.stderr
