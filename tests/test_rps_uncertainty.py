"""The uncertainty-aware RPS option (drake_push.control.uncertainty): the stop on ‖d̂‖ + k·σ_l,
the slow-down and the hold, as plain functions and in the controller, computed by hand."""

import dataclasses
import math

import numpy as np
import pytest
import torch  # noqa: E402  (conftest imports pydrake first)

from drake_push.control.rps import ReactivePushingController, RpsMode, RpsParams, rps_twist
from drake_push.control.uncertainty import (
    SigmaThresholds,
    StopRule,
    next_progress,
    UncertaintyAwareParams,
    should_stop,
    speed_scale,
    stop_distance,
)
from drake_push.sensing.tactile_profile import ContactType

ON = UncertaintyAwareParams(enabled=True, k_sigma=1.0, slow_sigma=0.03, hold_sigma=0.10)


def test_stop_distance_adds_k_sigma_and_never_stops_on_a_non_finite_sigma():
    assert stop_distance(0.03, 0.01, ON) == pytest.approx(0.04)
    assert stop_distance(0.03, 0.01, dataclasses.replace(ON, k_sigma=2.0)) == pytest.approx(0.05)
    assert stop_distance(0.03, 0.01, dataclasses.replace(ON, k_sigma=0.0)) == 0.03
    assert stop_distance(0.0, math.nan, ON) == math.inf
    assert stop_distance(0.0, math.inf, ON) == math.inf


@pytest.mark.parametrize("sigma, scale", [(0.0, 1.0), (0.03, 1.0), (0.06, 0.5), (0.10, 0.3),
                                          (0.1001, 0.0), (math.nan, 0.0), (math.inf, 0.0)])
def test_speed_scale(sigma, scale):
    assert speed_scale(sigma, ON) == pytest.approx(scale)


@pytest.mark.parametrize("field, value, message", [
    ("k_sigma", -1.0, "k_sigma must be a number >= 0"),
    ("slow_sigma", 0.0, "slow_sigma must be a positive number"),
    ("hold_sigma", 0.02, r"hold_sigma \(0.02\) must exceed slow_sigma"),
    ("enabled", 1, "enabled must be true or false")])
