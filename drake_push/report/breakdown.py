"""The report's one-line-per-row figures: an overview of the conditions (`overview_markdown`)
and, per condition, the same figures per (object, friction) cell (`cells_markdown`; for a
family campaign a row per shape class), so a campaign of any objects reads the same way.

Each row: trials, the paper's verdict, the true one (counts and %), the true contact within
TRUE_NEAR_M, the in-loop l̂ RMSE against the skin's label and against the force-weighted
contact centre (`statistics.trial_metrics`) and the contact-type accuracy; error trials count
as failures and are left out of the means.
"""

import numpy as np

from drake_push.report.loading import grouped
from drake_push.report.statistics import trials_metrics
from drake_push.report.tables import cell_label, markdown_table, percent, ratio, table_cells

TRUE_NEAR_M = 0.075
"""The looser true-contact level (m) of the overview: the issue's "within 7.5 cm"."""
FIGURE_HEADER = ["trials", "paper verdict", "true verdict",
                 f"true < {100 * TRUE_NEAR_M:g} cm", "l̂ RMSE label (cm)",
                 "l̂ RMSE centre (cm)", "type acc. (%)"]


def share_text(flags) -> str:
    """"s/n = p %" of the true ones among boolean `flags`; "–" for none."""
    flags = [bool(f) for f in flags]
    counts = (sum(flags), len(flags))
    return f"{ratio(counts)} = {percent(counts)}" if flags else "–"


def _mean(stat, scale: float) -> str:
    mean, _, n = stat
    return f"{scale * mean:.1f}" if n and np.isfinite(mean) else "–"


def figure_cells(trials) -> list[str]:
    """The FIGURE_HEADER values of a list of EvalTrials."""
    trials = list(trials)
    near = [not t.error and np.isfinite(t.summary.min_distance)
            and t.summary.min_distance < TRUE_NEAR_M for t in trials]
    metrics = trials_metrics(trials)
    return [str(len(trials)), share_text(t.success_paper for t in trials),
            share_text(t.success_true for t in trials), share_text(near),
            _mean(metrics["l_rmse"], 100.0), _mean(metrics["l_rmse_centre"], 100.0),
            _mean(metrics["type_accuracy"], 100.0)]


def overview_rows(evaluations, group_by: str = "none") -> tuple[list, list]:
    """(header, rows): a row per condition (campaign, model, `figure_cells`), the conditions
    in groups (`loading.grouped`)."""
    header = ["condition", "campaign", "model", *FIGURE_HEADER]
    rows = [[e.condition, e.campaign, e.model or "–", *figure_cells(e.trials)]
            for _, group in grouped(evaluations, group_by) for e in group]
    return header, rows


def overview_markdown(evaluations, group_by: str = "none") -> str:
    return markdown_table(*overview_rows(evaluations, group_by))


def cell_rows(evaluation) -> tuple[list, list]:
    """(header, rows): a row per (object, friction) cell of the evaluation's trials (the order
    of `tables.table_cells`), then the total."""
    cells = table_cells([evaluation])
    by_cell = {c: [t for t in evaluation.trials if t.cell == c] for c in cells}
    rows = [[cell_label(c), *figure_cells(by_cell[c])] for c in cells]
    if len(cells) > 1:
        rows.append(["total", *figure_cells(evaluation.trials)])
    return ["object, friction", *FIGURE_HEADER], rows


def cells_markdown(evaluations) -> str:
    """A `cell_rows` table per condition under its heading."""
    lines = []
    for evaluation in evaluations:
        lines += [f"### {evaluation.condition}", "", markdown_table(*cell_rows(evaluation)), ""]
    return "\n".join(lines)

