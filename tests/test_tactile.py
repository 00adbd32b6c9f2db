import numpy as np
import pytest

from drake_push.experiments.executors import run_spec
from drake_push.experiments.spec import TrialSpec
from drake_push.sensing.tactile import (
    ContactPatch,
    ContactType,
    TactileSkinConfig,
    binned_forces,
    classify_profile,
    filter_and_classify,
    force_weighted_centre,
)
from drake_push.sim.world import ObjectPlacement, WorldConfig
from sim_helpers import constant_push


def patch(*polygons):
    """Polygons as (y_low, y_high, force); the centroid is the middle of the range."""
    y_low, y_high, force = (np.array(v, dtype=float) for v in zip(*polygons))
    return ContactPatch(y_low=y_low, y_high=y_high, y_centroid=0.5 * (y_low + y_high),
                        force=force)


def profile(*regions, bins=120):
    """A density profile (N/m) on `bins` equal bins of the 0.60 m bumper: `regions` are
    (first bin, last bin, density) set in that order."""
    density = np.zeros(bins)
    for first, last, value in regions:
        density[first:last + 1] = value
    return density


def test_profile_below_the_threshold_is_no_contact():
    assert classify_profile(np.zeros(120), 20.0) == (ContactType.NONE, 0.0)
    assert classify_profile(profile((50, 60, 19.9)), 20.0) == (ContactType.NONE, 0.0)


def test_narrow_region_is_a_point_at_its_density_weighted_mean():
    # 5 mm bins, bin i centred at -0.3 + 0.005 (i + 0.5): bins 80..83 (y 0.100..0.120) at
    # 100 N/m and 84..86 at 300 N/m. A crossing of 20 N/m towards a zero neighbour lies
    # (d - 20)/d of a bin outside the outer centre: [0.1025 - 0.004, 0.1325 + 0.00467], 3.9 cm
    # < 5 cm → a point.
    density = profile((80, 83, 100.0), (84, 86, 300.0))
    kind, l = classify_profile(density, 20.0)
    centres = -0.3 + 0.005 * (np.arange(120) + 0.5)
    assert kind == ContactType.POINT
    assert l == pytest.approx(np.dot(density, centres) / density.sum())


def test_wide_region_is_a_line_at_the_mean_of_its_threshold_crossings():
    # Bins 20..71 at 100 N/m: centres -0.1975 .. 0.0575; the 20 N/m crossings are 0.8 bins
    # outside: -0.2015 and 0.0615 → l = -0.07, whatever the density inside.
    density = profile((20, 71, 100.0), (30, 40, 500.0))
    kind, l = classify_profile(density, 20.0)
    assert kind == ContactType.LINE
    assert l == pytest.approx(0.5 * (-0.2015 + 0.0615))


def test_force_weighted_centre_of_the_touched_bins():
    # The line of the test above: bins 20..71 at 100 N/m with 30..40 at 500 N/m. Its label is
    # -0.07 m (the crossings' mean); the force-weighted centre leans to the heavy bins: bin i is
    # centred at -0.2975 + 0.005 i (bins 20..71 average -0.07, bins 30..40 -0.1225), so the
    # centre is (100 · 52 · -0.07 + 400 · 11 · -0.1225) / (100 · 52 + 400 · 11) = -0.09406 m.
    density = profile((20, 71, 100.0), (30, 40, 500.0))
    touched = density >= 20.0
    assert force_weighted_centre(density, touched) == pytest.approx(
        (100 * 52 * -0.07 + 400 * 11 * -0.1225) / 9600)
    # only touched bins count, and nothing touched is NaN
    assert force_weighted_centre(density, touched & (np.arange(120) >= 41)) == pytest.approx(
        np.mean(-0.2975 + 0.005 * np.arange(41, 72)))
    assert np.isnan(force_weighted_centre(density, np.zeros(120, bool)))
    # for a point it is the label's l
    point = profile((80, 83, 100.0), (84, 86, 300.0))
    assert force_weighted_centre(point, point >= 20.0) == pytest.approx(
        classify_profile(point, 20.0)[1])


