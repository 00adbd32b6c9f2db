import numpy as np
import pytest

from drake_push.sensing.tactile import (
    ContactPatch,
    ContactType,
    TactileSkinConfig,
    classify_contact,
    taxel_forces,
)
from drake_push.sim.world import ObjectPlacement, WorldConfig
from sim_helpers import constant_push


def patch(*polygons):
    """Polygons as (y_low, y_high, force); the centroid is the middle of the range."""
    y_low, y_high, force = (np.array(v, dtype=float) for v in zip(*polygons))
    return ContactPatch(y_low=y_low, y_high=y_high, y_centroid=0.5 * (y_low + y_high),
                        force=force)


def test_no_polygons_is_no_contact():
    assert classify_contact(ContactPatch.empty()) == (ContactType.NONE, 0.0)


def test_narrow_region_is_a_point_at_its_force_weighted_mean():
    # 4 cm wide: y in [0.10, 0.14]; forces 1 N at y=0.11 and 3 N at y=0.13 → mean 0.125.
    kind, l = classify_contact(patch((0.10, 0.12, 1.0), (0.12, 0.14, 3.0)))
    assert kind == ContactType.POINT
    assert l == pytest.approx((0.11 * 1 + 0.13 * 3) / 4)


def test_wide_region_is_a_line_at_the_mean_of_its_boundaries():
    # y in [-0.20, 0.06] → line at (-0.20 + 0.06) / 2 = -0.07, whatever the force distribution.
    kind, l = classify_contact(patch((-0.20, -0.15, 10.0), (-0.15, 0.0, 1.0), (0.0, 0.06, 0.5)))
    assert kind == ContactType.LINE
    assert l == pytest.approx(-0.07)


def test_two_regions_more_than_5cm_apart_are_a_line():
    # Two 1 cm regions at [0.00, 0.01] and [0.07, 0.08]: 8 cm apart overall → line at 0.04.
    kind, l = classify_contact(patch((0.00, 0.01, 5.0), (0.07, 0.08, 5.0)))
    assert kind == ContactType.LINE
    assert l == pytest.approx(0.04)


def test_taxel_forces_share_polygon_force_by_overlap():
    # Taxels are 5 cm from y = -0.30: taxel 6 = [0.00, 0.05), taxel 7 = [0.05, 0.10).
    # A 4 N polygon over [0.03, 0.07] puts 2 N on each; a 1 N polygon within taxel 0.
    forces = taxel_forces(patch((0.03, 0.07, 4.0), (-0.29, -0.28, 1.0)))
    expected = np.zeros(12)
    expected[[6, 7, 0]] = [2.0, 2.0, 1.0]
    np.testing.assert_allclose(forces, expected, atol=1e-12)


def test_config_validation():
    with pytest.raises(ValueError, match="tactile.taxel_size must divide the bumper width"):
        TactileSkinConfig(taxel_size=0.07).validate()
    with pytest.raises(ValueError, match="tactile.period must be a positive number"):
        TactileSkinConfig(period=0.0).validate()
    assert TactileSkinConfig().num_taxels == 12


def sampled_labels(object_name, yaw_deg=0.0, world_velocity=(0.05, 0.0, 0.0), seconds=12.0):
    simulator, world, skin = constant_push(
        WorldConfig(object=object_name, placement=ObjectPlacement(yaw_deg=yaw_deg)),
        world_velocity)
    root = simulator.get_context()
    skin_context = skin.GetMyContextFromRoot(root)
    plant_context = world.plant.GetMyContextFromRoot(root)
    labels, point_pairs = [], 0
    for k in range(int(seconds / 0.1)):
        simulator.AdvanceTo(0.1 * (k + 1))
        contact = skin.contact_output_port.Eval(skin_context)
        if contact[0] != ContactType.NONE:
            labels.append(contact)
        point_pairs += world.plant.get_contact_results_output_port().Eval(
            plant_context).num_point_pair_contacts()
    assert point_pairs == 0, "a contact fell back to point contact"
    return np.array(labels)


@pytest.mark.parametrize("object_name, yaw, expected", [
    ("box", 0.0, ContactType.LINE),
    ("box", 45.0, ContactType.POINT),
    ("cylinder", 0.0, ContactType.POINT),
])
def test_skin_labels_while_pushing(object_name, yaw, expected):
    labels = sampled_labels(object_name, yaw, seconds=8.0)
    assert len(labels) > 50
    assert np.mean(labels[:, 0] == expected) >= 0.95
    assert np.abs(labels[:, 1]).max() < 0.03  # pushed straight: contact stays centred


def test_cylinder_stays_a_point_while_the_base_turns():
    # Turning at 0.05 rad/s rolls the contact along the cylinder's faceted side.
    labels = sampled_labels("cylinder", world_velocity=(0.05, 0.0, 0.05), seconds=10.0)
    assert np.mean(labels[:, 0] == ContactType.POINT) >= 0.95


def test_face_on_box_line_spans_the_box_face():
    # The 0.40 m face centred at y = 0: the line's boundaries give l = 0 and every taxel that
    # the face covers (taxels 2..9 for y in [-0.2, 0.2]) carries force.
    simulator, world, skin = constant_push(WorldConfig(object="box"))
    simulator.AdvanceTo(3.0)
    context = skin.GetMyContextFromRoot(simulator.get_context())
    forces = skin.taxels_output_port.Eval(context)
    assert skin.contact_output_port.Eval(context)[0] == ContactType.LINE
    assert np.all(forces[2:10] > 1.0) and np.all(forces[[0, 1, 10, 11]] < 1e-3)
    assert forces.sum() == pytest.approx(skin.normal_force_output_port.Eval(context)[0])