def test_bad_parameters_are_named(field, value, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(RpsParams(), uncertainty=dataclasses.replace(ON, **{field: value})
                            ).validate()


def test_the_paper_stop_margin_and_closest_approach_by_hand():
    paper, margin = StopRule(), StopRule(margin=0.02)
    closest = StopRule(closest_approach=True, rise=0.002)
    assert should_stop(0.049, np.inf, 0.05, paper) and not should_stop(0.051, 0.0, 0.05, paper)
    assert should_stop(0.029, np.inf, 0.05, margin) and not should_stop(0.031, np.inf, 0.05, margin)
    # Inside d_succ and 3 mm past the closest approach (0.040 m): stop; 1 mm past: not yet.
    assert should_stop(0.043, 0.040, 0.05, dataclasses.replace(closest, margin=0.03))
    assert not should_stop(0.041, 0.040, 0.05, dataclasses.replace(closest, margin=0.03))
    # Past the closest approach but outside d_succ: push on.
    assert not should_stop(0.06, 0.04, 0.05, closest)
    # With σ: k·σ adds to the margin; a σ the CPM disowns never stops, even past the closest.
    assert should_stop(0.02, np.inf, 0.05, margin, sigma=0.009, uncertainty=ON)
    assert not should_stop(0.02, np.inf, 0.05, margin, sigma=0.011, uncertainty=ON)
    assert not should_stop(0.045, 0.03, 0.05, closest, sigma=math.nan, uncertainty=ON)
    with pytest.raises(ValueError, match="rps.stop.margin must be a number >= 0"):
        RpsParams(stop=StopRule(margin=-0.01)).validate()


def test_the_margin_by_estimated_contact_type_by_hand():
    """point_margin applies only while the estimate says point (type 1); None keeps `margin`."""
    rule = StopRule(margin=0.025, point_margin=0.01)
    assert rule.margin_for(1) == 0.01 and rule.margin_for(2) == 0.025
    assert StopRule(margin=0.025).margin_for(1) == 0.025
    # 3.5 cm from the target: 3.5 + 1 < 5 stops a point, 3.5 + 2.5 > 5 keeps a line pushing.
    assert should_stop(0.035, np.inf, 0.05, rule, contact_type=1)
    assert not should_stop(0.035, np.inf, 0.05, rule, contact_type=2)
    assert not should_stop(0.035, np.inf, 0.05, StopRule(margin=0.025), contact_type=1)
    with pytest.raises(ValueError, match="rps.stop.point_margin must be a number >= 0"):
        StopRule(point_margin=-0.01).validate()


def test_the_controller_stops_a_point_contact_sooner_than_a_line():
    """The same pose 3.5 cm from the target: STOP with the estimate [point, 0], NORMAL with
    [line, 0], under margin 2.5 cm and point_margin 1 cm."""
    modes = {}
    for contact_type in (1, 2):
        system = ReactivePushingController(
            RpsParams(stop=StopRule(margin=0.025, point_margin=0.01)))
        context = system.CreateDefaultContext()
        system.get_contact_input_port().FixValue(context, [contact_type, 0.0])
        system.get_target_input_port().FixValue(context, [0.335, 0.0])   # p_C at x = 0.30
        system.get_base_pose_input_port().FixValue(context, [0.0, 0.0, 0.0])
        update = system.EvalUniquePeriodicDiscreteUpdate(context)
        modes[contact_type] = RpsMode(int(update.get_vector(1).GetAtIndex(0)))
    assert modes == {1: RpsMode.STOP, 2: RpsMode.NORMAL}


def test_the_controller_stops_at_its_closest_approach():
    """The target 4.5 cm ahead of the contact point, then the point slides past it: with a 3 cm
    margin the paper's rule is not met, the closest approach is."""
    params = RpsParams(stop=StopRule(margin=0.03, closest_approach=True))
    system = ReactivePushingController(params)
    context = system.CreateDefaultContext()
    system.get_contact_input_port().FixValue(context, [1, 0.0])
    system.get_target_input_port().FixValue(context, [0.345, 0.0])
    modes = []
    for x in (0.0, 0.003, 0.010):   # ‖d̂‖ = 0.045, 0.042, 0.035: still approaching
        system.get_base_pose_input_port().FixValue(context, [x, 0.0, 0.0])
        update = system.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(update)
        modes.append(RpsMode(int(update.get_vector(1).GetAtIndex(0))))
    system.get_base_pose_input_port().FixValue(context, [0.013, 0.05, 0.0])  # slid sideways
    update = system.EvalUniquePeriodicDiscreteUpdate(context)  # ‖d̂‖ ≈ 0.061: outside d_succ
    context.SetDiscreteState(update)
    modes.append(RpsMode(int(update.get_vector(1).GetAtIndex(0))))
    system.get_base_pose_input_port().FixValue(context, [0.013, 0.02, 0.0])   # ‖d̂‖ ≈ 0.038
    update = system.EvalUniquePeriodicDiscreteUpdate(context)
    modes.append(RpsMode(int(update.get_vector(1).GetAtIndex(0))))
    assert modes == [RpsMode.NORMAL] * 4 + [RpsMode.STOP]


def test_progress_and_the_stall_rule_by_hand():
    assert next_progress(0.040, (math.inf, 0.0), 3.0, 0.002) == (0.040, 3.0)   # first update
    assert next_progress(0.0385, (0.040, 3.0), 4.0, 0.002) == (0.040, 3.0)     # fell 1.5 mm
    assert next_progress(0.0379, (0.040, 3.0), 5.0, 0.002) == (0.0379, 5.0)    # fell 2.1 mm
    stall = StopRule(stall_time=10.0)
    # at 1.5 cm with σ_l = 8.9 cm: the k·σ rule cannot fire; the stall rule fires after 10 s
    assert not should_stop(0.015, 0.015, 0.05, stall, 0.089, ON, stalled_for=9.9)
    assert should_stop(0.015, 0.015, 0.05, stall, 0.089, ON, stalled_for=10.0)
    assert not should_stop(0.051, 0.015, 0.05, stall, 0.089, ON, stalled_for=100.0)  # outside
    assert not should_stop(0.015, 0.015, 0.05, StopRule(), 0.089, ON, stalled_for=100.0)
    assert not should_stop(0.015, 0.015, 0.05, stall, 0.2, ON, stalled_for=100.0)   # holding
    with pytest.raises(ValueError, match="rps.stop.stall_time must be a number >= 0"):
        StopRule(stall_time=-1.0).validate()


def test_the_controller_stops_when_its_push_stalls_at_the_target():
    """Creeping at 1.5 cm from the target with σ_l = 8 cm, never closer: STOP 10 s after the
    last progress with stall_time = 10 s, never without it."""
    modes = {}
    for stall_time in (0.0, 10.0):
        params = RpsParams(stop=StopRule(closest_approach=True, stall_time=stall_time),
                           uncertainty=ON)
        system = ReactivePushingController(params)
        context = system.CreateDefaultContext()
        system.get_contact_input_port().FixValue(context, [1, 0.0])
        system.get_target_input_port().FixValue(context, [0.315, 0.0])   # ‖d̂‖ = 1.5 cm
        system.get_base_pose_input_port().FixValue(context, [0.0, 0.0, 0.0])
        system.get_contact_sigma_input_port().FixValue(context, [0.08])
        seen = []
        for step in range(120):                  # 12 s at the 10 Hz control period
            context.SetTime(0.1 * step)
            update = system.EvalUniquePeriodicDiscreteUpdate(context)
            context.SetDiscreteState(update)
            seen.append(RpsMode(int(update.get_vector(1).GetAtIndex(0))))
        modes[stall_time] = seen
    assert RpsMode.STOP not in modes[0.0]
    first_stop = modes[10.0].index(RpsMode.STOP)
    assert first_stop == 100                     # t = 10.0 s after the first update at t = 0


def _controller(contact, pose, target, sigma, uncertainty=ON):
    system = ReactivePushingController(RpsParams(uncertainty=uncertainty))
    context = system.CreateDefaultContext()
    system.get_contact_input_port().FixValue(context, contact)
    system.get_base_pose_input_port().FixValue(context, pose)
    system.get_target_input_port().FixValue(context, target)
    system.get_contact_sigma_input_port().FixValue(context, [sigma])
    update = system.EvalUniquePeriodicDiscreteUpdate(context)
    return update.get_vector(0).value(), RpsMode(int(update.get_vector(1).GetAtIndex(0)))


def test_the_sigma_port_exists_only_when_enabled():
    assert ReactivePushingController(RpsParams()).get_contact_sigma_input_port() is None
    assert ReactivePushingController(RpsParams()).num_input_ports() == 3
    assert ReactivePushingController(RpsParams(uncertainty=ON)).num_input_ports() == 4


def test_a_sure_estimate_within_d_succ_stops_and_an_unsure_one_pushes_on():
    # Contact point at x = 0.30 (l = 0, base at the origin facing +x), target 4 cm ahead.
    twist, mode = _controller([1, 0.0], [0, 0, 0], [0.34, 0.0], sigma=0.005)
    assert mode == RpsMode.STOP and not twist.any()           # 0.04 + 0.005 < 0.05
    twist, mode = _controller([1, 0.0], [0, 0, 0], [0.34, 0.0], sigma=0.02)
    assert mode == RpsMode.NORMAL                                # 0.04 + 0.02 > 0.05
    # v* = K_v ‖d‖ = 0.1 × 0.04 straight ahead (a_r = 0 within d_th), σ below slow_sigma.
    np.testing.assert_allclose(twist, [0.004, 0.0, 0.0], atol=1e-15)


def test_a_large_sigma_slows_the_push_and_an_out_of_range_one_holds_it():
    law = rps_twist([0, 0, 0], 0.05, [3.0, 1.0], RpsMode.NORMAL, RpsParams())
    twist, mode = _controller([1, 0.05], [0, 0, 0], [3.0, 1.0], sigma=0.06)
    assert mode == RpsMode.NORMAL
    np.testing.assert_allclose(twist, 0.5 * law, rtol=1e-12)   # 0.03 / 0.06
    for sigma in (0.2, math.nan):
        twist, mode = _controller([1, 0.05], [0, 0, 0], [3.0, 1.0], sigma=sigma)
        assert mode == RpsMode.NORMAL and not twist.any()


BY_TYPE = dataclasses.replace(ON, point=SigmaThresholds(k_sigma=0.5, slow_sigma=0.06,
                                                        hold_sigma=0.20))


def test_the_sigma_settings_by_estimated_contact_type_by_hand():
    """`point` applies only while the estimate says point (type 1); a line keeps the others."""
    assert BY_TYPE.for_type(ContactType.POINT) is BY_TYPE.point
    assert BY_TYPE.for_type(ContactType.LINE) is BY_TYPE and ON.for_type(ContactType.POINT) is ON
    # 3.9 cm out with σ_l = 2 cm: 0.039 + 0.5·0.02 < 0.05 stops a point, + 1.0·0.02 not a line
    assert should_stop(0.039, np.inf, 0.05, StopRule(), 0.02, BY_TYPE, contact_type=1)
    assert not should_stop(0.039, np.inf, 0.05, StopRule(), 0.02, BY_TYPE, contact_type=2)
    # σ_l = 0.15 m holds a line (above 0.10) and only slows a point (0.06 / 0.15)
    assert speed_scale(0.15, BY_TYPE.for_type(2)) == 0.0
    assert speed_scale(0.15, BY_TYPE.for_type(1)) == pytest.approx(0.4)
    with pytest.raises(ValueError, match=r"rps.uncertainty.point.hold_sigma \(0.05\) must "
                                         r"exceed slow_sigma"):
        dataclasses.replace(BY_TYPE, point=SigmaThresholds(slow_sigma=0.06, hold_sigma=0.05)
                            ).validate()
    with pytest.raises(ValueError, match="rps.uncertainty.point.k_sigma must be a number >= 0"):
        dataclasses.replace(BY_TYPE, point=SigmaThresholds(k_sigma=-1.0)).validate()


def test_the_controller_slows_a_point_and_holds_a_line_on_the_same_sigma():
    law = rps_twist([0, 0, 0], 0.05, [3.0, 1.0], RpsMode.NORMAL, RpsParams())
    twist, _ = _controller([1, 0.05], [0, 0, 0], [3.0, 1.0], sigma=0.15, uncertainty=BY_TYPE)
    np.testing.assert_allclose(twist, 0.4 * law, rtol=1e-12)   # a point: 0.06 / 0.15
    twist, mode = _controller([2, 0.05], [0, 0, 0], [3.0, 1.0], sigma=0.15, uncertainty=BY_TYPE)
    assert mode == RpsMode.NORMAL and not twist.any()          # a line: above hold_sigma
    # 4 cm from the target with σ_l = 1.5 cm: 0.04 + 0.5·0.015 < 0.05 stops a point only
    assert _controller([1, 0.0], [0, 0, 0], [0.34, 0.0], 0.015, BY_TYPE)[1] == RpsMode.STOP
    assert _controller([2, 0.0], [0, 0, 0], [0.34, 0.0], 0.015, BY_TYPE)[1] == RpsMode.NORMAL


def test_without_contact_sigma_does_not_matter():
    for sigma in (0.0, 0.5, math.nan):
        twist, mode = _controller([0, 0.0], [0, 0, 0], [3.0, 1.0], sigma=sigma)
        assert mode == RpsMode.APPROACH
        np.testing.assert_allclose(twist, [0.01, 0.0, 0.0])


def test_the_station_refuses_the_option_without_a_cpm_that_has_uncertainty():
    from drake_push.station.builder import build_system  # noqa: I001  (plant-building tests)
    from drake_push.station.config import load_system_config
    from drake_push.station.overrides import apply_overrides

    on = [("rps.uncertainty.enabled", True)]
    with pytest.raises(ValueError, match="needs a CPM with uncertainty .* contact source is "
                                         "'tactile'"):
        build_system(apply_overrides(load_system_config("tactile"), on), [2.0, 0.0])
    with pytest.raises(ValueError, match=r"the model in '.*models/cpm' was trained without it"):
        build_system(apply_overrides(load_system_config("lidar"), on), [2.0, 0.0])


def test_the_shipped_cpm_reports_sigma_as_nan():
    from drake_push.station.builder import build_system  # noqa: I001  (plant-building tests)
    from drake_push.station.config import load_system_config

    system = build_system(load_system_config("lidar"), [2.0, 0.0])
    assert not system.cpm.has_uncertainty
    context = system.diagram.CreateDefaultContext()
    assert math.isnan(system.diagram.GetOutputPort("contact_sigma").Eval(context)[0])


def test_conditions_name_the_estimator_and_stop_variants():
    from drake_push.experiments.paper import condition_name, variant_name  # noqa: I001

    assert condition_name(variant_name("lidar"), "NT") == "LiDAR NT"
    assert condition_name(variant_name("lidar", stop_rule=True), "TT") == "LiDAR delivery TT"
    assert condition_name(variant_name("rgbd", "learned", True, True), "NT") == \
        "RGB-D delivery σ-stop NT"
    assert condition_name(variant_name("lidar", "geometric"), "NT") == "LiDAR geometric NT"
    assert condition_name("lidar_delivery", "NT") == "LiDAR delivery NT"   # a shipped system


def test_the_delivery_system_differs_from_lidar_in_its_stop_heading_realignment_and_model():
    from drake_push.resources import data_dir
    from drake_push.station.config import load_system_config  # noqa: I001

    delivery, lidar = load_system_config("lidar_delivery"), load_system_config("lidar")
    # 2.5 cm inside the target, 1 cm while the estimate says the contact is a point
    assert delivery.rps.stop == StopRule(margin=0.025, point_margin=0.01, closest_approach=True)
    assert (delivery.rps.stop.margin_for(ContactType.LINE),
            delivery.rps.stop.margin_for(ContactType.POINT)) == (0.025, 0.01)
    # the heading measured to 10 cm beyond the target (rps.heading_lookahead)
    assert delivery.rps.heading_lookahead == 0.1 and lidar.rps.heading_lookahead == 0.0
    # no realignment within 15 cm of the target, as the skin's tactile_family
    assert delivery.rps.realign_min_distance == 0.15 == \
        load_system_config("tactile_family").rps.realign_min_distance
    assert lidar.rps.realign_min_distance == 0.0
    assert dataclasses.replace(delivery.rps, stop=StopRule(), heading_lookahead=0.0,
                               realign_min_distance=0.0) == lidar.rps
    # the CPM trained on its own pushes (models/cpm_dagger), shipped beside the paper's models/cpm
    assert delivery.cpm.resolved_model_dir() == data_dir("models") / "cpm_dagger"
    assert dataclasses.replace(delivery.cpm, model_dir="") == lidar.cpm
    assert delivery.contact_source == lidar.contact_source


def test_the_sigma_system_ships_a_model_with_sigma_and_every_rule_on():
    from drake_push.resources import data_dir
    from drake_push.station.builder import build_system  # noqa: I001  (plant-building tests)
    from drake_push.station.config import load_system_config

    config = load_system_config("lidar_sigma")
    assert config.cpm.resolved_model_dir() == data_dir("models") / "cpm_dagger_sigma"
    assert config.rps.stop == StopRule(closest_approach=True, stall_time=10.0)
    system = build_system(config, [2.0, 0.0])   # the station accepts it: the model has σ_l
    assert system.cpm.has_uncertainty
    # σ_l is calibrated by a factor f per estimated contact type; the rule measured on the
    # uncalibrated σ (k 1, slow above 5 cm, hold above 15 cm) is carried over by each type's f,
    # so its margins in metres, and the pushes, are those of the rule as measured
    factors = system.cpm.model.sigma_scale_by_type
    assert factors == pytest.approx({"point": 0.8924, "line": 0.6027}, abs=1e-4)
    rule = config.rps.uncertainty
    assert rule.enabled
    for kind, name in ((ContactType.LINE, "line"), (ContactType.POINT, "point")):
        f, settings = factors[name], rule.for_type(kind)
        assert (settings.k_sigma * f, settings.slow_sigma / f, settings.hold_sigma / f) == \
            pytest.approx((1.0, 0.05, 0.15), rel=1e-5)
    # the same CTE as cpm_dagger (trained on the same windows): only the CLE differs
    dagger = build_system(load_system_config("lidar_delivery"), [2.0, 0.0])
    for a, b in zip(system.cpm.model.cte.state_dict().values(),
                    dagger.cpm.model.cte.state_dict().values()):
        assert torch.equal(a, b)


def test_the_rgbd_delivery_system_is_rgbd_with_the_delivery_stop():
    from drake_push.station.config import load_system_config  # noqa: I001

    delivery, rgbd = load_system_config("rgbd_delivery"), load_system_config("rgbd")
    # lidar_delivery's stop without its point margin (not measured behind the RGB-D descriptor)
    assert delivery.rps.stop == dataclasses.replace(
        load_system_config("lidar_delivery").rps.stop, point_margin=None)
    assert dataclasses.replace(delivery.rps, stop=StopRule()) == rgbd.rps
    assert delivery.cpm == rgbd.cpm and delivery.contact_source == "rgbd"
