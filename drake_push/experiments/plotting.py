"""Figures of trials (matplotlib, written to PNG)."""

from pathlib import Path

import numpy as np

from drake_push.control.rps import RpsMode, contact_points_world
from drake_push.io import save_figure


def plot_trials(results: dict, path, contact_x: float = 0.30) -> Path:
    """One PNG: the base, object and contact-point paths of each labelled TrialResult with the
    target (left), and each trial's true contact location l over time, its estimate (dashed)
    where a CPM drove, and its RPS mode (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_xy, ax_l) = plt.subplots(1, 2, figsize=(13, 5.5),
                                      gridspec_kw={"width_ratios": [1, 1.3]})
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for (label, result), color in zip(results.items(), colors):
        s = result.series
        touching = s["contact"][:, 0] > 0
        contact = contact_points_world(s["base_pose"], s["contact"][:, 1], contact_x)
        ax_xy.plot(s["base_pose"][:, 0], s["base_pose"][:, 1], "-", color=color, lw=2,
                   label=f"{label}: base")
        ax_xy.plot(s["object_pose"][:, 0], s["object_pose"][:, 1], "--", color=color, lw=1.2,
                   label=f"{label}: object")
        ax_xy.plot(contact[touching, 0], contact[touching, 1], ".", color=color, ms=2,
                   label=f"{label}: contact point")
        ax_l.plot(s["time"], np.where(touching, s["contact"][:, 1], np.nan), color=color,
                  label=f"{label}: true l (skin)")
        if "estimated_contact" in s:
            estimated = s["estimated_contact"]
            ax_l.plot(s["time"], np.where(estimated[:, 0] > 0, estimated[:, 1], np.nan), "--",
                      color=color, lw=1.2, label=f"{label}: estimated l (CPM)")
        for mode, marker in ((RpsMode.REALIGN, "|"), (RpsMode.CONTACT_LOST, "x")):
            at = s["rps_mode"] == mode
            ax_l.plot(s["time"][at], np.full(at.sum(), 0.33), marker, color=color, ms=4)
    target = next(iter(results.values())).summary.target
    ax_xy.plot(*target, "r*", ms=16, label="target")
    ax_xy.plot(0, 0, "ks", ms=7, label="start")
    ax_xy.set(xlabel="x (m)", ylabel="y (m)", title="paths in the world")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_xy.grid(alpha=0.3)
    ax_xy.legend(fontsize=7, loc="best")
    for bound in (-0.24, 0.24):
        ax_l.axhline(bound, color="0.6", ls=":", lw=1)
    ax_l.set(xlabel="time (s)", ylabel="contact location l (m)", ylim=(-0.32, 0.35),
             title="contact on the bumper (dotted: l_cr; | realignment, x contact lost)")
    ax_l.grid(alpha=0.3)
    ax_l.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)
    return Path(path)
