"""When the RPS stops, beyond the paper's rule, and its uncertainty-aware option: act on the
CPM's σ_l, the standard deviation (m) of its contact-location estimate l̂ (the paper has no such
notion; docs/index.md, "Delivering the object").

The stop rule (`StopRule`, `rps.stop.*`; off by default, which is the paper's ‖d̂‖ < d_succ):
a `margin` (m) is added to ‖d̂‖ before the comparison (`point_margin` instead while the estimate
says the contact is a point: a CPM places a point contact more accurately than a line's middle,
docs/index.md, "Delivering the object"), and with `closest_approach` the RPS also
stops inside d_succ as soon as ‖d̂‖ has risen `rise` above its smallest value: it has passed its
closest approach, so pushing on would only move the contact point away again. With
`stall_time` it also stops inside d_succ once ‖d̂‖ has not fallen by `rise` for that long: the
push has stalled there (e.g. creeping at the target while a k·σ margin keeps the σ rule from
ever firing), and waiting on would only run into the time limit.

Three rules, applied only while the estimate says "contact" (without contact there is no l to
be unsure of, and the RPS approaches or creeps as always):

- **stop**: the RPS stops when ‖d̂‖ + k_sigma·σ_l < d_succ instead of ‖d̂‖ < d_succ, d̂ being the
  estimated contact point's error to the target. With a lateral error e of l̂, a stop at
  ‖d̂‖ = d_succ leaves the true contact point ≈ √(d_succ² + e²) away, over d_succ whatever the
  estimator's accuracy; a margin of k·σ pays for e where the CPM is unsure.
- **slow**: above `slow_sigma` the twist is scaled by slow_sigma / σ_l, so an uncertain estimate
  is acted on slowly (the next windows arrive while little has moved).
- **hold**: above `hold_sigma` (out of the range seen in training) or with a non-finite σ_l the
  twist is zero until σ_l comes back: the robot never drives on an estimate its CPM disowns.

Each setting can differ while the estimate says the contact is a point (`rps.uncertainty.point`):
a σ_l calibrated by a factor per contact type is scaled differently by type, so a rule measured
on one σ_l carries over to each type with that type's factor.

All three are plain functions here; `ReactivePushingController` applies them when
`RpsParams.uncertainty.enabled`, reading σ_l from its `contact_sigma` input.
"""

import math
from dataclasses import dataclass
from typing import Optional

from drake_push.sensing.tactile_profile import ContactType
from drake_push.validation import check, check_bool, check_non_negative, check_positive


@dataclass
class StopRule:
    """When the RPS stops (`rps.stop.*` in a system YAML); the defaults are the paper's rule."""

    margin: float = 0.0
    """Added to ‖d̂‖ before comparing with d_succ (m): stop when ‖d̂‖ + margin (+ k·σ_l) <
    d_succ."""
    point_margin: Optional[float] = None
    """The margin (m) while the estimated contact type is a point (None: `margin` for every
    type)."""
    closest_approach: bool = False
    """Inside d_succ, also stop once ‖d̂‖ has risen `rise` above its smallest value so far."""
    rise: float = 0.002
    """The rise of ‖d̂‖ (m) that marks the closest approach as passed, and the fall that counts
    as progress for `stall_time`."""
    stall_time: float = 0.0
    """Inside d_succ, also stop once ‖d̂‖ has not fallen by `rise` for this long (s; 0: off)."""

    def validate(self) -> None:
        check_non_negative("rps.stop.margin", self.margin)
        if self.point_margin is not None:
            check_non_negative("rps.stop.point_margin", self.point_margin)
        check_bool("rps.stop.closest_approach", self.closest_approach)
        check_positive("rps.stop.rise", self.rise)
        check_non_negative("rps.stop.stall_time", self.stall_time)

    def margin_for(self, contact_type: int) -> float:
        """The margin (m) for an estimated contact of `contact_type` (ContactType value)."""
        if self.point_margin is not None and int(round(contact_type)) == ContactType.POINT:
            return self.point_margin
        return self.margin


def next_progress(dist: float, progress: tuple[float, float], t: float,
                  rise: float) -> tuple[float, float]:
    """The (‖d̂‖ (m), time (s)) of the last progress after an update in contact at time `t`:
    (dist, t) when ‖d̂‖ has fallen by `rise` below the last progress's (or at the first update,
    whose progress is (inf, 0)), else `progress` unchanged."""
    return (dist, t) if dist < progress[0] - rise else progress


