"""What a trial achieved: its summary, its time series, and both verdicts in one place.

`TrialSummary.success` judges the true contact point (from the skin); `success_estimated` is the
paper's verdict, the contact point the controller used (docs/paper.md §5.4). `true_success` and
`paper_success` read the two verdicts from any summary (error trials fail both; records written
before `success_estimated` existed fall back to `success`); `verdict(summary, judge)` picks one
by name. Every success count of drake-push (trial, campaign summary, progress bar, report,
robustness sweep) goes through them.

The contact-lost rule is here too (`contact_lost_step`, `contact_lost_time`): a trial ends
after `max_contact_lost` seconds *cumulated* without true contact after the first contact.

`TrialSummary.to_json` is strict JSON (a missing figure is `null`); `summary_from_dict` reads
it back, null as NaN.
"""

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from drake_push.control.rps import contact_point_error
from drake_push.experiments.metrics import estimate_metrics, mean_abs_l, swept_angle_normalised
from drake_push.io.strict_json import dumps, nan_for_null
from drake_push.sensing.tactile import ContactType

END_REASONS = ("success", "stopped", "timeout", "contact_lost", "error")


@dataclass
class TrialSummary:
    """What a trial achieved. Distances in m, times in s, angles in rad."""

    system: str
    object: str
    friction: list[float]
    target: list[float]
    success: bool
    """The true contact point came within success_distance of the target."""
    end_reason: str
    min_distance: float
    min_distance_time: float
    mean_abs_l: float
    swept_angle_norm: float
    sim_time: float
    wall_time: float
    real_time_factor: float
    error: str = ""
    l_rmse: float = float("nan")
    """RMSE (m) of the estimated l against the true l over the samples where both see contact
    (CPM systems; NaN for the skin)."""
    presence_accuracy: float = float("nan")
    """Fraction of samples where the estimate and the truth agree on contact vs no contact."""
    type_accuracy: float = float("nan")
    """Fraction of samples where the estimated contact type equals the true one."""
    success_estimated: bool | None = None
    """The paper's verdict: the contact point the controller uses came within success_distance
    of the target (it stopped there). Equals `success` where the skin drives; None in records
    written before this field existed."""
    min_estimated_distance: float = float("nan")
    """Smallest distance (m) of the contact point the controller uses to the target (equals
    min_distance where the skin drives)."""
    l_rmse_centre: float = float("nan")
    """RMSE (m) of the estimated l against the continuous truth, the force-weighted centre of
    the skin's touched region (series "contact_centre"), over the samples where both the skin
    and the estimate see contact and the centre is defined (CPM systems; NaN for the skin and in
    records written before this field existed)."""

    def to_json(self) -> str:
        """One strict JSON object: NaN and inf figures are null."""
        return dumps(dataclasses.asdict(self))

    def one_line(self) -> str:
        verdict = "SUCCESS" if self.success else f"FAIL ({self.end_reason})"
        if self.success_estimated is not None and self.success_estimated != self.success:
            verdict += (" (by its estimated contact: " +
                        ("success)" if self.success_estimated else "fail)"))
        return (f"{self.system} | {self.object} | friction {self.friction} | target "
                f"{self.target}: {verdict}, min distance {self.min_distance:.3f} m at "
                f"{self.min_distance_time:.1f} s, mean |l| {self.mean_abs_l:.3f} m, "
                f"dTheta_norm {self.swept_angle_norm:.4f} rad/s, {self.sim_time:.1f} s simulated "
                f"in {self.wall_time:.1f} s ({self.real_time_factor:.1f}x real time)")


_FLOAT_FIELDS = tuple(f.name for f in dataclasses.fields(TrialSummary)
                     if f.type in (float, list[float], "float", "list[float]"))


def summary_from_dict(data: dict) -> TrialSummary:
    """The TrialSummary of a parsed JSON object (`TrialSummary.to_json`; null figures read as
    NaN; unknown keys ignored). ValueError if it is not an object or misses fields."""
    if not isinstance(data, dict):
        raise ValueError(f"the summary must be a JSON object, got {type(data).__name__}")
    known = {f.name for f in dataclasses.fields(TrialSummary)}
    values = {k: (nan_for_null(v) if k in _FLOAT_FIELDS else v)
              for k, v in data.items() if k in known}
    try:
        return TrialSummary(**values)
    except TypeError as error:  # missing fields
        raise ValueError(f"incomplete summary: {error}") from None


def true_success(summary: TrialSummary) -> bool:
    """The true verdict: the true contact point came within the success distance; False for
    error trials."""
    return bool(summary.success) and summary.end_reason != "error"


def paper_success(summary: TrialSummary) -> bool:
    """The paper's verdict: `success_estimated`, or `success` in records without it; False for
    error trials."""
    if summary.end_reason == "error":
        return False
    verdict = summary.success if summary.success_estimated is None else summary.success_estimated
    return bool(verdict)


JUDGES = {"paper": paper_success, "true": true_success}
"""The verdicts by name: "paper" (the estimated contact point, the paper's) and "true"."""


def verdict(summary: TrialSummary, judge: str = "paper") -> bool:
    """`summary` judged by `judge` ("paper" or "true", see JUDGES)."""
    if judge not in JUDGES:
        raise ValueError(f"judge must be 'paper' or 'true', got {judge!r}")
    return JUDGES[judge](summary)


def verdicts_differ(summary: TrialSummary) -> bool:
    """Whether the paper's verdict differs from the true one (only where a CPM drove)."""
    return paper_success(summary) != bool(summary.success)


