"""The skin's read-out of the hydroelastic polygons: `polygon_members` on hand-written face data,
and `bumper_patch` on a real push against the polygons read face by face through another path
of the mesh API (`element(f).vertex(i)`), with the plant's own total normal force."""

import numpy as np
import pytest

from drake_push.sensing.tactile import bumper_patch, polygon_members
from drake_push.sim.world import ObjectPlacement, WorldConfig
from sim_helpers import constant_push


def test_polygon_members_splits_the_runs():
    # A triangle (4, 1, 2), a quad (0, 2, 3, 5) and a triangle (5, 6, 7).
    members, offsets = polygon_members([3, 4, 1, 2, 4, 0, 2, 3, 5, 3, 5, 6, 7])
    assert members.tolist() == [4, 1, 2, 0, 2, 3, 5, 5, 6, 7]
    assert offsets.tolist() == [0, 3, 7]
    members, offsets = polygon_members([3, 0, 1, 2])
    assert members.tolist() == [0, 1, 2] and offsets.tolist() == [0]


def test_polygon_members_rejects_a_run_past_the_end():
    with pytest.raises(ValueError, match="overrunning its 5 entries"):
        polygon_members([3, 0, 1, 2, 4])


def test_bumper_patch_matches_the_polygons_face_by_face():
    simulator, world, skin = constant_push(WorldConfig(placement=ObjectPlacement(gap=0.01)))
    simulator.AdvanceTo(1.0)  # the bumper has been pressing on the box face for ~0.8 s
    context = skin.GetMyContextFromRoot(simulator.get_context())
    results = skin.get_contact_results_input_port().Eval(context)
    x, y, theta = pose = skin.get_base_pose_input_port().Eval(context)
    patch = bumper_patch(results, world.bumper_geometries, world.object_geometries, pose)

    y_low, y_high, force, surfaces = [], [], [], 0
    c, s = np.cos(theta), np.sin(theta)
    for i in range(results.num_hydroelastic_contacts()):
        surface = results.hydroelastic_contact_info(i).contact_surface()
        if not ({surface.id_M(), surface.id_N()} & world.bumper_geometries):
            continue
        surfaces += 1
        mesh, field = surface.poly_mesh_W(), surface.poly_e_MN()
        for f in range(mesh.num_faces()):
            polygon = mesh.element(f)
            p = np.array([mesh.vertex(polygon.vertex(k)) for k in range(polygon.num_vertices())])
            lateral = -s * (p[:, 0] - x) + c * (p[:, 1] - y)
            y_low.append(lateral.min())
            y_high.append(lateral.max())
            force.append(field.EvaluateCartesian(f, mesh.element_centroid(f)) * mesh.area(f))
    assert surfaces == 1 and len(force) > 10
    np.testing.assert_array_equal(patch.y_low, y_low)
    np.testing.assert_array_equal(patch.y_high, y_high)
    np.testing.assert_array_equal(patch.force, force)
    assert np.all((patch.y_low <= patch.y_centroid) & (patch.y_centroid <= patch.y_high))
    # The box face (0.40 m wide, centred) lies flat on the bumper: the polygons span it, and
    # their forces add up to the normal force the plant reports for that surface.
    assert patch.y_low.min() == pytest.approx(-0.20, abs=0.01)
    assert patch.y_high.max() == pytest.approx(0.20, abs=0.01)
    plant_force = [abs(info.F_Ac_W().translational()[0])
                   for info in (results.hydroelastic_contact_info(i)
                                for i in range(results.num_hydroelastic_contacts()))
                   if {info.contact_surface().id_M(), info.contact_surface().id_N()}
                   & world.bumper_geometries]
    assert patch.force.sum() == pytest.approx(plant_force[0], rel=0.05)
