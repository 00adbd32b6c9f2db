"""The report's figures: min distance per target (the paper's Figs. 3 and 5), the base paths
(Fig. 6 style) and the metrics bars with the Wilcoxon brackets (Fig. 4). Panels are the objects
and friction sets the condition's trials used (the paper's first, in its order). matplotlib is
imported lazily, on the first figure."""

from pathlib import Path

import numpy as np

from drake_push.control.rps import contact_points_world
from drake_push.experiments.paper import OBJECT_TITLES, PAPER_FRICTIONS, PAPER_OBJECTS
from drake_push.io import save_figure
from drake_push.report.cells import friction_label
from drake_push.report.failures import plural
from drake_push.report.loading import Evaluation
from drake_push.report.statistics import condition_metrics, significance
from drake_push.station.config import TrialLimits

SUCCESS_DISTANCE = TrialLimits().success_distance
"""The success threshold (m) the heat maps mark."""
DPI = 110


def _figure(figsize):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def _paper_first(present, paper) -> list[str]:
    present = list(dict.fromkeys(present))
    return [p for p in paper if p in present] + [p for p in present if p not in paper]


def _objects_of(evaluation) -> list[str]:
    """The objects of the condition's trials, the paper's first in its order."""
    return _paper_first((t.object for t in evaluation.trials), PAPER_OBJECTS)


def _frictions_of(evaluation) -> list[str]:
    """The friction sets of the condition's trials, the paper's first in its order."""
    return _paper_first((t.friction for t in evaluation.trials), PAPER_FRICTIONS)


def _target_limit(evaluation) -> float:
    extent = max((max(abs(t.target[0]), abs(t.target[1])) for t in evaluation.trials),
                 default=2.0)
    return max(2.6, extent + 0.6)


def min_distance_grid(evaluation) -> dict:
    """{(object, friction): {target: (mean min true distance (m), successes by the true contact,
    trials)}} over the condition's trials (several seeds of a target are averaged)."""
    grid = {}
    for trial in evaluation.trials:
        cell = grid.setdefault(trial.cell, {}).setdefault(trial.target, [[], 0, 0])
        cell[0].append(trial.summary.min_distance)
        cell[1] += int(trial.success_true)
        cell[2] += 1
    return {c: {t: (float(np.nanmean(v[0])) if np.isfinite(v[0]).any() else float("nan"),
                    v[1], v[2]) for t, v in targets.items()}
            for c, targets in grid.items()}


def plot_min_distance(evaluation: Evaluation, path, vmax_cm: float = 25.0) -> Path:
    """The paper's Fig. 3 (Fig. 5 for the RGB-D) for one condition: the min true
    contact-to-target distance (cm) of each target as a coloured square at its (x, y), one panel
    per object (columns) and friction set (rows); red outline: not within 5 cm; grey: no contact
    (or an error)."""
    import matplotlib
    from matplotlib import colors
    from matplotlib.cm import ScalarMappable

    objects, frictions = _objects_of(evaluation), _frictions_of(evaluation)
    grid = min_distance_grid(evaluation)
    lim = _target_limit(evaluation)
    fig = _figure((4.1 * len(objects) + 1.2, 3.9 * len(frictions) + 0.6))
    axes = fig.subplots(len(frictions), len(objects), squeeze=False)
    norm = colors.Normalize(0.0, vmax_cm)
    cmap = matplotlib.colormaps["RdYlGn_r"]
    threshold = 100 * SUCCESS_DISTANCE
    size = 560.0 * (2.6 / lim) ** 2
    for row, friction in enumerate(frictions):
        for col, obj in enumerate(objects):
            ax = axes[row][col]
            cells = grid.get((obj, friction), {})
            successes = sum(v[1] for v in cells.values())
            count = sum(v[2] for v in cells.values())
            for (x, y), (distance, _, _) in sorted(cells.items()):
                d_cm = 100 * distance
                finite = np.isfinite(d_cm)
                face = cmap(norm(min(d_cm, vmax_cm))) if finite else "0.75"
                ok = finite and d_cm < threshold
                ax.scatter([x], [y], s=size, marker="s", c=[face],
                           edgecolors="k" if ok else "red", linewidths=0.6 if ok else 2.0,
                           zorder=3)
                label = "n/a" if not finite else f"{d_cm:.1f}" if d_cm < 10 else f"{d_cm:.0f}"
                ax.text(x, y, label, ha="center", va="center",
                        fontsize=8, zorder=4)
            ax.plot(0, 0, "k>", ms=8, zorder=2)
            ax.set_xlim(-lim, lim)
            ax.set_ylim(-lim, lim)
            ax.set_aspect("equal")
            ax.grid(alpha=0.3, zorder=0)
            title = f"{OBJECT_TITLES.get(obj, obj)}, {friction_label(friction)}"
            ax.set_title(title + (f": {successes}/{count} within {threshold:g} cm" if count
                                  else ": no trials"), fontsize=10)
            if row == len(frictions) - 1:
                ax.set_xlabel("target x (m)")
            if col == 0:
                ax.set_ylabel("target y (m)")
    fig.suptitle(f"{evaluation.condition}: min true contact-to-target distance per target (cm; "
                 f"red outline: not within the {threshold:g} cm success threshold; "
                 "black triangle: start, facing +x)", fontsize=10.5)
    fig.subplots_adjust(left=0.06, right=0.88, bottom=0.08, top=0.9, wspace=0.22, hspace=0.28)
    cax = fig.add_axes([0.905, 0.12, 0.018, 0.74])
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=cax, extend="max")
    bar.set_label("min contact-to-target distance (cm)")
    bar.ax.axhline(threshold, color="k", lw=2)
    bar.ax.text(2.6, threshold, f"success\n< {threshold:g} cm",
                transform=bar.ax.get_yaxis_transform(), va="center", fontsize=7)
    return save_figure(fig, path, dpi=DPI)


