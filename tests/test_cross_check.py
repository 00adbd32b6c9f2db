"""The CPM cross-checked by the geometric estimator: the choice rule by hand, the System, the
config, and a push driven by it."""

import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_push.perception.cross_check import CrossCheckedContact, cross_checked_contact
from drake_push.sensing.tactile import ContactType

POINT, LINE, NONE = float(ContactType.POINT), float(ContactType.LINE), float(ContactType.NONE)
LEARNED_P, GEOMETRIC_P = [0.1, 0.7, 0.2], [0.0, 0.0, 1.0]


def choose(learned, geometric, sigma=0.02, max_disagreement=0.05):
    return cross_checked_contact(learned, LEARNED_P, sigma, geometric, GEOMETRIC_P,
                                 max_disagreement)


def test_the_cpm_places_the_contact_within_the_allowed_disagreement():
    contact, probabilities, sigma, used = choose([POINT, 0.14], [LINE, 0.10])
    assert used and contact.tolist() == [POINT, 0.14]
    assert probabilities.tolist() == LEARNED_P and sigma == 0.02
    # exactly at the bound still the CPM's (0.25 and 0.125 are exact in binary)
    assert choose([POINT, 0.25], [POINT, 0.125], max_disagreement=0.125)[3]


def test_a_cpm_further_off_than_allowed_gives_way_to_the_geometric_estimate():
    contact, probabilities, sigma, used = choose([POINT, -0.12], [LINE, 0.10])
    assert not used and contact.tolist() == [LINE, 0.10]
    assert probabilities.tolist() == GEOMETRIC_P and math.isnan(sigma)


def test_the_geometric_estimator_decides_whether_there_is_contact():
    # the CPM sees contact, no column is near the bumper face: no contact
    contact, _, sigma, used = choose([POINT, 0.0], [NONE, 0.0])
    assert not used and contact.tolist() == [NONE, 0.0] and math.isnan(sigma)
    # a column touches, the CPM sees none: the geometric contact
    contact, _, _, used = choose([NONE, 0.0], [POINT, -0.175])
    assert not used and contact.tolist() == [POINT, -0.175]


@pytest.mark.parametrize("bad, message", [
    (dict(max_disagreement=0.0), "cpm.max_disagreement must be a positive number"),
    (dict(learned=[POINT, math.nan]), "learned_contact must be two finite numbers"),
    (dict(geometric=[POINT]), "geometric_contact must be two finite numbers"),
])
def test_bad_input_is_named(bad, message):
    args = dict(learned=[POINT, 0.0], geometric=[POINT, 0.0]) | bad
    with pytest.raises(ValueError, match=message):
        choose(**args)


def test_the_system_computes_its_outputs_from_its_inputs():
    builder = DiagramBuilder()
    check = builder.AddSystem(CrossCheckedContact(0.05))
    for name, value in (("learned_contact", [POINT, -0.12]), ("learned_probabilities", LEARNED_P),
                        ("learned_sigma", [0.03]), ("geometric_contact", [LINE, 0.10]),
                        ("geometric_probabilities", GEOMETRIC_P)):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), check.GetInputPort(name))
    diagram = builder.Build()
    context = check.GetMyContextFromRoot(diagram.CreateDefaultContext())
    assert check.get_contact_output_port().Eval(context).tolist() == [LINE, 0.10]
    assert check.get_contact_probabilities_output_port().Eval(context).tolist() == GEOMETRIC_P
    assert math.isnan(check.get_contact_sigma_output_port().Eval(context)[0])
    assert check.get_learned_used_output_port().Eval(context).tolist() == [0.0]
    with pytest.raises(ValueError, match="cpm.max_disagreement"):
        CrossCheckedContact(-0.01)


def test_the_config_names_a_bad_disagreement_and_refuses_the_sigma_stop():
    from drake_push.station.builder import build_system
    from drake_push.station.config import load_system_config

    config = load_system_config("lidar_cross_checked")
    assert (config.cpm.estimator, config.cpm.uses_model) == ("cross_checked", True)
    config.cpm.max_disagreement = -0.05
    with pytest.raises(ValueError, match="cpm.max_disagreement must be a positive number"):
        config.validate()
    config = load_system_config("lidar_cross_checked")
    config.rps.uncertainty.enabled = True
    with pytest.raises(ValueError, match="'cross_checked', which estimates no σ_l"):
        build_system(config, [1.0, 0.0])


def test_the_cross_checked_cpm_drives_a_push_and_records_both_estimates():
    """The paper box pushed straight on: once the CPM's window is full (20 frames, 2 s; before,
    it sees no contact and the geometric estimate drives) its l agrees with the geometric
    estimator's within 5 cm nearly all the time, so it drives, and where it drives the estimate
    is its own; where it does not, the estimate is the geometric one (a column centre)."""
    from drake_push.experiments.trial import configure, run_trial
    from drake_push.station.config import load_system_config

    config = configure(load_system_config("lidar_cross_checked"), "box", "mu1")
    config.trial.max_time = 10.0
    series = run_trial(config, [2.5, 0.0]).series
    truth, estimate = series["contact"], series["estimated_contact"]
    learned, used = series["learned_contact"], series["learned_used"]
    touching = estimate[:, 0] > 0
    assert touching.mean() > 0.8 and (truth[touching, 0] > 0).mean() > 0.95
    assert not np.any(used[series["time"] < 1.9])  # the CPM's window is not full yet
    assert used[touching & (series["time"] > 2.5)].mean() > 0.9
    np.testing.assert_array_equal(estimate[used > 0], learned[used > 0])
    columns = -0.30 + 0.05 * np.arange(25) / 2  # column centres and boundaries (lines)
    geometric = estimate[(used == 0) & touching, 1]
    assert np.all(np.min(np.abs(geometric[:, None] - columns[None]), axis=1) < 1e-9)
    both = touching & (truth[:, 0] > 0)
    assert np.sqrt(np.mean((truth[both, 1] - estimate[both, 1]) ** 2)) <= 0.03