def test_boundary_moves_continuously_with_the_density():
    # The crossing between a 100 N/m bin and its neighbour at d < 20 lies (100 - 20)/(100 - d)
    # of a bin out: raising d from 0 to 15 moves the lower boundary 0.80 → 0.94 of a bin out,
    # smoothly, instead of jumping a whole bin.
    base = profile((20, 71, 100.0))
    ls = []
    for d in (0.0, 5.0, 10.0, 15.0):
        density = base.copy()
        density[19] = d
        ls.append(classify_profile(density, 20.0)[1])
    steps = np.diff(ls)
    assert np.all(steps < 0) and np.all(np.abs(steps) < 0.005 / 2)


def test_two_regions_more_than_5cm_apart_are_a_line():
    # Bins 60..61 and 74..75 (centres 0.0025..0.0075 and 0.0725..0.0775), crossings 0.9 bins
    # out: 8.4 cm overall → a line at the mean of the outer crossings.
    kind, l = classify_profile(profile((60, 61, 200.0), (74, 75, 200.0)), 20.0)
    assert kind == ContactType.LINE
    assert l == pytest.approx(0.5 * ((0.0025 - 0.0045) + (0.0775 + 0.0045)))


def test_region_at_the_bumper_end_is_bounded_by_the_end():
    kind, l = classify_profile(profile((0, 19, 100.0)), 20.0)
    assert kind == ContactType.LINE
    assert l == pytest.approx(0.5 * (-0.3 + (-0.2025 + 0.004)))


def test_per_bin_thresholds_move_the_crossing():
    # Bins 20..71 at 100 N/m and 72..79 at 10 N/m. At 20 N/m everywhere the upper crossing is
    # 80/90 of a bin past bin 71's centre 0.0575; with 5 N/m on bins 72..80 the region runs to the
    # sign change of density - threshold from +5 (bin 79) to -5 (bin 80): half a bin out.
    density = profile((20, 71, 100.0), (72, 79, 10.0))
    assert classify_profile(density, 20.0)[1] == pytest.approx(
        0.5 * (-0.2015 + 0.0575 + 0.005 * 80 / 90))
    threshold = np.full(120, 20.0)
    threshold[72:81] = 5.0
    kind, l = classify_profile(density, threshold)
    assert kind == ContactType.LINE
    assert l == pytest.approx(0.5 * (-0.2015 + (0.0975 + 0.0025)))


def test_hysteresis_keeps_a_fading_end_of_a_line_touched():
    # A line over bins 20..71 at 1000 N/m with its left end (bins 60..71) fading to 15 N/m:
    # the threshold is 2 % of the peak, 20 N/m. Without hysteresis the end drops out (the
    # line shrinks to bins 20..59); released at a quarter (5 N/m) it stays touched.
    loaded = profile((20, 71, 1000.0))
    fading = profile((20, 59, 1000.0), (60, 71, 15.0))
    for release, upper in ((1.0, 59), (0.25, 71)):
        config = TactileSkinConfig(filter_time_constant=0.0, release_fraction=release)
        prof, touched, kind, l = filter_and_classify(config, np.zeros(120),
                                                     np.zeros(120, bool), loaded)
        assert kind == ContactType.LINE and touched[20:72].all() and not touched[72:].any()
        prof, touched, kind, l = filter_and_classify(config, prof, touched, fading)
        assert touched.nonzero()[0].max() == upper
    # A bin never touched must still reach the full threshold: 15 N/m elsewhere stays out.
    config = TactileSkinConfig(filter_time_constant=0.0, release_fraction=0.25)
    _, touched, _, _ = filter_and_classify(config, loaded, loaded > 0, fading + profile(
        (90, 95, 15.0)))
    assert not touched[90:96].any()


def test_binned_forces_share_polygon_force_by_overlap():
    # Taxels are 5 cm from y = -0.30: taxel 6 = [0.00, 0.05), taxel 7 = [0.05, 0.10).
    # A 4 N polygon over [0.03, 0.07] puts 2 N on each; a 1 N polygon within taxel 0.
    forces = binned_forces(patch((0.03, 0.07, 4.0), (-0.29, -0.28, 1.0)), 0.05)
    expected = np.zeros(12)
    expected[[6, 7, 0]] = [2.0, 2.0, 1.0]
    np.testing.assert_allclose(forces, expected, atol=1e-12)
    fine = binned_forces(patch((0.03, 0.07, 4.0)), 0.005)
    assert fine.sum() == pytest.approx(4.0)
    np.testing.assert_allclose(fine[66:74], 0.5)


