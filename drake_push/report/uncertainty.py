"""σ_l calibration in the loop: how often the CPM's own uncertainty covered its error while it
drove, measured on the trials' series, with the functions that measure it on validation
windows (`drake_push.perception.calibration`: `calibration_report`, `calibration_summary`,
`reliability_curve`, `plot_reliability`).

A sample counts where the skin and the estimate both see contact (true type > 0 and the
estimate's type, rounded, > 0): its error is l̂ − l (m; series "estimated_contact" [type, l]
against "contact" [type, l]) and its σ the series "contact_sigma" (m). A sample with a
non-finite σ is left out of the shares (counted in "σ n/a"). A condition is in the section
when some sample of some trial carries a finite σ (`has_sigma`); a model without σ records
NaN, the skin and the geometric estimator record none or NaN.

The shares are over samples, not trials: a long push weighs more. Per object (the report's
cell object: a family object's shape class) and per true type (point / line).

`drake_push.perception.calibration` imports torch; it is imported only when a condition has σ.
"""

from pathlib import Path

import numpy as np

from drake_push.report.tables import markdown_table

TYPE_NAMES = {1: "point", 2: "line"}
"""True contact types tabled on their own (`ContactType` values)."""


def trial_samples(trial) -> dict | None:
    """{"l_hat", "l_true", "sigma" (m), "type" (true ContactType value)} of the samples of
    `trial` where the skin and the estimate both see contact and both l are finite; None when
    the trial has no estimate or no σ series (an error trial, the skin driving)."""
    series = trial.series
    if trial.error or not all(k in series for k in ("contact", "estimated_contact",
                                                    "contact_sigma")):
        return None
    truth = np.asarray(series["contact"], dtype=float).reshape(-1, 2)
    estimate = np.asarray(series["estimated_contact"], dtype=float).reshape(-1, 2)
    sigma = np.asarray(series["contact_sigma"], dtype=float).ravel()
    if not len(truth) == len(estimate) == len(sigma):
        raise ValueError(f"trial {trial.path}: the series contact, estimated_contact and "
                         f"contact_sigma differ in length ({len(truth)}, {len(estimate)}, "
                         f"{len(sigma)}); expected one sample each per record instant")
    both = ((truth[:, 0] > 0) & (np.rint(estimate[:, 0]) > 0)
            & np.isfinite(truth[:, 1]) & np.isfinite(estimate[:, 1]))
    return {"l_hat": estimate[both, 1], "l_true": truth[both, 1], "sigma": sigma[both],
            "type": np.rint(truth[both, 0]).astype(int)}


def has_sigma(evaluation) -> bool:
    """Some trial of the condition recorded a finite σ_l."""
    return any("contact_sigma" in t.series
               and np.any(np.isfinite(np.asarray(t.series["contact_sigma"], dtype=float)))
               for t in evaluation.trials)


def condition_samples(evaluation) -> dict:
    """The `trial_samples` of the condition's trials joined, with "object" (the trial's cell
    object) per sample."""
    parts = [(t.object, s) for t in evaluation.trials
             if (s := trial_samples(t)) is not None]
    joined = {key: np.concatenate([s[key] for _, s in parts]) if parts else np.zeros(0)
              for key in ("l_hat", "l_true", "sigma", "type")}
    joined["type"] = joined["type"].astype(int)
    joined["object"] = (np.concatenate([np.full(len(s["l_hat"]), obj, dtype=object)
                                        for obj, s in parts]) if parts
                        else np.zeros(0, dtype=object))
    return joined


def in_loop_calibration(evaluation) -> dict:
    """`perception.calibration.calibration_report` of the condition's in-loop samples
    (`condition_samples`): "overall", "by_type" ({"point"|"line": summary}), "reliability"
    ({levels, observed}) and "by_object" ({object: calibration_summary over its samples}),
    plus "reliability_by_type" ({type: observed at the same levels})."""
    # here, not at the top: perception.calibration imports torch (module docstring)
    from drake_push.perception.calibration import (
        calibration_report,
        calibration_summary,
        reliability_curve,
    )

    s = condition_samples(evaluation)
    report = calibration_report(s["l_hat"], s["sigma"], s["l_true"], s["type"])
    report["by_object"] = {obj: calibration_summary(s["l_hat"][s["object"] == obj],
                                                    s["sigma"][s["object"] == obj],
                                                    s["l_true"][s["object"] == obj])
                           for obj in dict.fromkeys(s["object"].tolist())}
    levels = report["reliability"]["levels"]
    report["reliability_by_type"] = {
        TYPE_NAMES[kind]: reliability_curve(s["l_hat"][s["type"] == kind]
                                            - s["l_true"][s["type"] == kind],
                                            s["sigma"][s["type"] == kind], levels).tolist()
        for kind in TYPE_NAMES if np.any(s["type"] == kind)}
    return report


