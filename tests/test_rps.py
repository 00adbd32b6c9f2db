import dataclasses
import math

import numpy as np
import pytest

from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator

from drake_push.control import (
    ReactivePushingController,
    RpsMode,
    RpsParams,
    adaptive_rate,
    contact_point_error,
    heading_error,
    next_mode,
    rps_twist,
    wrap_angle,
)

P = RpsParams()
NPS = RpsParams(adaptive=False, realignment=False)


def test_defaults_match_reference():
    assert (P.k_v, P.eta, P.zeta, P.beta, P.k, P.k_h) == (0.1, 10.0, 0.0, 0.12, 60.0, 1.0)
    assert (P.curvature_length, P.d_th, P.l_cr, P.a_r_max, P.d_succ) == (0.2, 0.5, 0.24, 10.0, 0.05)
    assert (P.approach_speed, P.creep_speed, P.contact_x, P.control_period) == (0.01, 0.01, 0.30, 0.1)
    assert P.beta < P.l_mr < P.l_cr
    assert P.realignment and P.adaptive
    P.validate()


def test_wrap_angle():
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-3 * math.pi / 2) == pytest.approx(math.pi / 2)
    assert wrap_angle(0.3 + 4 * math.pi) == pytest.approx(0.3)
    # a + π = −4.4e-16: the float modulo rounds up to 2π, which must still map below π.
    assert -math.pi <= wrap_angle(-math.pi - 5e-16) < math.pi
    for a in np.linspace(-20, 20, 401):
        assert -math.pi <= wrap_angle(a) < math.pi


def test_contact_point_error_rotates_contact_point():
    # p_C = (0.30, 0.10) in R; R(π/2) p_C = (−0.10, 0.30); contact in W = (0.90, 1.30).
    d = contact_point_error([1.0, 1.0, math.pi / 2], 0.10, [0.9, 4.3], P)
    np.testing.assert_allclose(d, [0.0, 3.0], atol=1e-12)


def test_adaptive_rate():
    assert adaptive_rate(0.12, 5.0, P) == pytest.approx(5.0)  # 10 / (1 + e^0)
    assert adaptive_rate(-0.12, 5.0, P) == pytest.approx(-5.0)
    assert adaptive_rate(0.01, 5.0, P) == pytest.approx(10 / (1 + math.exp(0.11 * 60)))  # ≈ 0.013585
    assert adaptive_rate(0.0, 5.0, P) == 0.0  # sgn(0) = 0
    assert adaptive_rate(0.2, 0.5, P) == 0.0  # ‖d‖ = d_th is not > d_th
    assert adaptive_rate(0.2, 5.0, NPS) == 0.0
    zeta = dataclasses.replace(P, zeta=1.0)
    assert adaptive_rate(0.12, 5.0, zeta) == pytest.approx(1.0 + 9.0 / 2)


def test_normal_far_target_centred_contact():
    # d = (2 − 0.30, 2 − 0) = (1.7, 2); ‖d‖ = √6.89; v* = 0.1·√6.89 ≈ 0.262488.
    # a_r = 0 (sgn(0) = 0) → v_x = v*, v_y = 0.
    # θ* = atan2(2, 1.7), γ = θ* → tan γ = 2/1.7; ω = v*·(2/1.7)/0.2 ≈ 1.544048.
    v_star = 0.1 * math.sqrt(6.89)
    twist = rps_twist([0, 0, 0], 0.0, [2, 2], RpsMode.NORMAL, P)
    np.testing.assert_allclose(twist, [v_star, 0.0, v_star * (2 / 1.7) / 0.2], rtol=1e-12)
    np.testing.assert_allclose(twist, [0.262488, 0.0, 1.544048], rtol=1e-5)