def _plain_binned_forces(patch, bin_size):
    """binned_forces as first written: every range clipped to the bumper, every bin computed."""
    count = int(round(0.6 / bin_size))
    edges = -0.3 + bin_size * np.arange(count + 1)
    low = np.clip(patch.y_low, edges[0], edges[-1])[:, None]
    high = np.clip(patch.y_high, edges[0], edges[-1])[:, None]
    overlap = np.clip(np.minimum(high, edges[1:]) - np.maximum(low, edges[:-1]), 0.0, None)
    span = overlap.sum(axis=1, keepdims=True)
    share = np.divide(overlap, span, out=np.zeros_like(overlap), where=span > 0)
    return patch.force @ share


def test_binned_forces_are_the_plain_formula_to_the_bit():
    # The skin's labels, and so a trial's trajectory, depend on the profile to the last bit.
    rng = np.random.default_rng(0)
    for case in range(300):
        n = int(rng.integers(0, 50))
        centre = rng.uniform(-0.45, 0.45, n)
        half = rng.choice([0.0, 1e-4, 0.003, 0.01, 0.3], n) * rng.uniform(0, 1, n)
        low = np.round(centre - half, 3) if case % 3 == 0 else centre - half  # on bin edges
        polygons = ContactPatch(y_low=low, y_high=centre + half, y_centroid=centre,
                                force=rng.uniform(-1.0, 50.0, n))
        for size in (0.005, 0.05):
            assert (binned_forces(polygons, size).tobytes()
                    == _plain_binned_forces(polygons, size).tobytes())


def test_filter_gain_is_the_first_order_step_response():
    config = TactileSkinConfig(period=0.1, filter_time_constant=0.3)
    assert config.filter_gain == pytest.approx(1 - np.exp(-1 / 3))
    assert TactileSkinConfig(filter_time_constant=0.0).filter_gain == 1.0
    assert TactileSkinConfig().num_profile_bins == 120


def test_config_validation():
    with pytest.raises(ValueError, match="tactile.taxel_size must divide the bumper width"):
        TactileSkinConfig(taxel_size=0.07).validate()
    with pytest.raises(ValueError, match="tactile.period must be a positive number"):
        TactileSkinConfig(period=0.0).validate()
    assert TactileSkinConfig().num_taxels == 12
    with pytest.raises(ValueError, match="tactile.filter_time_constant must be a number >= 0"):
        TactileSkinConfig(filter_time_constant=-0.1).validate()
    with pytest.raises(ValueError, match="tactile.profile_resolution must divide"):
        TactileSkinConfig(profile_resolution=0.007).validate()
    with pytest.raises(ValueError, match="tactile.density_threshold must be a positive"):
        TactileSkinConfig(density_threshold=0.0).validate()
    with pytest.raises(ValueError, match=r"tactile.release_fraction must be a fraction in \(0, 1\]"):
        TactileSkinConfig(release_fraction=0.0).validate()
    with pytest.raises(ValueError, match="tactile.profile_resolution must divide tactile.taxel"):
        TactileSkinConfig(profile_resolution=0.04).validate()  # 15 bins for 12 taxels


def test_taxel_forces_are_the_sums_of_their_profile_bins():
    # The skin sums each taxel's 10 bins of 5 mm: the same as binning at 5 cm directly.
    polygons = patch((0.03, 0.07, 4.0), (-0.29, -0.21, 1.0), (0.11, 0.1137, 2.5))
    fine = binned_forces(polygons, 0.005)
    np.testing.assert_allclose(fine.reshape(12, -1).sum(axis=1), binned_forces(polygons, 0.05),
                               atol=1e-12)


def sampled_labels(object_name, yaw_deg=0.0, world_velocity=(0.05, 0.0, 0.0), seconds=12.0,
                   skin_config=None):
    simulator, world, skin = constant_push(
        WorldConfig(object=object_name, placement=ObjectPlacement(yaw_deg=yaw_deg)),
        world_velocity, skin_config)
    root = simulator.get_context()
    skin_context = skin.GetMyContextFromRoot(root)
    plant_context = world.plant.GetMyContextFromRoot(root)
    labels, point_pairs = [], 0
    for k in range(int(seconds / 0.1)):
        simulator.AdvanceTo(0.1 * (k + 1))
        contact = skin.get_contact_output_port().Eval(skin_context)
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