def _share(value: float) -> str:
    return f"{100 * value:.1f}" if np.isfinite(value) else "–"


def _row(condition: str, subset: str, summary: dict) -> list[str]:
    median = summary["median_sigma_m"]
    return [condition, subset, str(summary["windows"]), str(summary["sigma_nonfinite"]),
            f"{100 * median:.2f}" if np.isfinite(median) else "–",
            _share(summary["coverage_1sigma"]), _share(summary["coverage_2sigma"])]


def calibration_rows(reports: dict) -> tuple[list, list]:
    """(header, rows) of {condition: `in_loop_calibration`}: per condition all samples, each
    object, each true type."""
    # here, not at the top: perception.calibration imports torch (module docstring)
    from drake_push.perception.calibration import nominal_coverage

    header = ["condition", "samples of", "samples", "σ n/a", "median σ (cm)",
              f"≤ 1σ (%, nominal {100 * nominal_coverage(1.0):.1f})",
              f"≤ 2σ (%, nominal {100 * nominal_coverage(2.0):.1f})"]
    rows = []
    for condition, report in reports.items():
        rows.append(_row(condition, "all", report["overall"]))
        rows += [_row(condition, obj, summary) for obj, summary in report["by_object"].items()]
        rows += [_row(condition, f"{name} contact", summary)
                 for name, summary in report["by_type"].items()]
    return header, rows


def plot_in_loop_reliability(reports: dict, path) -> Path:
    """The reliability PNG of {condition: `in_loop_calibration`} (`plot_reliability`): panels
    "all samples", "point contact", "line contact", a curve per condition."""
    # here, not at the top: perception.calibration imports torch (module docstring)
    from drake_push.perception.calibration import plot_reliability

    panels = {"all samples": {c: (r["reliability"]["levels"], r["reliability"]["observed"])
                              for c, r in reports.items()}}
    for name in TYPE_NAMES.values():
        curves = {c: (r["reliability"]["levels"], r["reliability_by_type"][name])
                  for c, r in reports.items() if name in r["reliability_by_type"]}
        if curves:
            panels[f"{name} contact"] = curves
    return Path(plot_reliability(panels, path, title="σ_l calibration in the loop"))


def in_loop_reports(evaluations) -> dict:
    """{condition: `in_loop_calibration`} of the evaluations that carry a finite σ
    (`has_sigma`), in their order."""
    return {e.condition: in_loop_calibration(e) for e in evaluations if has_sigma(e)}


def calibration_section(evaluations, reports: dict, figure=None) -> list[str]:
    """Markdown lines of the report's in-loop calibration section: the `calibration_rows` of
    `reports` (`in_loop_reports`), the conditions without a finite σ named in one line, the
    reliability figure `figure` (a path, linked by its name; None: none). Without any report
    the section is one line saying so."""
    if not reports:
        return [("No condition recorded a finite σ_l (series `contact_sigma`): the in-loop "
                 "calibration is omitted."), ""]
    lines = [("Share of the samples whose estimate l̂ lay within 1σ and 2σ of the skin's l "
              "(σ = the CPM's σ_l at that sample), over the samples where the skin and the "
              "estimate both saw contact: all of them, per object and per true type; σ n/a: "
              "samples with a non-finite σ, left out of the shares. The figure: the observed "
              "share within k σ against the nominal one, P(|Z| ≤ k), over a range of k."), "",
             markdown_table(*calibration_rows(reports)), ""]
    without = [e.condition for e in evaluations if e.condition not in reports]
    if without:
        lines += [f"Without a finite σ_l, omitted: {', '.join(without)}.", ""]
    if figure is not None:
        lines += [f"![in-loop σ_l reliability]({Path(figure).name})", ""]
    return lines
