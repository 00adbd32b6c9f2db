"""The geometric estimator on clouds of known geometry, through the real descriptor."""

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource
from pydrake.systems.analysis import Simulator

from drake_push.perception.geometric import (
    GeometricContactEstimator,
    GeometricEstimatorConfig,
    geometric_contact,
    geometric_estimate,
    vertex_refinement,
)
from drake_push.sensing.descriptor import (
    DescriptorConfig,
    descriptor_norms,
    proximity_descriptor,
    proximity_vectors,
)
from drake_push.sensing.tactile import ContactType

CFG = DescriptorConfig()


def _surface(x_of_y, y_low=-0.30, y_high=0.30, step=0.002):
    """A vertical surface x = x_of_y(y) sampled every `step` m in y and at three heights in R."""
    y = np.arange(y_low + step / 2, y_high, step)
    x = x_of_y(y)
    keep = x < CFG.x_max
    return np.array([[xi, yi, z] for xi, yi in zip(x[keep], y[keep]) for z in (-0.2, 0.0, 0.2)])


def _empty_end_x():
    return np.full(CFG.S, CFG.x_max)


def test_a_flat_face_on_the_bumper_is_a_line_at_its_middle():
    # A box face 5 mm in front of the bumper, covering y in [-0.2, 0.1): columns 2..7.
    cloud = _surface(lambda y: np.full_like(y, 0.305), -0.2, 0.1)
    kind, l = geometric_contact(proximity_vectors(cloud, CFG), CFG)
    assert kind == ContactType.LINE
    # Extreme columns 2 and 7 are centred at -0.175 and 0.075 m: the midpoint is -0.05 m.
    assert l == pytest.approx(-0.05)


def test_a_45_degree_corner_is_a_point_at_its_column():
    # Corner at y = 0.125 (the centre of column 8): x = 0.30 + |y - 0.125|. Column 8's nearest
    # points are those of the first cell (x < 0.32, |y - 0.125| < 0.02), mean x 0.31; columns
    # 7 and 9 start 2.5 cm back (cell 1).
    cloud = _surface(lambda y: 0.30 + np.abs(y - 0.125))
    end_x = proximity_vectors(cloud, CFG)
    assert end_x[8] == pytest.approx(0.31, abs=1e-3)
    assert end_x[7] > 0.32 and end_x[9] > 0.32
    contact, probabilities = geometric_estimate(end_x, CFG)
    assert contact.tolist() == pytest.approx([float(ContactType.POINT), 0.125])
    assert probabilities.tolist() == [0.0, 1.0, 0.0]


def test_a_slanted_face_touches_at_its_near_end_which_the_norm_hides():
    # A face yawed by 1.2°: x = 0.3030 at column 0's centre (the right end), rising 1.05 mm per
    # 5 cm column to 0.3146 at column 11. The norm |x - 0.31| folds it: column 0 reads 7.0 mm,
    # column 11 4.6 mm, so by the norm the far end looks nearer than the end that presses.
    cloud = _surface(lambda y: 0.3025 + (y + 0.30) * 0.021)
    end_x = proximity_vectors(cloud, CFG)
    norms = descriptor_norms(end_x, CFG)
    assert norms[0] == pytest.approx(0.00698, abs=1e-4)
    assert norms[11] == pytest.approx(0.00458, abs=1e-4)
    # Gaps 3.0, 4.1, 5.1 ... mm: with the default 5 mm tolerance the columns with gaps up to
    # 8.0 mm touch (3.0 + 4 x 1.05 = 7.2 mm): columns 0..4, a line centred at -0.175 m.
    kind, l = geometric_contact(end_x, CFG)
    assert (kind, l) == (ContactType.LINE, pytest.approx(-0.175))
    # 2 mm: gaps up to 5.0 mm, columns 0 and 1, 5 cm apart: a line at -0.25 m.
    assert geometric_contact(end_x, CFG, GeometricEstimatorConfig(tolerance=0.002)) == \
        (ContactType.LINE, pytest.approx(-0.25))
    # With a 1 mm tolerance only column 0, the near end, touches: a point at -0.275 m.
    kind, l = geometric_contact(end_x, CFG, GeometricEstimatorConfig(tolerance=0.001))
    assert (kind, l) == (ContactType.POINT, pytest.approx(-0.275))
    # The old reading of the norms (every column within 1.5 cm of the first cell's centre)
    # called the whole bumper a line at its middle.
    assert np.all(norms <= 0.015)


def _cylinder(radius, centre_y, x_front=0.301):
    """A vertical cylinder of `radius` whose front touches x = `x_front` at y = `centre_y`."""
    def x_of_y(y):
        inside = np.abs(y - centre_y) < radius
        depth = radius - np.sqrt(np.maximum(radius ** 2 - (y - centre_y) ** 2, 0.0))
        return np.where(inside, x_front + depth, 1.0)
    return _surface(x_of_y)


