"""Reactive Pushing Strategy (RPS): the pushing law of Ozdamar et al. (RA-L 2024).

The law is written as plain numpy functions (`adaptive_rate`, `rps_twist`, `next_mode`);
`ReactivePushingController` is the Drake System that feeds them from its input ports at the
control rate. Conventions: `base_pose` = world [x, y, θ] (m, m, rad), `target` = world [x, y] (m),
`contact` = [type, l] (type 0 none / 1 point / 2 line; l = lateral contact position on the
front bumper in the base frame R, m), `twist` = base-frame [v_x, v_y, ω] (m/s, m/s, rad/s).
The twist is the raw law: velocity limits are applied downstream by the OmniBase.
"""

import dataclasses
import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from pydrake.systems.framework import LeafSystem

from drake_push.control.uncertainty import (
    StopRule,
    UncertaintyAwareParams,
    next_progress,
    should_stop,
    speed_scale,
)
from drake_push.sim.world import BUMPER_FACE_X


class RpsMode(IntEnum):
    """State of the RPS state machine."""

    APPROACH = 0
    NORMAL = 1
    REALIGN = 2
    CONTACT_LOST = 3
    STOP = 4


@dataclass
class RpsParams:
    """Parameters of the Reactive Pushing Strategy (docs/paper.md §1.3).

    k_v: velocity gain K_v (1/s), v* = K_v‖d‖.
    eta, zeta, beta, k: maximum and minimum asymptotes, inflection point (m) and steepness
        (1/m) of the logistic adaptive rate a_r(l).
    k_h: heading gain K_h. curvature_length: L (m) in ω = v_x tan(γ) / L.
    d_th: distance (m) below which a_r = 0 (no lateral sliding near the goal).
    l_cr: |l| (m) above which the Realignment state is entered.
    l_mr: |l| (m) below which the Realignment state is left. Not published; 0.18 m is chosen
        between beta (0.12 m, where a_r is already η/2 so the normal law slides the object
        back on its own) and l_cr (0.24 m), leaving a 6 cm hysteresis band, well above the
        contact-location noise of the tactile skin and the CPM, so realignment is not toggled
        on and off by noise near l_cr.
    a_r_max: adaptive rate used in the Realignment state (inferred = η).
    d_succ: ‖d‖ (m) under which the push has succeeded and the robot stops.
    approach_speed: forward speed (m/s) before the first contact.
    creep_speed: forward speed (m/s) after the contact is lost, to re-establish it.
    contact_x: x (m) of the bumper face in the base frame; p_C = [contact_x, l].
    gamma_max: bound (rad) on |γ| before tan γ. tan blows up at ±π/2 and changes sign beyond,
        which would turn the robot away from a target behind it; clipping at π/2 − 0.05 keeps
        tan γ ≤ cot(0.05) ≈ 20 with the sign of the heading error (the downstream angular
        limit of 0.15 rad/s saturates long before).
    heading_lookahead: r (m), a point r ahead of the target along the base's x axis that the
        heading error is measured to, γ = K_h·atan2(d_y, d_x + r) with d in the base frame
        (K_h·(θ* − θ) when r = 0, the paper's law). Near the target the paper's γ turns by
        atan(e/‖d‖) for a lateral error e of the contact point, so an estimate that wanders by
        3 cm at 5 cm out sets γ to 0.5 rad while v_x = K_v‖d‖ has all but stopped the robot,
        which turns it and pivots the box off the bumper (docs/index.md, "Delivering the
        object"); with r, γ is atan(e/(‖d‖ + r)). 0 (off) by default.
    realign_hold_opposed: in the Realignment state, ω = 0 while the target lies on the other
        side of the base's heading from the contact (l·γ < 0), instead of the paper's σ-scaled
        turn toward it. Turning toward a target on the far side sweeps the bumper's end, and the
        object on it, round with the robot (docs/index.md, "Orbits on the family"). False (the
        paper's law) by default.
    realign_min_distance: r (m): the Realignment state is neither entered nor kept while
        ‖d‖ < r; the Normal law turns the robot instead. A realigning slide a few cm from the
        target drags a round object on the bumper sideways, off the line to the target, and the
        turn after it sweeps the object back to the bumper's end, so the pushes circle there
        (docs/index.md, "Realigning near the target"). 0 (the paper's law) by default.
    realignment: enable the Realignment state. adaptive: enable the adaptive rate. The NPS
        baseline is adaptive = realignment = False (a_r ≡ 0, no realignment).
    control_period: period (s) of the controller update.
    stop: when to stop beyond the paper's ‖d‖ < d_succ (`drake_push.control.uncertainty`):
        a margin, the closest approach and a stall inside d_succ; off by default.
    uncertainty: the uncertainty-aware option (`drake_push.control.uncertainty`), off by
        default: stop on ‖d̂‖ + k·σ_l, slow down or hold on a large σ_l.
    """

    k_v: float = 0.1
    eta: float = 10.0
    zeta: float = 0.0
    beta: float = 0.12
    k: float = 60.0
    k_h: float = 1.0
    curvature_length: float = 0.2
    d_th: float = 0.5
    l_cr: float = 0.24
    l_mr: float = 0.18
    a_r_max: float = 10.0
    d_succ: float = 0.05
    approach_speed: float = 0.01
    creep_speed: float = 0.01
    contact_x: float = BUMPER_FACE_X
    gamma_max: float = math.pi / 2 - 0.05
    heading_lookahead: float = 0.0
    realign_hold_opposed: bool = False
    realign_min_distance: float = 0.0
    realignment: bool = True
    adaptive: bool = True
    control_period: float = 0.1
    stop: StopRule = field(default_factory=StopRule)
    uncertainty: UncertaintyAwareParams = field(default_factory=UncertaintyAwareParams)

    def validate(self) -> None:
        """Raise ValueError naming the first field outside its admissible range."""
        for f in dataclasses.fields(self):
            if f.name in ("stop", "uncertainty"):
                continue
            value = getattr(self, f.name)
            if f.type is bool:
                if not isinstance(value, (bool, np.bool_)):
                    _fail(f.name, value, "a bool")
            elif isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
                _fail(f.name, value, "a real number")
            elif not math.isfinite(value):
                _fail(f.name, value, "a finite number")
        positive = ("k_v", "k_h", "curvature_length", "l_cr", "d_succ", "control_period")
        for name in positive:
            if not getattr(self, name) > 0:
                _fail(name, getattr(self, name), "> 0")
        non_negative = ("eta", "zeta", "beta", "k", "d_th", "a_r_max", "approach_speed",
                        "creep_speed", "heading_lookahead", "realign_min_distance")
        for name in non_negative:
            if not getattr(self, name) >= 0:
                _fail(name, getattr(self, name), ">= 0")
        if not self.zeta <= self.eta:
            _fail("zeta", self.zeta, f"<= eta = {self.eta}")
        if not 0 <= self.l_mr <= self.l_cr:
            _fail("l_mr", self.l_mr, f"in [0, l_cr = {self.l_cr}]")
        if not 0 < self.gamma_max < math.pi / 2:
            _fail("gamma_max", self.gamma_max, "in (0, pi/2)")
        self.stop.validate()
        self.uncertainty.validate()


