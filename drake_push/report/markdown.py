"""report.md: the evaluation report of evaluation folders, in the layout of the paper
(docs/paper.md §5), beside the paper's published numbers.

Success is judged two ways (`drake_push.experiments.summary`): the paper's (`paper_success`:
the contact point the controller used — the estimate where a CPM drives — came within 5 cm of
the target) and the true one (`true_success`). Error trials count as failures either way.

The report holds: an overview, a line per condition (`breakdown`), the delivery table (both
verdicts, true min-distance percentiles, push time against the contact sensor: `delivery`), the
in-loop σ_l calibration of the conditions that record σ (`uncertainty`), the success tables (ours
(paper) per object × friction, `tables`; a family object counts in its shape class's row,
`cells`), the same figures per object and friction of each condition (`breakdown`), the
failures with a short reason each (`failures`), the per-condition metrics and the Wilcoxon
signed-rank tests (`statistics`), and the figures (`figures`). With `group_by` (GROUP_BY: the
campaign, sensor or model) the success, closeness and metrics tables come one per group, each
with the rows and columns of its own conditions, e.g. two models side by side per campaign.
"""

from pathlib import Path

import numpy as np

from drake_push.experiments.paper import PAPER_COLUMNS
from drake_push.io import write_text_atomic
from drake_push.report.breakdown import TRUE_NEAR_M, cells_markdown, overview_markdown
from drake_push.report.delivery import delivery_markdown
from drake_push.report.failures import failures_markdown, plural
from drake_push.report.figures import plot_metrics, plot_min_distance, plot_paths
from drake_push.report.loading import GROUP_BY, grouped, load_evaluations
from drake_push.report.statistics import (
    MIN_PAIRS,
    metrics_markdown,
    wilcoxon_markdown,
    wilcoxon_tests,
)
from drake_push.report.tables import markdown_table, success_table_markdown, table_cells
from drake_push.report.uncertainty import (
    calibration_section,
    in_loop_reports,
    plot_in_loop_reliability,
)


def _duration(seconds) -> str:
    try:
        seconds = float(seconds)
    except (TypeError, ValueError):
        return str(seconds)
    if seconds >= 3600:
        return f"{seconds:.0f} s ({seconds / 3600:.2f} h)"
    if seconds >= 60:
        return f"{seconds:.0f} s ({seconds / 60:.1f} min)"
    return f"{seconds:.1f} s"


def _machine(value) -> str:
    if isinstance(value, dict):
        return ", ".join(f"{k}: {v}" for k, v in value.items())
    return str(value)


def header_markdown(evaluations) -> str:
    total = sum(len(e.trials) for e in evaluations)
    lines = ["# Evaluation report", "",
             (f"{plural(total, 'trial')} of {plural(len(evaluations), 'condition')}, read "
              "from:"), ""]
    for e in evaluations:
        parts = [plural(len(e.trials), "trial")]
        if e.skipped:
            parts.append(f"{plural(e.skipped, 'no-contact recording')} skipped")
        errors = sum(t.error for t in e.trials)
        if errors:
            parts.append(plural(errors, "simulation error"))
        for key in ("system", "campaign"):
            if key in e.info:
                parts.append(f"{key} {e.info[key]}")
        if e.model:
            parts.append(f"model {e.model}")
        if "system" not in e.info:
            systems = sorted({Path(t.spec.system).stem for t in e.trials})
            parts.append("system " + ", ".join(systems))
        line = f"- **{e.condition}**: `{e.folder}` ({'; '.join(parts)})"
        extra = []
        if "wall_time_s" in e.info:
            extra.append(f"wall time {_duration(e.info['wall_time_s'])}")
        if "machine" in e.info:
            extra.append(f"machine: {_machine(e.info['machine'])}")
        if "command" in e.info:
            extra.append(f"command: `{e.info['command']}`")
        if extra:
            line += "; " + "; ".join(extra)
        lines.append(line)
    return "\n".join(lines)


CLOSENESS_LEVELS_M = (0.05, 0.06, 0.075, 0.10)
"""Distances (m) at which the share of trials whose true contact point came that close is
tabled: the paper's 5 cm and looser."""


