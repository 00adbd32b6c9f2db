"""The report's Delivery table: did the object get to the target, and at what cost in time?
A row per condition (evaluation folder): the paper-protocol CPM, the CPM with the stop rule or
the uncertainty-aware stop, the geometric estimator, the contact sensor.

Columns (`delivery_cells`):
- trials, the paper's verdict (the contact point the controller used came within 5 cm of the
  target), the true contact point within 5 cm (the true verdict) and within TRUE_NEAR_M;
  error trials count as failures (`breakdown.share_text`);
- the 10th, 50th and 90th percentile (cm, numpy's linear interpolation) of the closest true
  contact-to-target distance, over the trials whose skin touched the object (finite
  `min_distance`); error trials and trials that never touched are left out, their number said
  beside the p90 ("(2 left out)");
- the median push time (s): the trial's simulated time until it ended (`sim_time`: stopped,
  success, contact lost or the time limit, which a timeout counts at), over all its trials but
  the error trials (whose time is where the simulation broke, not a push);
- the paired push-time ratio against the contact sensor (REFERENCE_SENSOR, the skin drives) of
  the same campaign (`Evaluation.campaign`) when the report has such a folder (the first, in
  report order): the median, over the specs both ran (`statistics.pair_key`: object file,
  friction, target; several seeds of one spec averaged), of sim_time(condition) /
  sim_time(contact sensor). "–" without a reference or without a common spec; "reference" in
  the contact sensor's own row;
- the true verdict over the pushes that the contact sensor delivered (its true verdict, on the
  same specs, paired as above: a spec counts when every seed of the reference delivered and
  as delivered when every seed of the condition did). The skin's misses are the controller's
  (a timeout at a target it cannot reach in time); this column leaves them out and so measures
  the substitute's own shortfall.
"""

import numpy as np

from drake_push.experiments.paper import CONTACT_SENSOR
from drake_push.report.breakdown import TRUE_NEAR_M, share_text
from drake_push.report.loading import grouped
from drake_push.report.statistics import paired_values
from drake_push.report.tables import markdown_table

REFERENCE_SENSOR = CONTACT_SENSOR
"""The sensor (`Evaluation.sensor`) of the push-time reference: the skin."""
PERCENTILES = (10, 50, 90)
"""The percentiles of the closest true contact-to-target distance in the table."""
DELIVERY_HEADER = ["trials", "paper verdict", "true < 5 cm", f"true < {100 * TRUE_NEAR_M:g} cm",
                   *[f"min true d p{p} (cm)" for p in PERCENTILES], "median push time (s)",
                   "push time / contact sensor", "true < 5 cm where the contact sensor delivered"]


def push_time(trial) -> float:
    """The trial's push time (s): its `sim_time`, NaN for an error trial."""
    return float("nan") if trial.error else float(trial.summary.sim_time)


def min_distance_percentiles(trials, percentiles=PERCENTILES) -> tuple[np.ndarray, int]:
    """(the `percentiles` (m) of the closest true contact-to-target distance over the trials
    with a finite one, NaN each when none has; the number of trials left out: error trials and
    those that never touched)."""
    distances = np.array([float("nan") if t.error else t.summary.min_distance for t in trials],
                         dtype=float)
    finite = distances[np.isfinite(distances)]
    values = (np.percentile(finite, percentiles) if finite.size
              else np.full(len(percentiles), np.nan))
    return np.asarray(values, dtype=float), int(distances.size - finite.size)


def median_push_time(trials) -> float:
    """The median `push_time` (s) of the trials, error trials left out; NaN if none is left."""
    times = np.array([push_time(t) for t in trials], dtype=float)
    times = times[np.isfinite(times)]
    return float(np.median(times)) if times.size else float("nan")


def push_time_ratio(trials, reference_trials) -> tuple[float, int]:
    """(the median over the specs both lists ran, paired by `statistics.pair_key` with the
    seeds of a spec averaged, of push time(trials) / push time(reference), the number of
    pairs); pairs with an error side or a zero reference time are left out; NaN without a
    pair."""
    _, times, reference = paired_values(trials, reference_trials, push_time)
    keep = reference > 0
    ratios = times[keep] / reference[keep]
    return (float(np.median(ratios)) if ratios.size else float("nan")), int(ratios.size)


def delivered_where_reference_did(trials, reference_trials) -> list[bool]:
    """Whether `trials` delivered (by the true contact point), one flag per spec that the
    reference delivered, over the specs both ran (`statistics.pair_key`); a spec counts as
    delivered when every one of its trials (seeds) was, and error trials count as not
    delivered."""
    def delivered(trial) -> float:
        return 0.0 if trial.error else float(bool(trial.success_true))

    _, condition, reference = paired_values(trials, reference_trials, delivered)
    return (condition[reference == 1.0] == 1.0).tolist()


def reference_of(evaluation, evaluations):
    """The push-time reference of `evaluation`: the first of `evaluations` whose sensor is
    REFERENCE_SENSOR on the same campaign; None without one."""
    return next((e for e in evaluations if e.sensor == REFERENCE_SENSOR
                 and e.campaign == evaluation.campaign), None)


def _cm(value: float) -> str:
    return f"{100 * value:.1f}" if np.isfinite(value) else "–"


def delivery_cells(evaluation, evaluations) -> list[str]:
    """The DELIVERY_HEADER values of `evaluation`, its reference found among `evaluations`."""
    trials = evaluation.trials
    percentiles, left_out = min_distance_percentiles(trials)
    spread = [_cm(v) for v in percentiles]
    if left_out:
        spread[-1] += f" ({left_out} left out)"
    median = median_push_time(trials)
    reference = reference_of(evaluation, evaluations)
    if reference is evaluation:
        ratio_text = delivered_text = "reference"
    elif reference is None:
        ratio_text = delivered_text = "–"
    else:
        ratio, pairs = push_time_ratio(trials, reference.trials)
        ratio_text = f"{ratio:.2f} ({pairs} pairs)" if pairs else "–"
        delivered_text = share_text(delivered_where_reference_did(trials, reference.trials))
    near = [not t.error and np.isfinite(t.summary.min_distance)
            and t.summary.min_distance < TRUE_NEAR_M for t in trials]
    return [str(len(trials)), share_text(t.success_paper for t in trials),
            share_text(t.success_true for t in trials), share_text(near), *spread,
            f"{median:.1f}" if np.isfinite(median) else "–", ratio_text, delivered_text]


def delivery_rows(evaluations, group_by: str = "none") -> tuple[list, list]:
    """(header, rows): a row per condition (its name, campaign, `delivery_cells`), the
    conditions in groups (`loading.grouped`)."""
    evaluations = list(evaluations)
    rows = [[e.condition, e.campaign, *delivery_cells(e, evaluations)]
            for _, group in grouped(evaluations, group_by) for e in group]
    return ["condition", "campaign", *DELIVERY_HEADER], rows


def delivery_markdown(evaluations, group_by: str = "none") -> str:
    return markdown_table(*delivery_rows(evaluations, group_by))