def _fail(name, value, expected):
    raise ValueError(f"RpsParams.{name} = {value!r}: expected {expected}")


def wrap_angle(a: float) -> float:
    """Wrap an angle (rad) into [-π, π)."""
    w = (a + math.pi) % (2 * math.pi) - math.pi
    return w - 2 * math.pi if w >= math.pi else w


def contact_points_world(base_pose, contact_l, contact_x: float) -> np.ndarray:
    """World positions p_R + R(θ)·[contact_x, l] of contact points (m); `base_pose` (..., 3)
    world [x, y, θ] and `contact_l` (...) broadcast together, the result is (..., 2)."""
    base_pose = np.asarray(base_pose, dtype=float)
    x, y, theta = base_pose[..., 0], base_pose[..., 1], base_pose[..., 2]
    c, s = np.cos(theta), np.sin(theta)
    l = np.asarray(contact_l, dtype=float)
    return np.stack([x + c * contact_x - s * l, y + s * contact_x + c * l], axis=-1)


def contact_point_error(base_pose, contact_l: float, target, p: RpsParams) -> np.ndarray:
    """d = p_T − (p_R + R(θ) p_C), world frame (m), with p_C = [contact_x, l] in the base frame."""
    return np.asarray(target, dtype=float) - contact_points_world(base_pose, contact_l, p.contact_x)