def should_stop(dist: float, closest: float, d_succ: float, rule: StopRule,
                sigma: float = 0.0, uncertainty: "UncertaintyAwareParams | None" = None,
                stalled_for: float = 0.0, contact_type: int = ContactType.LINE) -> bool:
    """Whether the RPS stops at this update: ‖d̂‖ = `dist` (m), `closest` the smallest ‖d̂‖
    of the earlier updates in contact (m; inf before any), σ_l = `sigma` (m) used only with an
    enabled `uncertainty`, `stalled_for` the time (s) since ‖d̂‖ last fell by `rise`
    (`next_progress`), `contact_type` the estimated ContactType (which margin and σ settings
    apply). Never stops on a non-finite σ_l nor on one above hold_sigma."""
    use_sigma = uncertainty is not None and uncertainty.enabled
    thresholds = uncertainty.for_type(contact_type) if use_sigma else None
    if use_sigma and speed_scale(sigma, thresholds) == 0.0:
        return False
    sigma_margin = stop_distance(0.0, sigma, thresholds) if use_sigma else 0.0
    effective = dist + rule.margin_for(contact_type) + sigma_margin
    if effective < d_succ:
        return True
    if dist >= d_succ:
        return False
    return ((rule.closest_approach and dist > closest + rule.rise)
            or (rule.stall_time > 0 and stalled_for >= rule.stall_time))


@dataclass
class SigmaThresholds:
    """The σ_l settings of the uncertainty-aware rules for one estimated contact type."""

    k_sigma: float = 1.0
    """Stop when ‖d̂‖ + k_sigma·σ_l < d_succ (dimensionless; 0 gives the paper's stop)."""
    slow_sigma: float = 0.03
    """σ_l (m) above which the twist is scaled by slow_sigma / σ_l."""
    hold_sigma: float = 0.10
    """σ_l (m) above which the robot holds still (zero twist) until σ_l falls back."""

    def validate(self, prefix: str = "rps.uncertainty") -> None:
        check_non_negative(f"{prefix}.k_sigma", self.k_sigma)
        check_positive(f"{prefix}.slow_sigma", self.slow_sigma)
        check_positive(f"{prefix}.hold_sigma", self.hold_sigma)
        check(self.hold_sigma > self.slow_sigma,
              f"{prefix}.hold_sigma ({self.hold_sigma}) must exceed slow_sigma "
              f"({self.slow_sigma})")


@dataclass
class UncertaintyAwareParams(SigmaThresholds):
    """Parameters of the uncertainty-aware RPS (`rps.uncertainty.*` in a system YAML): its own
    k_sigma, slow_sigma and hold_sigma apply to every estimated contact type, or to all but a
    point where `point` is set."""

    enabled: bool = False
    """Act on σ_l (needs a CPM with uncertainty; off in the paper-protocol systems)."""
    point: Optional[SigmaThresholds] = None
    """The settings while the estimated contact type is a point (None: the ones above). A CPM
    whose σ_l is calibrated by a factor per type (`drake-push calibrate --by-type`) needs them:
    a rule measured on one σ_l is carried over to each type by that type's factor."""

    def validate(self) -> None:
        check_bool("rps.uncertainty.enabled", self.enabled)
        SigmaThresholds.validate(self)
        if self.point is not None:
            self.point.validate("rps.uncertainty.point")

    def for_type(self, contact_type: int) -> SigmaThresholds:
        """The settings for an estimated contact of `contact_type` (ContactType value)."""
        if self.point is not None and int(round(contact_type)) == ContactType.POINT:
            return self.point
        return self


def stop_distance(dist: float, sigma: float, params: SigmaThresholds) -> float:
    """The distance (m) the stop rule compares with d_succ: ‖d̂‖ + k·σ_l (infinite for a
    non-finite σ_l: never stop on it)."""
    if not math.isfinite(sigma):
        return math.inf
    return dist + params.k_sigma * sigma


def speed_scale(sigma: float, params: SigmaThresholds) -> float:
    """Factor (0–1) on the twist for σ_l (m): 1 up to slow_sigma, slow_sigma/σ_l up to
    hold_sigma, 0 beyond it or for a non-finite σ_l."""
    if not math.isfinite(sigma) or sigma > params.hold_sigma:
        return 0.0
    if sigma <= params.slow_sigma:
        return 1.0
    return params.slow_sigma / sigma