def plot_paths(evaluation: Evaluation, path, contact_x: float = 0.30) -> Path:
    """The base paths (x, y) of a condition's trials, one panel per object, coloured by friction
    set (dashed: failed the paper's way), targets as empty circles, each trial's last true
    contact point as a filled dot, the start (origin, facing +x) as a black triangle (Fig. 6
    style)."""
    objects = _objects_of(evaluation)
    frictions = _frictions_of(evaluation)
    palette = ["tab:purple", "goldenrod", "tab:green", "tab:red", "tab:blue", "tab:brown"]
    colour = {f: palette[i % len(palette)] for i, f in enumerate(frictions)}
    lim = _target_limit(evaluation)
    fig = _figure((4.6 * len(objects), 5.0))
    axes = fig.subplots(1, len(objects), squeeze=False)[0]
    for ax, obj in zip(axes, objects):
        trials = [t for t in evaluation.trials if t.object == obj]
        for trial in trials:
            s = trial.series
            c = colour[trial.friction]
            if "base_pose" in s and len(s["base_pose"]):
                pose = np.asarray(s["base_pose"], dtype=float).reshape(-1, 3)
                ax.plot(pose[:, 0], pose[:, 1], "-" if trial.success_paper else "--",
                        color=c, lw=1.1, alpha=0.85)
                contact = np.asarray(s.get("contact", np.zeros((0, 2))),
                                     dtype=float).reshape(-1, 2)
                touching = np.flatnonzero(contact[:, 0] > 0) if len(contact) == len(pose) \
                    else []
                if len(touching):
                    i = touching[-1]
                    point = contact_points_world(pose[i], contact[i, 1], contact_x)
                    ax.plot(point[0], point[1], "o", color=c, ms=4)
            ax.plot(*trial.target, "o", mfc="none", mec="k", ms=8, mew=1.0)
        ax.plot(0, 0, "k>", ms=8)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        failed = sum(not t.success_paper for t in trials)
        ax.set_title(f"{OBJECT_TITLES.get(obj, obj)} ({plural(len(trials), 'trial')}, "
                     f"{failed} failed)", fontsize=10)
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=colour[f], lw=1.5,
                      label=friction_label(f)) for f in frictions
               if any(t.friction == f for t in evaluation.trials)]
    handles += [Line2D([], [], color="0.3", ls="--", label="failed (paper's way)"),
                Line2D([], [], color="0.3", marker="o", ls="", ms=4,
                       label="last contact point"),
                Line2D([], [], color="k", marker="o", mfc="none", ls="", ms=8, label="target"),
                Line2D([], [], color="k", marker=">", ls="", ms=8, label="start (facing +x)")]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9,
               frameon=False)
    fig.suptitle(f"{evaluation.condition}: paths of the mobile base", fontsize=11)
    fig.subplots_adjust(left=0.05, right=0.98, bottom=0.16, top=0.88, wspace=0.18)
    return save_figure(fig, path, dpi=DPI)