def closeness_rows(evaluations) -> list[list[str]]:
    """Per condition: the median and 90th percentile of the closest true contact-to-target
    distance, and the share of trials that came within each of CLOSENESS_LEVELS_M (error
    trials count as not reaching)."""
    rows = []
    for e in evaluations:
        distances = np.array([t.summary.min_distance if not t.error else np.inf
                              for t in e.trials], dtype=float)
        distances = np.where(np.isnan(distances), np.inf, distances)
        finite = distances[np.isfinite(distances)]
        median, p90 = ((f"{np.median(finite):.3f}", f"{np.percentile(finite, 90):.3f}")
                       if finite.size else ("–", "–"))
        shares = [f"{np.sum(distances < level)}/{len(distances)} = "
                  f"{100 * np.mean(distances < level):.1f} %" for level in CLOSENESS_LEVELS_M]
        rows.append([e.condition, str(len(distances)), median, p90, *shares])
    return rows


def closeness_markdown(evaluations) -> str:
    header = ["condition", "trials", "median (m)", "90th pct (m)",
              *[f"< {100 * level:g} cm" for level in CLOSENESS_LEVELS_M]]
    return markdown_table(header, closeness_rows(evaluations))


def _grouped_tables(evaluations, group_by: str, table) -> list[str]:
    """`table(evaluations of a group)` per group under "### <group>" (one table, no heading,
    for "none")."""
    sections = []
    for name, group in grouped(evaluations, group_by):
        if group_by != "none":
            sections += [f"### {group_by} {name}", ""]
        sections += [table(group), ""]
    return sections


def report_markdown(evaluations, tests, figures: dict, group_by: str = "none",
                    calibration: dict | None = None) -> str:
    """The text of report.md; `figures` maps "metrics", "reliability" and (condition,
    "min_distance" | "paths") to the figure files (linked relative to report.md); `group_by`
    (GROUP_BY) splits the success, closeness and metrics tables into one per group (and orders
    the overview's and the delivery table's rows by group); `calibration` the in-loop σ_l
    reports by condition (`uncertainty.in_loop_reports`; None: computed here)."""
    if calibration is None:
        calibration = in_loop_reports(evaluations)

    def link(key, alt):
        path = figures.get(key)
        return f"![{alt}]({Path(path).name})" if path else ""

    def success(judge):
        return lambda group: success_table_markdown(group, judge)

    near = f"{100 * TRUE_NEAR_M:g} cm"
    sections = [header_markdown(evaluations), "",
                "## Overview", "",
                ("A line per condition: the paper's verdict (the contact point the controller "
                 "used came within 5 cm of the target), the true one (the skin's contact point "
                 f"did), the true contact point within {near}, the in-loop l̂ RMSE against the "
                 "skin's 5 cm rule label and against the force-weighted centre of the touched "
                 "region (the continuous truth), over the samples where both see contact, and "
                 "the contact-type accuracy, means over the trials driven by a CPM."), "",
                overview_markdown(evaluations, group_by), "",
                "## Delivery", "",
                ("Did the object get there, and how fast: both verdicts (error trials count as "
                 "failures); the 10th / 50th / 90th percentile of the true contact point's "
                 "closest distance to the target over the trials whose skin touched the object "
                 "(error trials and those that never touched left out, their number beside "
                 "p90); the median push time, the trial's simulated time until it ended "
                 "(stopped, success, contact lost, or the time limit for a timeout) over all "
                 "its trials but the error trials; and, where the report has a contact-sensor "
                 "folder of the same campaign, the median over the specs both ran (object "
                 "file, friction, target; seeds averaged) of push time / the contact sensor's "
                 "push time, and the true verdict over the pushes the contact sensor delivered "
                 "(its misses are the controller's: what is left is the substitute's own "
                 "shortfall)."), "",
                delivery_markdown(evaluations, group_by), "",
                "## σ_l calibration in the loop", "",
                *calibration_section(evaluations, calibration, figures.get("reliability")),
                "## Success rates", "",
                ("Successes per object and friction set, ours (paper); a family object counts "
                 "in its shape class (\"l_shape (family)\"), on its own sampled friction pair "
                 "(\"sampled μ\"). Judged the paper's way: "
                 "the contact point the controller used (the estimate where a CPM drives) came "
                 "within 5 cm of the target (`success_estimated`, `success` in older records). "
                 "Error trials count as failures (listed under Failures)."), "",
                *_grouped_tables(evaluations, group_by, success("paper")),
                ("Judged by the true contact point (`success`: the skin's contact point came "
                 "within 5 cm of the target), paper values as above:"), "",
                *_grouped_tables(evaluations, group_by, success("true")),
                ("How close the true contact point came to the target. A CPM-driven robot "
                 "stops the moment its *estimated* contact point is within 5 cm, so its true "
                 "contact point ends near 5 cm, on either side, by the estimate's error: the "
                 "true-contact verdict at exactly 5 cm is close to a coin toss for it, and the "
                 "looser levels show how far off it stopped."), "",
                *_grouped_tables(evaluations, group_by, closeness_markdown)]
    if any(cell not in PAPER_COLUMNS for cell in table_cells(evaluations)):
        sections += [("Cells outside the paper's objects × friction sets have no paper value; "
                      "a total carries the paper's rate only where all its trials are in the "
                      "paper's cells."), ""]
    sections += ["## By object and friction", "",
                 ("The overview's figures per object (a family object's shape class) and "
                  "friction set of each condition."), "",
                 cells_markdown(evaluations)]
    sections += ["## Failures", "",
                 ("Trials that failed the paper's way or by the true contact point; min true d "
                  "is the true contact point's closest distance to the target, min est. d the "
                  "contact point the controller used."), "",
                 failures_markdown(evaluations),
                 "## Metrics", "",
                 ("Mean ± standard error over the trials (error trials left out). mean |l| over "
                  "the samples with contact (true: skin contact; estimated: the CPM's estimated "
                  "type > 0); ΔΘ_norm up to the time of the closest true approach; l̂ RMSE "
                  "against the skin's label and against the force-weighted contact centre "
                  "(samples where both see contact), presence and type accuracy per trial "
                  "(samples of the trial), then averaged; published values in parentheses."),
                 "",
                 *_grouped_tables(evaluations, group_by, metrics_markdown),
                 link("metrics", "mean |l| and swept angle per condition"), "",
                 "## Wilcoxon signed-rank tests", "",
                 ("Between the paper's paired conditions and between models of one condition, "
                  "trials paired by (object file, friction, target); within a CPM condition, "
                  "true vs estimated mean |l| of each trial. scipy.stats.wilcoxon "
                  f"(two-sided); tests with fewer than {MIN_PAIRS} pairs are skipped."), "",
                 wilcoxon_markdown(tests), "",
                 "## Min distance to the target per target", ""]
    for e in evaluations:
        sections += [f"### {e.condition}", "",
                     link((e.condition, "min_distance"), f"min distance, {e.condition}"), ""]
    sections += ["## Paths of the mobile base", ""]
    for e in evaluations:
        sections += [f"### {e.condition}", "",
                     link((e.condition, "paths"), f"paths, {e.condition}"), ""]
    return "\n".join(sections).rstrip() + "\n"