VERTEX = GeometricEstimatorConfig(curvature_rise=0.003)


def test_the_vertex_of_a_parabola_is_found_between_the_columns():
    # gap = 1 mm + 2 mm (s - 5.3)^2: columns 3..8 lie within the 2 cm contact distance, an
    # exact parabola rising 2 mm x 2.5^2 = 12.5 mm to the run's ends, vertex at column 5.3.
    gap = 0.001 + 0.002 * (np.arange(CFG.S) - 5.3) ** 2
    assert vertex_refinement(gap, 0.02, 0.003) == pytest.approx(5.3, abs=1e-9)
    kind, l = geometric_contact(CFG.x_min + gap, CFG, VERTEX)
    assert (kind, l) == (ContactType.POINT, pytest.approx(-0.30 + 0.05 * 5.8))
    # A rise under the threshold, or a run of two columns, is left to the columns' rule.
    assert vertex_refinement(gap, 0.02, 0.02) is None
    assert vertex_refinement(gap, 0.0025, 0.0001) is None  # columns 5, 6 only
    # A face flat within the range noise or slanted is no rounded surface.
    assert vertex_refinement(np.full(CFG.S, 0.005), 0.02, 0.003) is None
    assert vertex_refinement(0.003 + 0.001 * np.arange(CFG.S), 0.02, 0.003) is None


@pytest.mark.parametrize("radius, centre_y", [(0.15, 0.01), (0.2, 0.06), (0.3, 0.01),
                                              (0.4, -0.11)])
def test_a_cylinder_is_a_point_near_its_tangent_with_the_vertex_refinement(radius, centre_y):
    end_x = proximity_vectors(_cylinder(radius, centre_y), CFG)
    # The columns' rule reads two or three columns within 5 mm of the nearest: a line at the
    # boundary between the middle ones, 1 cm from the tangent (its error is up to 2.5 cm).
    kind, l = geometric_contact(end_x, CFG)
    assert kind == ContactType.LINE and abs(l - centre_y) == pytest.approx(0.01, abs=1e-6)
    # The parabola through the run's gaps puts a point within 5 mm of the tangent. (The cell
    # mean of a column is not the surface at its centre, so the fit is not exact.)
    kind, l = geometric_contact(end_x, CFG, VERTEX)
    assert kind == ContactType.POINT and abs(l - centre_y) < 0.005


def test_the_vertex_refinement_leaves_flat_and_slanted_faces_to_the_columns_rule():
    flat = proximity_vectors(_surface(lambda y: np.full_like(y, 0.305), -0.2, 0.1), CFG)
    slanted = proximity_vectors(_surface(lambda y: 0.3025 + (y + 0.30) * 0.021), CFG)
    corner = proximity_vectors(_surface(lambda y: 0.30 + np.abs(y - 0.125)), CFG)
    for end_x in (flat, slanted, corner):
        assert geometric_contact(end_x, CFG, VERTEX) == geometric_contact(end_x, CFG)


def test_an_object_short_of_the_bumper_is_no_contact():
    cloud = _surface(lambda y: np.full_like(y, 0.36), -0.2, 0.2)  # 6 cm in front of the face
    assert geometric_contact(proximity_vectors(cloud, CFG), CFG) == (ContactType.NONE, 0.0)
    assert geometric_contact(_empty_end_x(), CFG) == (ContactType.NONE, 0.0)


def test_the_contact_distance_and_tolerance_decide_which_columns_touch():
    end_x = _empty_end_x()
    end_x[[3, 4]] = 0.305   # two columns 5 mm in front of the face
    end_x[5] = 0.309        # one 9 mm out: within 5 mm of the nearest, not within 2 mm
    end_x[6] = 0.318        # one 18 mm out
    kind, l = geometric_contact(end_x, CFG)
    assert (kind, l) == (ContactType.LINE, pytest.approx(-0.075))  # columns 3..5: -0.125..-0.025
    kind, l = geometric_contact(end_x, CFG, GeometricEstimatorConfig(tolerance=0.002))
    assert (kind, l) == (ContactType.LINE, pytest.approx(-0.10))   # columns 3, 4 only
    kind, l = geometric_contact(end_x, CFG, GeometricEstimatorConfig(tolerance=0.015))
    assert (kind, l) == (ContactType.LINE, pytest.approx(-0.05))   # columns 3..6: to 0.025
    kind, l = geometric_contact(end_x, CFG, GeometricEstimatorConfig(contact_distance=0.008,
                                                                     tolerance=0.015))
    assert (kind, l) == (ContactType.LINE, pytest.approx(-0.10))   # columns 3, 4 only
    kind, l = geometric_contact(end_x, CFG, GeometricEstimatorConfig(contact_distance=0.004))
    assert (kind, l) == (ContactType.NONE, 0.0)