def test_normal_small_offset_gives_tiny_lateral_rate():
    # l = 0.01: d = (1.7, 1.99); a_r = 10/(1 + e^{(0.12 − 0.01)·60}) = 10/(1 + e^{6.6}) = 10/736.095 ≈ 0.013585.
    a_r = 10 / (1 + math.exp(6.6))
    v_star = 0.1 * math.hypot(1.7, 1.99)
    twist = rps_twist([0, 0, 0], 0.01, [2, 2], RpsMode.NORMAL, P)
    v_x = v_star / math.sqrt(1 + a_r**2)
    np.testing.assert_allclose(twist, [v_x, a_r * v_x, v_x * (1.99 / 1.7) / 0.2], rtol=1e-12)
    assert a_r == pytest.approx(0.013585, abs=1e-6)


def test_normal_at_inflection_point():
    # l = 0.12: a_r = 10/(1 + e^0) = 5. Target (3.3, 4.12): d = (3, 4), ‖d‖ = 5, v* = 0.5.
    # v_x = 0.5/√26, v_y = 2.5/√26; tan γ = 4/3; ω = v_x·(4/3)/0.2.
    twist = rps_twist([0, 0, 0], 0.12, [3.3, 4.12], RpsMode.NORMAL, P)
    v_x = 0.5 / math.sqrt(26)
    np.testing.assert_allclose(twist, [v_x, 2.5 / math.sqrt(26), v_x * (4 / 3) / 0.2], rtol=1e-12)


def test_normal_rotated_base():
    # Pose (1, 1, π/2), l = 0.1: contact in W = (0.9, 1.3); target (0.9, 4.3): d = (0, 3).
    # v* = 0.3; a_r = 10/(1 + e^{(0.02)·60}) = 10/(1 + e^{1.2}); θ* = π/2 = θ → ω = 0.
    a_r = 10 / (1 + math.exp(1.2))
    twist = rps_twist([1, 1, math.pi / 2], 0.1, [0.9, 4.3], RpsMode.NORMAL, P)
    norm = math.sqrt(1 + a_r**2)
    np.testing.assert_allclose(twist, [0.3 / norm, a_r * 0.3 / norm, 0.0], rtol=1e-12, atol=1e-12)


def test_near_goal_has_no_lateral_motion():
    # l = 0.2, target (0.54, 0.52): d = (0.24, 0.32), ‖d‖ = 0.4 < d_th → a_r = 0.
    # v* = 0.04 = v_x, v_y = 0; tan γ = 0.32/0.24 = 4/3; ω = 0.04·(4/3)/0.2 = 0.26667.
    twist = rps_twist([0, 0, 0], 0.2, [0.54, 0.52], RpsMode.NORMAL, P)
    np.testing.assert_allclose(twist, [0.04, 0.0, 0.04 * (4 / 3) / 0.2], rtol=1e-12, atol=1e-15)


def test_realign_twist_and_sigma():
    # l = 0.25 > l_cr: σ = max(0, 1 − 0.25/0.24) = 0 → ω = 0. Target (3.3, 4.25): d = (3, 4).
    # v* = 0.5, a_r = 10: v_x = 0.5/√101, v_y = 5/√101.
    twist = rps_twist([0, 0, 0], 0.25, [3.3, 4.25], RpsMode.REALIGN, P)
    np.testing.assert_allclose(twist, [0.5 / math.sqrt(101), 5 / math.sqrt(101), 0.0], rtol=1e-12)
    twist = rps_twist([0, 0, 0], -0.25, [3.3, 3.75], RpsMode.REALIGN, P)
    np.testing.assert_allclose(twist, [0.5 / math.sqrt(101), -5 / math.sqrt(101), 0.0], rtol=1e-12)
    # l = 0.2 (hysteresis band): σ = 1 − 0.2/0.24 = 1/6; target (3.3, 4.2): d = (3, 4).
    # ω = σ·(v*/L)·tan γ = (1/6)·(0.5/0.2)·(4/3) = 5/9, using v* (not v_x).
    twist = rps_twist([0, 0, 0], 0.2, [3.3, 4.2], RpsMode.REALIGN, P)
    np.testing.assert_allclose(twist, [0.5 / math.sqrt(101), 5 / math.sqrt(101), 5 / 9], rtol=1e-12)