def contact_distance(base_pose: np.ndarray, contact_l: float, target: np.ndarray,
                     p: RpsParams) -> tuple[np.ndarray, float]:
    """(d, ‖d‖) of `contact_point_error` for one pose (a (3,) float array, world [x, y, θ]) and
    one l: the same floating-point operations, without the broadcasting, for the systems that
    evaluate it at every update."""
    x, y, theta = base_pose
    c, s = np.cos(theta), np.sin(theta)
    d = np.array([target[0] - (x + c * p.contact_x - s * contact_l),
                  target[1] - (y + s * p.contact_x + c * contact_l)])
    return d, math.sqrt(d.dot(d))  # np.linalg.norm's sqrt(d·d)


def adaptive_rate(l: float, dist: float, p: RpsParams) -> float:
    """Normal-state a_r: (ζ + (η − ζ)/(1 + e^{(β − |l|)k}))·sgn(l) if ‖d‖ > d_th, else 0.

    Always 0 when `p.adaptive` is False (NPS baseline).
    """
    if not p.adaptive or not dist > p.d_th:
        return 0.0
    exponent = min((p.beta - abs(l)) * p.k, 700.0)
    return (p.zeta + (p.eta - p.zeta) / (1.0 + math.exp(exponent))) * float(np.sign(l))


def heading_error(d: np.ndarray, theta: float, p: RpsParams) -> float:
    """γ (rad), the heading error of the law for the contact point's error d (world, m) and the
    base yaw θ (rad): K_h·wrap(atan2(d) − θ), or with `p.heading_lookahead` = r > 0,
    K_h·atan2(d_y, d_x + r) for d in the base frame. Before the clip to ±gamma_max."""
    if p.heading_lookahead == 0.0:
        return p.k_h * wrap_angle(math.atan2(d[1], d[0]) - theta)
    c, s = math.cos(theta), math.sin(theta)
    forward, lateral = c * d[0] + s * d[1], -s * d[0] + c * d[1]
    return p.k_h * math.atan2(lateral, forward + p.heading_lookahead)


def rps_twist(base_pose, contact_l: float, target, mode: RpsMode, p: RpsParams) -> np.ndarray:
    """Base-frame twist [v_x, v_y, ω] (m/s, m/s, rad/s) of the RPS law in `mode`.

    APPROACH / CONTACT_LOST creep forward at approach_speed / creep_speed; STOP is zero;
    NORMAL and REALIGN follow the law (REALIGN: a_r = a_r_max·sgn(l), ω = σ(v*/L)tan γ with
    σ = max(0, 1 − |l|/l_cr)). γ is clipped to ±gamma_max before tan.
    """
    mode = RpsMode(int(mode))
    if mode in (RpsMode.STOP, RpsMode.APPROACH, RpsMode.CONTACT_LOST):
        return _law(None, 0.0, 0.0, contact_l, mode, p)
    d = contact_point_error(base_pose, contact_l, target, p)
    return _law(d, float(np.linalg.norm(d)), float(base_pose[2]), contact_l, mode, p)


