"""Per-condition metrics (mean ± standard error over trials) and the Wilcoxon signed-rank tests
between paired conditions and within each CPM condition (docs/paper.md §5.6, Fig. 4)."""

import math
from pathlib import Path

import numpy as np

from drake_push.experiments.metrics import mean_abs_l
from drake_push.experiments.paper import PUBLISHED
from drake_push.experiments.summary import centre_rmse
from drake_push.report.loading import Evaluation, EvalTrial
from drake_push.report.tables import markdown_table
from drake_push.sim.world import friction_name

WILCOXON_PAIRS = (("contact sensor", "LiDAR TT"), ("LiDAR NT", "RGB-D NT"))
"""Conditions compared by Wilcoxon signed-rank tests, trials paired by (object, friction,
target)."""
MIN_PAIRS = 6
"""Fewest pairs a Wilcoxon test is computed on."""


def mean_se(values) -> tuple[float, float, int]:
    """(mean, standard error = sample std / √n, n) of the finite values; NaN where undefined
    (no values; SE with one value)."""
    values = np.asarray(list(values), dtype=float).ravel()
    values = values[np.isfinite(values)]
    n = len(values)
    if n == 0:
        return float("nan"), float("nan"), 0
    se = float(np.std(values, ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
    return float(values.mean()), se, n


def estimated_mean_abs_l(series) -> float:
    """Mean |l̂| (m) over the samples where the estimate sees contact (estimated type > 0); NaN
    without an estimate or without estimated contact."""
    if "estimated_contact" not in series:
        return float("nan")
    estimate = np.asarray(series["estimated_contact"], dtype=float).reshape(-1, 2)
    return mean_abs_l(np.column_stack([np.rint(estimate[:, 0]), estimate[:, 1]]))


METRICS = {
    "mean_abs_l": "mean |l| true (m)",
    "mean_abs_l_estimated": "mean |l̂| estimated (m)",
    "mean_abs_l_controller": "mean |l| the controller used (m)",
    "swept_angle_norm": "ΔΘ_norm (rad/s)",
}
"""Per-trial metrics compared across trials (keys of `trial_metrics`)."""
ESTIMATE_METRICS = ("l_rmse", "l_rmse_centre", "presence_accuracy", "type_accuracy")
"""Per-trial figures of a CPM's estimate (keys of `trial_metrics`, NaN where the skin drives)."""


def trial_metrics(trial: EvalTrial) -> dict:
    """Per-trial values: mean_abs_l (true l, the summary's), mean_abs_l_estimated (l̂ from the
    series, NaN where the skin drives), mean_abs_l_controller (l̂ where a CPM drives, else l),
    swept_angle_norm, l_rmse (against the skin's 5 cm rule label), l_rmse_centre (against the
    force-weighted contact centre: `trial_centre_rmse`), presence_accuracy, type_accuracy (the
    summary's). NaN for error trials."""
    s = trial.summary
    nan = float("nan")
    if trial.error:
        return {name: nan for name in (*METRICS, *ESTIMATE_METRICS)}
    estimated = estimated_mean_abs_l(trial.series)
    return {"mean_abs_l": float(s.mean_abs_l), "mean_abs_l_estimated": estimated,
            "mean_abs_l_controller": estimated if trial.cpm else float(s.mean_abs_l),
            "swept_angle_norm": float(s.swept_angle_norm), "l_rmse": float(s.l_rmse),
            "l_rmse_centre": trial_centre_rmse(trial),
            "presence_accuracy": float(s.presence_accuracy),
            "type_accuracy": float(s.type_accuracy)}


def trial_centre_rmse(trial: EvalTrial) -> float:
    """The trial's l̂ RMSE (m) against the contact centre: the summary's `l_rmse_centre`, or, in
    a record written before that field, `centre_rmse` of its series (NaN where the series hold
    no centre or no estimate)."""
    value = float(trial.summary.l_rmse_centre)
    series = trial.series
    if np.isfinite(value) or not trial.cpm or "contact_centre" not in series \
            or "contact" not in series:
        return value
    return centre_rmse(series["contact"], series["contact_centre"], series["estimated_contact"])


def condition_metrics(evaluation: Evaluation) -> dict:
    """Metrics of a condition: for each of METRICS and ESTIMATE_METRICS a (mean, standard error,
    n) over its trials (NaN trials left out), plus "trials" (count) and "cpm" (any trial driven
    by a CPM)."""
    return trials_metrics(evaluation.trials)


def trials_metrics(trials) -> dict:
    """`condition_metrics` of a list of EvalTrials (e.g. one cell's)."""
    trials = list(trials)
    per_trial = [trial_metrics(t) for t in trials]
    result = {"trials": len(trials), "cpm": any(t.cpm for t in trials)}
    for name in (*METRICS, *ESTIMATE_METRICS):
        result[name] = mean_se(m[name] for m in per_trial)
    return result


def _pm(stat, digits=3, scale=1.0) -> str:
    mean, se, n = stat
    if n == 0:
        return "–"
    text = f"{scale * mean:.{digits}f}"
    return text + (f" ± {scale * se:.{digits}f}" if np.isfinite(se) else "")


def metrics_markdown(evaluations) -> str:
    header = ["condition", "trials", "mean \\|l\\| true (m)", "mean \\|l̂\\| est. (m)",
              "ΔΘ_norm (rad/s)", "l̂ RMSE label (m)", "l̂ RMSE centre (m)", "presence acc. (%)",
              "type acc. (%)"]
    rows = []
    for evaluation in evaluations:
        m = condition_metrics(evaluation)
        presence = _pm(m["presence_accuracy"], 2, 100.0)
        kind = _pm(m["type_accuracy"], 2, 100.0)
        published = PUBLISHED["presence_accuracy_percent"].get(evaluation.paper_condition)
        if published is not None:
            presence += f" (paper {published:.2f})"
        published = PUBLISHED["type_accuracy_percent"].get(evaluation.paper_condition)
        if published is not None:
            kind += f" (paper {published:.2f})"
        rows.append([evaluation.condition, m["trials"], _pm(m["mean_abs_l"]),
                     _pm(m["mean_abs_l_estimated"]), _pm(m["swept_angle_norm"], 4),
                     _pm(m["l_rmse"], 4), _pm(m["l_rmse_centre"], 4), presence, kind])
    return markdown_table(header, rows)


# ---------------------------------------------------------------- Wilcoxon tests

def pair_key(trial: EvalTrial) -> tuple:
    """What pairs trials across conditions: (object file stem, friction, target); the file, not
    the table's cell, so that two family objects of one shape class stay apart."""
    return (Path(trial.spec.object).stem, friction_name(trial.spec.friction), trial.target)


def paired_values(trials_a, trials_b, metric) -> tuple[list, np.ndarray, np.ndarray]:
    """(keys, a, b): the `metric` (a key of `trial_metrics`, or a function of an EvalTrial
    giving a float) of the trials of both lists paired by `pair_key` (several trials of one
    key, e.g. seeds, are averaged), pairs with a NaN side left out; keys sorted."""
    value = metric if callable(metric) else (lambda trial: trial_metrics(trial)[metric])

    def by_key(trials):
        groups = {}
        for trial in trials:
            groups.setdefault(pair_key(trial), []).append(value(trial))
        return {k: float(np.mean(v)) for k, v in groups.items()}

    a, b = by_key(trials_a), by_key(trials_b)
    keys = sorted(k for k in set(a) & set(b) if np.isfinite(a[k]) and np.isfinite(b[k]))
    return keys, np.array([a[k] for k in keys]), np.array([b[k] for k in keys])


def wilcoxon_test(a, b, min_pairs: int = MIN_PAIRS) -> dict:
    """scipy.stats.wilcoxon(a, b) (two-sided signed-rank test of paired samples) as a dict n,
    statistic, pvalue, note; with fewer than `min_pairs` pairs (or no non-zero difference) the
    test is skipped: statistic and pvalue NaN and a note saying why."""
    from scipy.stats import wilcoxon

    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    n = len(a)
    nan = float("nan")
    if n < min_pairs:
        return {"n": n, "statistic": nan, "pvalue": nan,
                "note": f"skipped: {n} pairs (fewer than {min_pairs})"}
    if np.all(a == b):
        return {"n": n, "statistic": nan, "pvalue": nan,
                "note": "skipped: every pair is equal"}
    try:
        result = wilcoxon(a, b)
    except ValueError as error:
        return {"n": n, "statistic": nan, "pvalue": nan, "note": f"skipped: {error}"}
    return {"n": n, "statistic": float(result.statistic), "pvalue": float(result.pvalue),
            "note": ""}


def wilcoxon_tests(evaluations) -> list[dict]:
    """The report's tests, each a dict: kind ("between" conditions or "within" one), a, b (the
    compared conditions; for "within" both the same), metric_a, metric_b (keys of
    `trial_metrics`), label, and the `wilcoxon_test` fields. Between: WILCOXON_PAIRS on the true
    mean |l|, the mean |l| the controller used and ΔΘ_norm, trials paired by `pair_key`, for
    the evaluations whose `paper_condition`s are a pair, then the same between the evaluations
    of one paper condition run with different models (`load_evaluations` tells them apart).
    Within each CPM condition: true vs estimated mean |l|, paired per trial."""
    between = [(a, b) for first, second in WILCOXON_PAIRS for a in evaluations
               for b in evaluations if (a.paper_condition, b.paper_condition) == (first, second)]
    between += [(a, b) for i, a in enumerate(evaluations) for b in evaluations[i + 1:]
                if a.paper_condition == b.paper_condition]
    tests = []
    for first, second in between:
        for metric in ("mean_abs_l", "mean_abs_l_controller", "swept_angle_norm"):
            _, a, b = paired_values(first.trials, second.trials, metric)
            tests.append({"kind": "between", "a": first.condition, "b": second.condition,
                          "metric_a": metric, "metric_b": metric,
                          "label": f"{first.condition} vs {second.condition}: {METRICS[metric]}",
                          **wilcoxon_test(a, b)})
    for evaluation in evaluations:
        if not condition_metrics(evaluation)["cpm"]:
            continue
        values = [trial_metrics(t) for t in evaluation.trials if t.cpm]
        pairs = [(m["mean_abs_l"], m["mean_abs_l_estimated"]) for m in values
                 if np.isfinite(m["mean_abs_l"]) and np.isfinite(m["mean_abs_l_estimated"])]
        a = np.array([p[0] for p in pairs])
        b = np.array([p[1] for p in pairs])
        tests.append({"kind": "within", "a": evaluation.condition, "b": evaluation.condition,
                      "metric_a": "mean_abs_l", "metric_b": "mean_abs_l_estimated",
                      "label": f"{evaluation.condition}: mean |l| true vs estimated",
                      **wilcoxon_test(a, b)})
    return tests


def significance(pvalue: float) -> str:
    """The paper's stars: *** p < 0.001, ** p < 0.01, * p < 0.05, else n.s."""
    if not np.isfinite(pvalue):
        return ""
    return "***" if pvalue < 0.001 else "**" if pvalue < 0.01 else "*" if pvalue < 0.05 \
        else "n.s."


def wilcoxon_markdown(tests) -> str:
    if not tests:
        return ("No test computed: the report needs the pairs "
                + ", ".join(f"{a} + {b}" for a, b in WILCOXON_PAIRS)
                + " or a condition driven by a CPM.")
    header = ["test", "pairs", "statistic", "p-value", ""]
    rows = []
    for test in tests:
        if test["note"]:
            rows.append([test["label"].replace("|", "\\|"), test["n"], "–", "–", test["note"]])
        else:
            rows.append([test["label"].replace("|", "\\|"), test["n"],
                         f"{test['statistic']:g}", f"{test['pvalue']:.3g}",
                         significance(test["pvalue"])])
    return markdown_table(header, rows)