@pytest.mark.parametrize("bad", [np.zeros(11), np.full(12, np.nan)])
def test_bad_end_x_are_refused(bad):
    with pytest.raises(ValueError, match="end_x must be 12 finite x values"):
        geometric_contact(bad, CFG)


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="geometric.contact_distance must be a positive number"):
        GeometricContactEstimator(params=GeometricEstimatorConfig(contact_distance=-1.0))
    with pytest.raises(ValueError, match="geometric.tolerance must be"):
        GeometricContactEstimator(params=GeometricEstimatorConfig(tolerance=-0.001))
    with pytest.raises(ValueError, match="geometric.curvature_rise must be"):
        GeometricContactEstimator(params=GeometricEstimatorConfig(curvature_rise=-0.001))
    with pytest.raises(ValueError, match="columns spanning the bumper"):
        geometric_contact(np.zeros(8), DescriptorConfig(y_min=-0.2, y_max=0.2))


def test_the_lidar_descriptor_system_gives_the_ends_it_takes_the_norms_of():
    from pydrake.perception import BaseField, Fields, PointCloud

    from drake_push.sensing.descriptor_systems import LidarDescriptor

    points = _surface(lambda y: 0.3025 + (y + 0.30) * 0.021)
    cloud = PointCloud(len(points), Fields(BaseField.kXYZs))
    cloud.mutable_xyzs()[:] = points.T
    system = LidarDescriptor(CFG)
    context = system.CreateDefaultContext()
    system.get_point_cloud_input_port().FixValue(context, cloud)
    simulator = Simulator(system, context)
    simulator.AdvanceTo(0.01)
    end_x = system.get_proximity_end_x_output_port().Eval(context)
    descriptor = system.get_descriptor_output_port().Eval(context)
    assert end_x.tolist() == pytest.approx(proximity_vectors(points.astype(np.float32), CFG).tolist())
    assert descriptor.tolist() == pytest.approx(np.abs(end_x - CFG.start_x).tolist())
    assert descriptor.tolist() == pytest.approx(
        proximity_descriptor(points.astype(np.float32), CFG).tolist())


def test_the_system_updates_at_its_period_from_the_newest_frame():
    end_x = _empty_end_x()
    end_x[8] = 0.302
    builder = DiagramBuilder()
    source = builder.AddSystem(ConstantVectorSource(end_x))
    estimator = builder.AddSystem(GeometricContactEstimator(CFG, period=0.1, offset=0.05))
    builder.Connect(source.get_output_port(), estimator.get_proximity_end_x_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = estimator.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(0.04)
    assert estimator.get_contact_output_port().Eval(context).tolist() == [0.0, 0.0]
    simulator.AdvanceTo(0.06)
    assert estimator.get_contact_output_port().Eval(context).tolist() == \
        pytest.approx([1.0, 0.125])
    assert estimator.get_contact_probabilities_output_port().Eval(context).tolist() == \
        [0.0, 1.0, 0.0]


@pytest.mark.parametrize("object_name, type_agreement, l_rmse", [("box", (0.95, 1.0), 0.02),
                                                                  ("cylinder", (0.0, 0.05), 0.03)])
def test_the_geometric_estimator_drives_a_push(object_name, type_agreement, l_rmse):
    """`systems/lidar_geometric.yaml` pushes straight on: the box's face is a line at the
    bumper's centre, the cylinder's l is as close but it reads as a line too (its
    neighbouring columns' nearest points lie within the 5 mm tolerance of its nearest)."""
    from drake_push.experiments.trial import configure, run_trial  # noqa: I001  (trial tests)
    from drake_push.station.config import load_system_config

    config = configure(load_system_config("lidar_geometric"), object_name, "mu1")
    config.trial.max_time = 10.0
    series = run_trial(config, [2.5, 0.0]).series
    truth, estimate = series["contact"], series["estimated_contact"]
    both = (truth[:, 0] > 0) & (estimate[:, 0] > 0)
    assert both.mean() > 0.9
    low, high = type_agreement  # the cylinder's point contact reads as a line: <= 5 % agree
    assert low <= np.mean(truth[:, 0] == estimate[:, 0]) <= high
    assert np.sqrt(np.mean((truth[both, 1] - estimate[both, 1]) ** 2)) <= l_rmse
    assert np.all(estimate[both, 0] == ContactType.LINE)
    assert np.all(np.isnan(series["contact_sigma"]))