def _law(d, dist: float, theta: float, contact_l: float, mode: RpsMode,
         p: RpsParams) -> np.ndarray:
    """`rps_twist` given the contact point's error d (world, m), ‖d‖ and the yaw θ (rad)."""
    if mode == RpsMode.STOP:
        return np.zeros(3)
    if mode == RpsMode.APPROACH:
        return np.array([p.approach_speed, 0.0, 0.0])
    if mode == RpsMode.CONTACT_LOST:
        return np.array([p.creep_speed, 0.0, 0.0])
    v_star = p.k_v * dist
    gamma = heading_error(d, theta, p)
    tan_gamma = math.tan(min(max(gamma, -p.gamma_max), p.gamma_max))
    if mode == RpsMode.REALIGN:
        a_r = p.a_r_max * float(np.sign(contact_l))
    else:
        a_r = adaptive_rate(contact_l, dist, p)
    norm = math.sqrt(1.0 + a_r * a_r)
    v_x = v_star / norm
    v_y = a_r * v_star / norm
    if mode == RpsMode.REALIGN:
        sigma = max(0.0, 1.0 - abs(contact_l) / p.l_cr)
        if p.realign_hold_opposed and contact_l * gamma < 0.0:
            sigma = 0.0
        omega = sigma * v_star / p.curvature_length * tan_gamma
    else:
        omega = v_x / p.curvature_length * tan_gamma
    return np.array([v_x, v_y, omega])


def next_mode(mode: RpsMode, contact_type: int, contact_l: float, dist: float,
              had_contact: bool, p: RpsParams, stop: bool | None = None) -> RpsMode:
    """Next RPS state from the current one, the contact [type, l], ‖d‖ (m) and whether any
    contact was seen before.

    STOP is absorbing and entered when in contact with ‖d‖ < d_succ (or, when `stop` is given,
    when it is True: the stop rules of `drake_push.control.uncertainty` decided). Without contact: APPROACH
    before the first contact, CONTACT_LOST after it. In contact: REALIGN when |l| > l_cr, or
    when already realigning and |l| >= l_mr (hysteresis), unless ‖d‖ < realign_min_distance;
    NORMAL otherwise.
    """
    mode = RpsMode(int(mode))
    if mode == RpsMode.STOP:
        return RpsMode.STOP
    if int(round(contact_type)) == 0:
        return RpsMode.CONTACT_LOST if had_contact else RpsMode.APPROACH
    if (dist < p.d_succ) if stop is None else stop:
        return RpsMode.STOP
    if p.realignment and not dist < p.realign_min_distance:
        if abs(contact_l) > p.l_cr:
            return RpsMode.REALIGN
        if mode == RpsMode.REALIGN and abs(contact_l) >= p.l_mr:
            return RpsMode.REALIGN
    return RpsMode.NORMAL