def plot_metrics(evaluations, tests, path) -> Path:
    """The paper's Fig. 4: (a) mean |l| per condition (solid: true l; hatched: the estimate
    l̂ where a CPM drove), (b) ΔΘ_norm per condition, means with standard-error bars, the
    computed Wilcoxon tests as brackets with their p-values and stars."""
    fig = _figure((max(11.0, 3.2 * len(evaluations) + 3.0), 5.2))
    ax_l, ax_t = fig.subplots(1, 2)
    metrics = {e.condition: condition_metrics(e) for e in evaluations}
    names = [e.condition for e in evaluations]
    x = np.arange(len(names), dtype=float)
    width = 0.36
    positions = {}  # (condition, metric) -> (axis, bar x, top of the error bar)

    def bar(ax, xpos, stat, label, hatch, colour, key):
        mean, se, n = stat
        if n == 0:
            return False
        se = se if np.isfinite(se) else 0.0
        ax.bar(xpos, mean, width, yerr=se, capsize=4, color=colour, hatch=hatch,
               edgecolor="k", label=label)
        positions[key] = (ax, xpos, mean + se)
        return True

    labelled = set()
    for i, name in enumerate(names):
        m = metrics[name]
        cpm = m["cpm"]
        offset = width / 2 if cpm else 0.0
        for ax, metric, xpos, hatch, colour, label in (
                (ax_l, "mean_abs_l", x[i] - offset, None, "tab:blue", "true l"),
                (ax_l, "mean_abs_l_estimated", x[i] + offset, "//", "white", "estimate l̂"),
                (ax_t, "swept_angle_norm", x[i], None, "tab:orange", None)):
            if metric == "mean_abs_l_estimated" and not cpm:
                continue
            show = label if label and label not in labelled else None
            if bar(ax, xpos, m[metric], show, hatch, colour, (name, metric)):
                labelled.add(label)
        if not cpm:
            positions[(name, "mean_abs_l_controller")] = positions.get((name, "mean_abs_l"))
        else:
            positions[(name, "mean_abs_l_controller")] = positions.get(
                (name, "mean_abs_l_estimated"))
    tags = {("mean_abs_l", "mean_abs_l"): "true l: ",
            ("mean_abs_l_controller", "mean_abs_l_controller"): "l the controller used: ",
            ("mean_abs_l", "mean_abs_l_estimated"): "l vs l̂: "}
    placed = {ax_l: [], ax_t: []}  # axis -> [(lo, hi, top of the label)]
    brackets = []
    for test in tests:
        first = positions.get((test["a"], test["metric_a"]))
        second = positions.get((test["b"], test["metric_b"]))
        if test["note"] or first is None or second is None:
            continue
        lo, hi = sorted((first[1], second[1]))
        brackets.append((hi - lo, lo, hi, first[0], test))
    for _, lo, hi, ax, test in sorted(brackets, key=lambda b: b[:3]):
        scale = max(v[2] for v in positions.values() if v is not None and v[0] is ax)
        under = [v[2] for v in positions.values()
                 if v is not None and v[0] is ax and lo - 1e-9 <= v[1] <= hi + 1e-9]
        y = max(under) + 0.06 * scale
        for other_lo, other_hi, top in placed[ax]:
            if other_lo <= hi + width / 2 and lo <= other_hi + width / 2:
                y = max(y, top + 0.05 * scale)
        ax.plot([lo, lo, hi, hi], [y - 0.03 * scale, y, y, y - 0.03 * scale], "k-", lw=1)
        tag = tags.get((test["metric_a"], test["metric_b"]), "")
        ax.text((lo + hi) / 2, y + 0.01 * scale,
                f"{tag}{significance(test['pvalue'])} p = {test['pvalue']:.2g} "
                f"(n = {test['n']})", ha="center", va="bottom", fontsize=8)
        placed[ax].append((lo, hi, y + 0.09 * scale))
    for ax, ylabel, title in ((ax_l, "mean |l| (m)", "(a) mean |l| of the contact location"),
                              (ax_t, "ΔΘ_norm (rad/s)", "(b) normalised swept angle")):
        ax.set_xticks(x)
        ax.set_xticklabels(names, fontsize=9)
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
        top = max([v[2] for v in positions.values() if v is not None and v[0] is ax]
                  + [t for _, _, t in placed[ax]], default=0.0)
        ax.set_ylim(0, top * 1.25 if top > 0 else 1.0)
    if ax_l.get_legend_handles_labels()[0]:
        ax_l.legend(fontsize=8, loc="upper left")
    fig.suptitle("means ± standard errors over trials; Wilcoxon signed-rank tests: "
                 "* p < 0.05, ** p < 0.01, *** p < 0.001", fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.12, top=0.86, wspace=0.22)
    return save_figure(fig, path, dpi=DPI)