def test_gamma_is_clipped_for_targets_behind():
    # Target behind and slightly left: θ* − θ ≈ +π; unclipped tan γ would be ≈ 0 or negative.
    # Clipped: γ = π/2 − 0.05, tan γ = cot(0.05) ≈ 19.983; v* = 0.1·‖(−3.3, 0.01)‖.
    v_star = 0.1 * math.hypot(3.3, 0.01)
    left = rps_twist([0, 0, 0], 0.0, [-3.0, 0.01], RpsMode.NORMAL, P)
    assert left[2] == pytest.approx(v_star / math.tan(0.05) / 0.2)
    right = rps_twist([0, 0, 0], 0.0, [-3.0, -0.01], RpsMode.NORMAL, P)
    assert right[2] == pytest.approx(-v_star / math.tan(0.05) / 0.2)


LOOKAHEAD = dataclasses.replace(P, heading_lookahead=0.2)


def test_heading_lookahead_by_hand():
    # Base at the origin facing +y (θ = π/2), contact point at p_C = (0.30, 0) in R, i.e.
    # (0, 0.30) in W; target (−0.03, 0.35): d = (−0.03, 0.05) in W = (0.05, 0.03) in R
    # (forward, lateral). Paper: γ = atan2(0.03, 0.05) = 0.5404; r = 0.2: atan2(0.03, 0.25).
    pose, target, d = [0.0, 0.0, math.pi / 2], [-0.03, 0.35], np.array([-0.03, 0.05])
    assert heading_error(d, math.pi / 2, P) == pytest.approx(math.atan2(0.03, 0.05))
    assert heading_error(d, math.pi / 2, LOOKAHEAD) == pytest.approx(math.atan2(0.03, 0.25))
    # ‖d‖ = 0.0583 < d_th: v_x = v* = 0.1·‖d‖, ω = v_x·tan γ / L = v_x·(0.03/0.25)/0.2.
    v_star = 0.1 * math.hypot(0.03, 0.05)
    np.testing.assert_allclose(rps_twist(pose, 0.0, target, RpsMode.NORMAL, LOOKAHEAD),
                               [v_star, 0.0, v_star * 0.12 / 0.2], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(rps_twist(pose, 0.0, target, RpsMode.NORMAL, P),
                               [v_star, 0.0, v_star * 0.6 / 0.2], rtol=1e-12, atol=1e-15)


def test_heading_lookahead_leaves_far_targets_and_targets_behind():
    # 3 m ahead and 1 m left: atan2(1, 3.2) against atan2(1, 3), within 0.02 rad.
    far = np.array([3.0, 1.0])
    assert heading_error(far, 0.0, LOOKAHEAD) == pytest.approx(math.atan2(1.0, 3.2))
    assert abs(heading_error(far, 0.0, LOOKAHEAD) - heading_error(far, 0.0, P)) < 0.02
    # A target behind still turns the robot towards it, clipped as the paper's law is.
    v_star = 0.1 * math.hypot(3.3, 0.01)
    left = rps_twist([0, 0, 0], 0.0, [-3.0, 0.01], RpsMode.NORMAL, LOOKAHEAD)
    assert left[2] == pytest.approx(v_star / math.tan(0.05) / 0.2)


def test_realign_hold_opposed_by_hand():
    hold = dataclasses.replace(P, realign_hold_opposed=True)
    l = 0.2  # left of centre, realigning: a_r = a_r_max = 10, σ = 1 − 0.2/0.24
    for deg in (-40.0, 40.0):
        gamma = math.radians(deg)
        target = [0.30 + 2 * math.cos(gamma), l + 2 * math.sin(gamma)]
        v_star, norm = 0.1 * 2.0, math.sqrt(101.0)
        paper_omega = (1 - 0.2 / 0.24) * v_star / 0.2 * math.tan(gamma)
        expected = [v_star / norm, 10 * v_star / norm, paper_omega if deg > 0 else 0.0]
        np.testing.assert_allclose(rps_twist([0, 0, 0], l, target, RpsMode.REALIGN, hold),
                                   expected, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(rps_twist([0, 0, 0], l, target, RpsMode.REALIGN, P),
                                   [v_star / norm, 10 * v_star / norm, paper_omega], rtol=1e-9)
    # The Normal state is the paper's.
    target = [2.0, -1.0]
    np.testing.assert_array_equal(rps_twist([0, 0, 0], 0.1, target, RpsMode.NORMAL, hold),
                                  rps_twist([0, 0, 0], 0.1, target, RpsMode.NORMAL, P))


def test_fixed_speed_modes():
    pose, target = [0.5, -1.0, 2.0], [3.0, 3.0]
    np.testing.assert_array_equal(rps_twist(pose, 0.1, target, RpsMode.APPROACH, P), [0.01, 0, 0])
    np.testing.assert_array_equal(rps_twist(pose, 0.1, target, RpsMode.CONTACT_LOST, P),
                                  [0.01, 0, 0])
    np.testing.assert_array_equal(rps_twist(pose, 0.1, target, RpsMode.STOP, P), [0, 0, 0])
    slow = dataclasses.replace(P, approach_speed=0.02, creep_speed=0.03)
    np.testing.assert_array_equal(rps_twist(pose, 0.1, target, RpsMode.APPROACH, slow),
                                  [0.02, 0, 0])
    np.testing.assert_array_equal(rps_twist(pose, 0.1, target, RpsMode.CONTACT_LOST, slow),
                                  [0.03, 0, 0])


def test_modes_approach_contact_lost_and_regained():
    far = 3.0
    assert next_mode(RpsMode.APPROACH, 0, 0.0, far, False, P) == RpsMode.APPROACH
    assert next_mode(RpsMode.APPROACH, 1, 0.05, far, False, P) == RpsMode.NORMAL
    assert next_mode(RpsMode.APPROACH, 2, 0.3, far, False, P) == RpsMode.REALIGN
    assert next_mode(RpsMode.NORMAL, 0, 0.0, far, True, P) == RpsMode.CONTACT_LOST
    assert next_mode(RpsMode.REALIGN, 0, 0.0, far, True, P) == RpsMode.CONTACT_LOST
    assert next_mode(RpsMode.CONTACT_LOST, 0, 0.0, far, True, P) == RpsMode.CONTACT_LOST
    assert next_mode(RpsMode.CONTACT_LOST, 1, 0.1, far, True, P) == RpsMode.NORMAL
    assert next_mode(RpsMode.CONTACT_LOST, 1, -0.25, far, True, P) == RpsMode.REALIGN
    assert next_mode(RpsMode.CONTACT_LOST, 1, 0.2, far, True, P) == RpsMode.NORMAL


def test_realign_hysteresis():
    far = 3.0
    assert next_mode(RpsMode.NORMAL, 1, 0.23, far, True, P) == RpsMode.NORMAL
    assert next_mode(RpsMode.NORMAL, 1, 0.25, far, True, P) == RpsMode.REALIGN
    assert next_mode(RpsMode.NORMAL, 1, -0.25, far, True, P) == RpsMode.REALIGN
    assert next_mode(RpsMode.REALIGN, 1, 0.20, far, True, P) == RpsMode.REALIGN
    assert next_mode(RpsMode.REALIGN, 1, -0.19, far, True, P) == RpsMode.REALIGN
    assert next_mode(RpsMode.REALIGN, 1, 0.17, far, True, P) == RpsMode.NORMAL
    assert next_mode(RpsMode.NORMAL, 1, 0.20, far, True, P) == RpsMode.NORMAL


def test_no_realignment_near_the_target():
    near = dataclasses.replace(P, realign_min_distance=0.15)
    # beyond 0.15 m the paper's hysteresis; inside it the Normal state, entered or kept
    assert next_mode(RpsMode.NORMAL, 1, 0.25, 0.16, True, near) == RpsMode.REALIGN
    assert next_mode(RpsMode.REALIGN, 1, 0.20, 0.16, True, near) == RpsMode.REALIGN
    assert next_mode(RpsMode.NORMAL, 1, 0.25, 0.14, True, near) == RpsMode.NORMAL
    assert next_mode(RpsMode.REALIGN, 1, -0.27, 0.14, True, near) == RpsMode.NORMAL
    assert next_mode(RpsMode.NORMAL, 1, 0.25, 0.14, True, P) == RpsMode.REALIGN
    # the stop still comes first, and a lost contact is still lost
    assert next_mode(RpsMode.REALIGN, 1, 0.27, 0.04, True, near) == RpsMode.STOP
    assert next_mode(RpsMode.REALIGN, 0, 0.0, 0.10, True, near) == RpsMode.CONTACT_LOST


def test_stop_is_absorbing():
    assert next_mode(RpsMode.NORMAL, 1, 0.0, 0.04, True, P) == RpsMode.STOP
    assert next_mode(RpsMode.REALIGN, 2, 0.3, 0.04, True, P) == RpsMode.STOP
    assert next_mode(RpsMode.NORMAL, 1, 0.0, 0.06, True, P) == RpsMode.NORMAL
    assert next_mode(RpsMode.CONTACT_LOST, 0, 0.0, 0.04, True, P) == RpsMode.CONTACT_LOST
    for contact_type, l, dist in [(0, 0.0, 3.0), (1, 0.3, 3.0), (2, 0.0, 1.0)]:
        assert next_mode(RpsMode.STOP, contact_type, l, dist, True, P) == RpsMode.STOP


def test_nps_never_slides_nor_realigns():
    for l in np.linspace(-0.29, 0.29, 59):
        assert next_mode(RpsMode.NORMAL, 1, l, 3.0, True, NPS) == RpsMode.NORMAL
        assert next_mode(RpsMode.REALIGN, 1, l, 3.0, True, NPS) == RpsMode.NORMAL
        for target in ([3.0, 3.0], [-2.0, 1.0], [0.5, 0.3]):
            assert rps_twist([0.1, 0.2, 0.3], l, target, RpsMode.NORMAL, NPS)[1] == 0.0
    assert rps_twist([0, 0, 0], 0.2, [3, 3], RpsMode.NORMAL, P)[1] > 0


@pytest.mark.parametrize("field, value, expected", [
    ("k_v", 0.0, "> 0"),
    ("curvature_length", -0.2, "> 0"),
    ("control_period", 0.0, "> 0"),
    ("d_succ", 0.0, "> 0"),
    ("eta", -1.0, ">= 0"),
    ("creep_speed", -0.01, ">= 0"),
    ("heading_lookahead", -0.1, ">= 0"),
    ("realign_min_distance", -0.15, ">= 0"),
    ("l_mr", 0.3, "l_cr"),
    ("zeta", 11.0, "eta"),
    ("beta", float("nan"), "finite"),
    ("gamma_max", math.pi / 2, "pi/2"),
    ("adaptive", 1.0, "bool"),
    ("realign_hold_opposed", 1, "bool"),
    ("k", "60", "real"),
])
def test_validate_names_the_field(field, value, expected):
    bad = dataclasses.replace(P, **{field: value})
    with pytest.raises(ValueError, match=f"RpsParams.{field} = .*expected.*{expected}"):
        bad.validate()
    with pytest.raises(ValueError, match=field):
        ReactivePushingController(bad)


def test_yaml_load_typed():
    p = yaml_load_typed(schema=RpsParams, data="k_v: 0.2\nl_mr: 0.2\nrealignment: false\n")
    assert p == dataclasses.replace(P, k_v=0.2, l_mr=0.2, realignment=False)
    assert yaml_load_typed(schema=RpsParams, data="{}") == P


def _controller(contact, pose, target, params=P):
    system = ReactivePushingController(params)
    context = system.CreateDefaultContext()
    system.GetInputPort("contact").FixValue(context, contact)
    system.GetInputPort("base_pose").FixValue(context, pose)
    system.GetInputPort("target").FixValue(context, target)
    return system, context


def test_system_ports_and_initial_state():
    system, context = _controller([1, 0.12], [0, 0, 0], [3.3, 4.12])
    assert system.num_input_ports() == 3 and system.num_output_ports() == 2
    assert system.get_contact_input_port().size() == 2
    assert system.get_base_pose_input_port().size() == 3
    assert system.get_target_input_port().size() == 2
    assert system.GetOutputPort("twist").size() == 3
    assert system.GetOutputPort("mode").size() == 1
    assert not system.HasDirectFeedthrough(system.get_contact_input_port().get_index(),
                                           system.get_twist_output_port().get_index())
    Simulator(system, context).Initialize()
    np.testing.assert_array_equal(system.get_twist_output_port().Eval(context), [0.01, 0, 0])
    assert system.get_mode_output_port().Eval(context)[0] == RpsMode.APPROACH


def test_system_single_update_matches_law():
    system, context = _controller([1, 0.12], [0, 0, 0], [3.3, 4.12])
    assert system.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 0.1
    update = system.EvalUniquePeriodicDiscreteUpdate(context)
    v_x = 0.5 / math.sqrt(26)
    np.testing.assert_allclose(update.get_vector(0).value(),
                               [v_x, 2.5 / math.sqrt(26), v_x * (4 / 3) / 0.2], rtol=1e-12)
    assert update.get_vector(1).GetAtIndex(0) == RpsMode.NORMAL
    assert update.get_vector(2).GetAtIndex(0) == 1.0


def test_system_simulated_sequence():
    system, context = _controller([0, 0.0], [0, 0, 0], [3.3, 4.12])
    simulator = Simulator(system, context)
    contact = system.get_contact_input_port()

    def step(value, t):
        contact.FixValue(context, value)
        simulator.AdvanceTo(t)
        return (RpsMode(int(system.get_mode_output_port().Eval(context)[0])),
                system.get_twist_output_port().Eval(context))

    assert step([0, 0.0], 0.05)[0] == RpsMode.APPROACH
    mode, twist = step([1, 0.12], 0.15)
    assert mode == RpsMode.NORMAL
    assert twist[1] == pytest.approx(2.5 / math.sqrt(26))
    assert step([2, 0.25], 0.25)[0] == RpsMode.REALIGN
    assert step([2, 0.20], 0.35)[0] == RpsMode.REALIGN
    assert step([2, 0.17], 0.45)[0] == RpsMode.NORMAL
    mode, twist = step([0, 0.0], 0.55)
    assert mode == RpsMode.CONTACT_LOST
    np.testing.assert_array_equal(twist, [0.01, 0, 0])
    assert step([0, 0.0], 0.65)[0] == RpsMode.CONTACT_LOST
    system.get_target_input_port().FixValue(context, [0.31, 0.02])
    mode, twist = step([1, 0.0], 0.75)
    assert mode == RpsMode.STOP
    np.testing.assert_array_equal(twist, [0, 0, 0])
    system.get_target_input_port().FixValue(context, [3.3, 4.12])
    assert step([1, 0.1], 0.85)[0] == RpsMode.STOP


def test_system_nps_lateral_velocity_is_zero():
    system, context = _controller([1, 0.2], [0, 0, 0], [3.3, 4.2], NPS)
    update = system.EvalUniquePeriodicDiscreteUpdate(context)
    assert update.get_vector(1).GetAtIndex(0) == RpsMode.NORMAL
    assert update.get_vector(0).GetAtIndex(1) == 0.0
    assert update.get_vector(0).GetAtIndex(0) == pytest.approx(0.5)


def test_contact_distance_is_contact_point_error_to_the_bit():
    """`contact_distance` (the controller's and the monitor's per-update path) repeats the
    formula of `contact_point_error`; it must give the same d and ‖d‖, bit for bit."""
    from drake_push.control.rps import contact_distance, contact_point_error

    rng = np.random.default_rng(11)
    p = RpsParams()
    for _ in range(500):
        pose = np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)])
        l, target = rng.uniform(-0.3, 0.3), rng.uniform(-3, 3, 2)
        d, dist = contact_distance(pose, l, target, p)
        expected = contact_point_error(pose, l, target, p)
        assert np.array_equal(d, expected)
        assert dist == float(np.linalg.norm(expected))