class ReactivePushingController(LeafSystem):
    """The RPS as a discrete Drake System updated every `params.control_period` seconds.

    .. pydrake_system::

        name: ReactivePushingController
        input_ports:
        - contact
        - base_pose
        - target
        - contact_sigma (only with params.uncertainty.enabled)
        output_ports:
        - twist
        - mode

    Input ports:
        contact: [type, l]; type 0 none / 1 point / 2 line, l the lateral contact position on
            the front bumper in the base frame (m).
        base_pose: world [x, y, θ] of the base (m, m, rad).
        target: world [x, y] of the push target (m).
        contact_sigma: [σ_l], the standard deviation (m) of the contact's l (the CPM's
            `contact_sigma`); declared only when `params.uncertainty.enabled`, whose rules
            (`drake_push.control.uncertainty`) then apply while in contact.
    Output ports (discrete state, so nothing runs between control updates):
        twist: base-frame [v_x, v_y, ω] (m/s, m/s, rad/s), raw law, unlimited.
        mode: [RpsMode] as a float.
    """

    def __init__(self, params: RpsParams | None = None):
        LeafSystem.__init__(self)
        self.params = dataclasses.replace(params) if params is not None else RpsParams()
        self.params.validate()
        p = self.params

        self._contact_input = self.DeclareVectorInputPort("contact", 2)
        self._base_pose_input = self.DeclareVectorInputPort("base_pose", 3)
        self._target_input = self.DeclareVectorInputPort("target", 2)
        self._sigma_input = (self.DeclareVectorInputPort("contact_sigma", 1)
                             if p.uncertainty.enabled else None)

        self._twist_index = self.DeclareDiscreteState(np.array([p.approach_speed, 0.0, 0.0]))
        self._mode_index = self.DeclareDiscreteState(np.array([float(RpsMode.APPROACH)]))
        self._had_contact_index = self.DeclareDiscreteState(np.zeros(1))
        self._closest_index = self.DeclareDiscreteState(np.array([np.inf]))
        self._progress_index = self.DeclareDiscreteState(np.array([np.inf, 0.0]))
        self._paper_stop = p.stop == StopRule() and not p.uncertainty.enabled

        self._twist_output = self.DeclareStateOutputPort("twist", self._twist_index)
        self._mode_output = self.DeclareStateOutputPort("mode", self._mode_index)

        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(p.control_period, 0.0, self._update)

    def get_contact_input_port(self):
        return self._contact_input

    def get_base_pose_input_port(self):
        return self._base_pose_input

    def get_target_input_port(self):
        return self._target_input

    def get_contact_sigma_input_port(self):
        """The σ_l input (None unless `params.uncertainty.enabled`)."""
        return self._sigma_input

    def get_twist_output_port(self):
        return self._twist_output

    def get_mode_output_port(self):
        return self._mode_output

    def _initialize(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._twist_index).SetFromVector(
            [self.params.approach_speed, 0.0, 0.0])
        discrete_state.get_mutable_vector(self._mode_index).SetAtIndex(0, RpsMode.APPROACH)
        discrete_state.get_mutable_vector(self._had_contact_index).SetAtIndex(0, 0.0)
        discrete_state.get_mutable_vector(self._closest_index).SetAtIndex(0, np.inf)
        discrete_state.get_mutable_vector(self._progress_index).SetFromVector([np.inf, 0.0])

    def _update(self, context, discrete_state):
        p = self.params
        contact_type, contact_l = self._contact_input.Eval(context)
        base_pose = self._base_pose_input.Eval(context)
        target = self._target_input.Eval(context)
        mode = context.get_discrete_state(self._mode_index).GetAtIndex(0)
        had_contact = context.get_discrete_state(self._had_contact_index).GetAtIndex(0) > 0.5

        d, dist = contact_distance(base_pose, contact_l, target, p)
        theta = float(base_pose[2])
        in_contact = int(round(contact_type)) != 0
        if not self._paper_stop and in_contact:
            sigma = 0.0 if self._sigma_input is None else float(self._sigma_input.Eval(context)[0])
            closest = context.get_discrete_state(self._closest_index).GetAtIndex(0)
            t = context.get_time()
            progress = next_progress(
                dist, tuple(context.get_discrete_state(self._progress_index).value()), t,
                p.stop.rise)
            stop = should_stop(dist, closest, p.d_succ, p.stop, sigma, p.uncertainty,
                               stalled_for=t - progress[1], contact_type=contact_type)
            discrete_state.set_value(self._progress_index, progress)
            mode = next_mode(mode, contact_type, contact_l, dist, had_contact, p, stop=stop)
            twist = _law(d, dist, theta, contact_l, mode, p)
            if self._sigma_input is not None:
                twist = twist * speed_scale(sigma, p.uncertainty.for_type(contact_type))
            discrete_state.set_value(self._closest_index, [min(closest, dist)])
        else:
            mode = next_mode(mode, contact_type, contact_l, dist, had_contact, p)
            twist = _law(d, dist, theta, contact_l, mode, p)

        discrete_state.set_value(self._twist_index, twist)
        discrete_state.set_value(self._mode_index, [float(mode)])
        discrete_state.set_value(self._had_contact_index, [float(had_contact or in_contact)])