def contact_lost_step(had_contact: bool, lost: float, touching: bool,
                      period: float) -> tuple[bool, float]:
    """One sample of the contact-lost rule: (had_contact, lost) after a sample `period` s after
    the previous one (`touching`: the true contact type is not NONE). `lost` is the time (s)
    without contact cumulated since the first contact; a trial ends when it exceeds
    `TrialLimits.max_contact_lost`. The first sample of a trial counts no time."""
    had_contact = had_contact or touching
    if had_contact and not touching:
        lost += period
    return had_contact, lost


def contact_lost_time(contact, period: float) -> float:
    """The contact-lost rule over a recorded (N, 2) true contact series [type, l] sampled every
    `period` s: the time (s) without contact cumulated after the first contact."""
    contact = np.asarray(contact, dtype=float).reshape(-1, 2)
    had_contact, lost = False, 0.0
    for kind in contact[:, 0]:
        had_contact, lost = contact_lost_step(had_contact, lost, kind > ContactType.NONE, period)
    return lost


@dataclass
class TrialResult:
    """The summary plus the time series sampled every `record_period` seconds.

    series keys: time (N,) s; base_pose (N, 3) world [x, y, θ]; object_pose (N, 3) world
    [x, y, yaw]; contact (N, 2) true [type, l] from the tactile skin; contact_centre (N,) the
    force-weighted centre of the skin's touched region (m, NaN without contact); taxels (N, T)
    taxel normal forces (N); normal_force (N,) N; twist (N, 3) commanded base-frame twist after
    the limits;
    rps_mode (N,) RpsMode; contact_distance (N,) true contact point to target (m, NaN without
    contact) as evaluated at the latest controller update — the very data the controller saw.
    With a CPM driving: estimated_contact (N, 2) its [type, l] and contact_probabilities (N, 3).
    With visual sensors: lidar_descriptor and/or rgbd_descriptor (N, S) proximity norms (m) and
    lidar_end_x and/or rgbd_end_x (N, S) the proximity vectors' end x in R (m); with
    `record_clouds` too: lidar_cloud_points (P, 3) base-frame points of all samples stacked and
    lidar_cloud_counts (N,) points per sample.
    """

    summary: TrialSummary
    series: dict[str, np.ndarray] = field(default_factory=dict)


def centre_rmse(contact, centre, estimate) -> float:
    """RMSE (m) of the estimated l (`estimate`: (N, 2) [type, l]) against the force-weighted
    contact centre `centre` ((N,) m in the base frame, NaN without contact), over the samples
    where the true [type, l] `contact` and the estimate both see contact and the centre is
    finite: `estimate_metrics`' l_rmse with the centre in place of the label's l. NaN if no
    sample qualifies."""
    contact = np.asarray(contact, dtype=float).reshape(-1, 2)
    centre = np.asarray(centre, dtype=float).ravel()
    if len(centre) != len(contact):
        raise ValueError(f"contact_centre has {len(centre)} samples, the contact series "
                         f"{len(contact)}; expected one centre per sample")
    defined = np.isfinite(centre)
    truth = np.column_stack([np.where(defined, contact[:, 0], 0.0),
                             np.where(defined, centre, 0.0)])
    return estimate_metrics(truth, estimate)["l_rmse"]


def estimated_contact_distance(series, target, params) -> np.ndarray:
    """(N,) distance (m) of the CPM's estimated contact point to `target` at each record, NaN
    where the estimate says no contact; the twin of series["contact_distance"]."""
    estimated = series["estimated_contact"]
    return np.array([np.linalg.norm(contact_point_error(pose, l, target, params))
                     if kind > 0 else np.nan
                     for pose, (kind, l) in zip(series["base_pose"], estimated)])


def summarize(series, config, target, system_name, end_reason, error,
              wall_time) -> TrialSummary:
    """The TrialSummary of a recorded time series."""
    distance = series["contact_distance"]
    if np.all(np.isnan(distance)):
        min_distance, t_min = float("nan"), float("nan")
        swept = 0.0
    else:
        index = int(np.nanargmin(distance))
        min_distance, t_min = float(distance[index]), float(series["time"][index])
        swept = swept_angle_normalised(series["time"], series["base_pose"][:, 2], t_min)
    sim_time = float(series["time"][-1]) if len(series["time"]) else 0.0
    estimate, success = {}, end_reason == "success"
    success_estimated, min_estimated = success, min_distance
    if "estimated_contact" in series:
        estimate = estimate_metrics(series["contact"], series["estimated_contact"])
        if "contact_centre" in series:
            estimate["l_rmse_centre"] = centre_rmse(series["contact"], series["contact_centre"],
                                                    series["estimated_contact"])
        success = bool(np.nanmin(distance, initial=np.inf) < config.trial.success_distance)
        success_estimated = end_reason == "stopped"
        estimated = estimated_contact_distance(series, target, config.rps)
        min_estimated = float(np.nanmin(estimated)) if not np.all(np.isnan(estimated)) \
            else float("nan")
    friction = config.world.friction
    return TrialSummary(
        system=system_name or config.contact_source, object=config.world.object,
        friction=[friction.object_ground, friction.object_robot],
        target=[float(v) for v in target], success=success,
        success_estimated=success_estimated, min_estimated_distance=min_estimated,
        end_reason=end_reason, min_distance=min_distance, min_distance_time=t_min,
        mean_abs_l=mean_abs_l(series["contact"]), swept_angle_norm=swept, sim_time=sim_time,
        wall_time=wall_time, real_time_factor=sim_time / wall_time if wall_time > 0 else 0.0,
        error=error, **estimate)
