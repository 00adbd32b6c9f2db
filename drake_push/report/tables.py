"""Success tables: counts per (object, friction) cell, shared by the report and the campaign
summary.

A trial's cell is its object and its friction (`drake_push.report.cells.trial_cell`: a
catalogue object by its file stem, a family object by its shape class; a friction by its set's
name, "0.3,0.35" is "mu1", or "sampled" for a family object's own pair). Both tables take their
rows and columns from the cells the trials used; the report's shows the paper's published count
(docs/paper.md §5.6) beside ours only in the paper's own cells of the paper's own conditions.
Verdicts come from `drake_push.experiments.summary` (`paper_success`, `true_success`).
"""

from drake_push.experiments.paper import PAPER_COLUMNS, PUBLISHED
from drake_push.experiments.summary import verdict
from drake_push.report.cells import cell_label, trial_cell

__all__ = ["cell_label", "trial_cell"]  # re-exported: the cells' names where the tables are

NO_PAPER_VALUE = "–"
"""The paper's value of a paper cell that the paper did not publish for the condition."""


def count_cells(outcomes) -> dict:
    """{cell: (successes, trials)} of (cell, success) pairs, cells in first-seen order."""
    counts = {}
    for cell, success in outcomes:
        s, n = counts.get(cell, (0, 0))
        counts[cell] = (s + int(bool(success)), n + 1)
    return counts


def ratio(counts, empty: str = "–") -> str:
    """"s/n" of (successes, trials); `empty` for no trials."""
    s, n = counts
    return f"{s}/{n}" if n else empty


def percent(counts) -> str:
    s, n = counts
    return f"{100.0 * s / n:.2f} %" if n else "–"


def markdown_table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


# ---------------------------------------------------------------- campaign summary

def object_friction_table(pairs, judge: str = "true") -> list[str]:
    """Markdown lines of one system's successes (`verdict(summary, judge)`) of (spec, summary)
    pairs: a row per object (a family object's shape class), a column per friction set,
    totals; ends with a blank line."""
    pairs = list(pairs)
    counts = count_cells((trial_cell(spec), verdict(summary, judge)) for spec, summary in pairs)
    objects = list(dict.fromkeys(obj for obj, _ in counts))
    frictions = list(dict.fromkeys(friction for _, friction in counts))

    def total(cells):
        cells = [counts.get(c, (0, 0)) for c in cells]
        return (sum(s for s, _ in cells), sum(n for _, n in cells))

    lines = ["| object | " + " | ".join(frictions) + " | total |",
             "|---" * (len(frictions) + 2) + "|"]
    for obj in objects:
        row = [ratio(counts.get((obj, f), (0, 0)), "") for f in frictions]
        lines.append(f"| {obj} | " + " | ".join(row)
                     + f" | {ratio(total((obj, f) for f in frictions), '')} |")
    column = [ratio(total((o, f) for o in objects), "") for f in frictions]
    everything = total(counts)
    return lines + ["| total | " + " | ".join(column) + f" | {ratio(everything)} "
                    f"({percent(everything)}) |", ""]


# ---------------------------------------------------------------- report

def table_cells(evaluations) -> list[tuple[str, str]]:
    """The cells of the report's success tables: those any condition's trials used, the
    paper's in its column order first, then the others sorted by object and friction."""
    used = {t.cell for e in evaluations for t in e.trials}
    return [c for c in PAPER_COLUMNS if c in used] + sorted(used - set(PAPER_COLUMNS))


def success_counts(trials, judge: str = "paper") -> dict:
    """{cell: (successes, trials)} of an evaluation's trials (`verdict(summary, judge)`;
    error trials are failures), plus "total" over all of them."""
    counts = count_cells((t.cell, verdict(t.summary, judge)) for t in trials)
    counts["total"] = (sum(s for s, _ in counts.values()), sum(n for _, n in counts.values()))
    return counts


def paper_cell_value(condition: str, cell):
    """The paper's (successes, trials) of `cell` in `condition`; NO_PAPER_VALUE for a paper
    cell the paper published no count of for this (paper) condition; None where the paper has
    nothing to compare (a condition or a cell that is not the paper's)."""
    published = PUBLISHED["success"].get(condition)
    if published is None or cell not in PAPER_COLUMNS:
        return None
    return published["cells"].get(cell, NO_PAPER_VALUE)


def paper_total_value(condition: str, cells) -> float | None:
    """The paper's total success rate (%) of `condition` if all its trials' `cells` are the
    paper's, else None."""
    published = PUBLISHED["success"].get(condition)
    if published is None or not all(c in PAPER_COLUMNS for c in cells):
        return None
    return published.get("total_percent")


def format_cell(ours, paper=None) -> str:
    """"ours (paper)" of (successes, trials) pairs, e.g. "24/24 (23/24)"; "–" for no trials;
    "(–)" where `paper` is NO_PAPER_VALUE, nothing added where it is None."""
    text = ratio(ours)
    if paper is None:
        return text
    if paper == NO_PAPER_VALUE:
        return text + f" ({NO_PAPER_VALUE})"
    return text + f" ({paper[0]}/{paper[1]})"


def format_total(ours, paper_percent=None) -> str:
    text = f"{ratio(ours)} = {percent(ours)}" if ours[1] else "–"
    return text + (f" ({paper_percent:.2f} %)" if paper_percent is not None else "")


def success_table_rows(evaluations, judge: str = "paper") -> tuple[list, list]:
    """(header, rows) of the report's success table: a row per condition, a column per cell
    the trials used (`table_cells`) as "ours (paper)" (`paper_cell_value` of the evaluation's
    `paper_condition`), and the total over all the condition's trials (the paper's rate beside
    it where `paper_total_value` has one)."""
    cells = table_cells(evaluations)
    header = ["condition"] + [cell_label(c) for c in cells] + ["total"]
    rows = []
    for evaluation in evaluations:
        counts = success_counts(evaluation.trials, judge)
        used = [c for c in counts if c != "total"]
        paper = evaluation.paper_condition
        row = [evaluation.condition]
        row += [format_cell(counts.get(c, (0, 0)), paper_cell_value(paper, c)) for c in cells]
        row.append(format_total(counts["total"], paper_total_value(paper, used)))
        rows.append(row)
    return header, rows


def success_table_markdown(evaluations, judge: str = "paper") -> str:
    """The success table (see `success_table_rows`) as markdown."""
    return markdown_table(*success_table_rows(evaluations, judge))