def write_report(eval_dirs, out_dir, group_by: str = "none") -> Path:
    """Reads the evaluation folders `eval_dirs` (one condition each, `load_evaluations`) and
    writes `out_dir/report.md` (`report_markdown`, tables grouped by `group_by`) with the
    figures min_distance_<slug>.png and paths_<slug>.png per condition, metrics.png and, where a
    condition records σ_l, reliability.png beside it (every file atomically). Returns the
    report's path. ValueError if `group_by` is not one of GROUP_BY, a folder does not exist,
    has no finished trials, or two folders are the same condition with the same model."""
    if group_by not in GROUP_BY:
        raise ValueError(f"group_by must be one of {list(GROUP_BY)}, got {group_by!r}")
    evaluations = load_evaluations(eval_dirs)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    tests = wilcoxon_tests(evaluations)
    figures, slugs = {}, set()
    for e in evaluations:
        slug, i = e.slug, 2
        while slug in slugs:
            slug, i = f"{e.slug}_{i}", i + 1
        slugs.add(slug)
        figures[(e.condition, "min_distance")] = plot_min_distance(
            e, out_dir / f"min_distance_{slug}.png")
        figures[(e.condition, "paths")] = plot_paths(e, out_dir / f"paths_{slug}.png")
    figures["metrics"] = plot_metrics(evaluations, tests, out_dir / "metrics.png")
    calibration = in_loop_reports(evaluations)
    if calibration:
        figures["reliability"] = plot_in_loop_reliability(calibration,
                                                          out_dir / "reliability.png")
    return write_text_atomic(out_dir / "report.md",
                             report_markdown(evaluations, tests, figures, group_by, calibration))