def test_cylinder_sliding_along_the_bumper_stays_a_point():
    # The base slides sideways at 3 cm/s while pushing, so the contact runs along the bumper.
    # The default filter and threshold keep it a point, with hysteresis too; a 0.3 s filter
    # leaves a trail wider than 5 cm behind it and reads a line most of the time.
    sliding = (0.05, 0.03, 0.0)
    for config in (None, TactileSkinConfig(release_fraction=0.25)):
        labels = sampled_labels("cylinder", world_velocity=sliding, seconds=10.0,
                                skin_config=config)
        assert np.mean(labels[:, 0] == ContactType.POINT) >= 0.95
    slow = sampled_labels("cylinder", world_velocity=sliding, seconds=10.0,
                          skin_config=TactileSkinConfig(filter_time_constant=0.3))
    assert np.mean(slow[:, 0] == ContactType.POINT) < 0.5


def test_face_on_box_line_spans_the_box_face():
    # The 0.40 m face centred at y = 0: the line's boundaries give l = 0 and every taxel that
    # the face covers (taxels 2..9 for y in [-0.2, 0.2]) carries force.
    simulator, world, skin = constant_push(WorldConfig(object="box"))
    simulator.AdvanceTo(3.0)
    context = skin.GetMyContextFromRoot(simulator.get_context())
    forces = skin.get_taxels_output_port().Eval(context)
    assert skin.get_contact_output_port().Eval(context)[0] == ContactType.LINE
    assert np.all(forces[2:10] > 1.0) and np.all(forces[[0, 1, 10, 11]] < 1e-3)
    assert forces.sum() == pytest.approx(skin.get_normal_force_output_port().Eval(context)[0])


def test_filtered_skin_steadies_the_rocking_non_uniform_box_label():
    """The non-uniform box rocks on the compliant bumper in this push: with the raw rule its
    line label jumps by > 5 cm in about 80 % of consecutive samples over the first 40 s, the
    default filter and threshold halve that (39 %) and hysteresis (release at a quarter of the
    threshold) brings it to about 30 %. The skin's continuous truth, the force-weighted centre
    (`contact_centre`), swings more than the label here."""

    raw = (("tactile.filter_time_constant", 0.0), ("tactile.density_threshold", 1e-9),
           ("tactile.relative_threshold", 0.0))
    fractions = {}
    for name, overrides in (("raw", raw), ("default", ()),
                            ("hysteresis", (("tactile.release_fraction", 0.25),))):
        spec = TrialSpec("tactile", "nonuniform_box", "mu2", (3.0, 3.0), 0,
                         overrides + (("trial.max_time", 40.0),))
        series = run_spec(spec).series
        contact = series["contact"]
        l = contact[contact[:, 0] > 0, 1]
        assert len(l) > 300
        fractions[name] = np.mean(np.abs(np.diff(l)) > 0.05)
        if name == "default":
            # The continuous truth is there exactly where the label has contact and is the
            # label's l at each point contact. It does not steady this rocking, it follows it:
            # the centre of pressure swings between the face's ends, jumping by > 5 cm in about
            # 59 % of the samples against the label's 39 % (models/README.md, "The training
            # target").
            centre = series["contact_centre"]
            assert np.array_equal(np.isfinite(centre), contact[:, 0] > 0)
            points = contact[:, 0] == ContactType.POINT
            np.testing.assert_allclose(centre[points], contact[points, 1], atol=1e-12)
            fractions["centre"] = np.mean(np.abs(np.diff(centre[contact[:, 0] > 0])) > 0.05)
    assert fractions["raw"] > 0.6
    assert fractions["default"] < 0.5 * fractions["raw"]
    assert fractions["hysteresis"] < 0.85 * fractions["default"]
    assert fractions["centre"] > fractions["default"]


def test_profile_threshold_must_be_positive():
    with pytest.raises(ValueError, match="contact threshold must be a positive density"):
        classify_profile(np.zeros(120), 0.0)
