"""The last centimetres of one push, with and without the RPS's heading look-ahead.

Reads the trial of one object, friction and target from two or more campaign folders (e.g. a
`drake-push evaluate` of `lidar_delivery` with `--override rps.heading_lookahead=0.0` and one
without) and writes a PNG with a column per folder, from the moment the estimated contact point
is first within `--from` of the target: the true and the estimated contact point's distance to
the target, the skin's l against the CPM's l̂, and the heading error γ of the controller's law
(on the estimate, with the folder's look-ahead) beside the commanded turn rate ω.

    python docs/results/heading_near_target.py runs/eval/lidardel_pm_paper-val \\
        runs/eval/lidardel_la0.1_paper-val --lookahead 0 0.1 \\
        --object box --friction mu1 --target -3 -3 \\
        --out docs/results/heading_lookahead/near_target.png
"""

import argparse
import dataclasses
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    import pydrake  # noqa: F401  (before torch)

    from drake_push.arguments import finite_float
    from drake_push.control.rps import RpsParams, contact_points_world, heading_error
    from drake_push.experiments.store import TrialStore, load_trial
    from drake_push.io import save_figure

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("campaigns", nargs="+", type=Path, metavar="DIR")
    parser.add_argument("--lookahead", nargs="+", type=finite_float, required=True,
                        metavar="R", help="each folder's rps.heading_lookahead (m), in order")
    parser.add_argument("--object", default="box")
    parser.add_argument("--friction", default="mu1")
    parser.add_argument("--target", nargs=2, type=finite_float, default=[-3.0, -3.0],
                        metavar=("X", "Y"), help="the trial's target (m)")
    parser.add_argument("--from", dest="start", type=finite_float, default=0.1,
                        help="start where the estimated distance first falls below this (m)")
    parser.add_argument("--span", type=finite_float, default=30.0, help="seconds shown")
    parser.add_argument("--out", type=Path, default=Path("near_target.png"))
    args = parser.parse_args(argv)
    target = tuple(args.target)
    if len(args.lookahead) != len(args.campaigns):
        parser.error(f"--lookahead has {len(args.lookahead)} values for "
                     f"{len(args.campaigns)} folders: give one per folder")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, len(args.campaigns), figsize=(6 * len(args.campaigns), 8),
                             squeeze=False, sharey="row")
    for column, campaign, lookahead in zip(axes.T, args.campaigns, args.lookahead):
        chosen = [r for r in TrialStore(campaign).records().values()
                  if r.spec.object == args.object and r.spec.friction == args.friction
                  and tuple(r.spec.target) == target]
        if not chosen:
            parser.error(f"{campaign} has no trial of {args.object} {args.friction} {target}")
        trial = load_trial(chosen[0].path)
        params = dataclasses.replace(RpsParams(), heading_lookahead=lookahead)
        s = trial.series
        pose, contact, estimate = s["base_pose"], s["contact"], s["estimated_contact"]
        true_d = np.linalg.norm(np.asarray(target) - contact_points_world(
            pose, contact[:, 1], params.contact_x), axis=1)
        error = np.asarray(target) - contact_points_world(pose, estimate[:, 1], params.contact_x)
        est_d = np.linalg.norm(error, axis=1)
        gamma = np.array([heading_error(e, p[2], params) for e, p in zip(error, pose)])
        close = np.flatnonzero((estimate[:, 0] > 0) & (est_d < args.start))
        t0 = s["time"][close[0]] if len(close) else s["time"][0]
        shown = (s["time"] >= t0) & (s["time"] <= t0 + args.span)
        t = s["time"][shown]
        top, middle, bottom = column
        top.plot(t, true_d[shown] * 100, "k-", label="true contact point")
        top.plot(t, est_d[shown] * 100, "r-", lw=1, label="estimated contact point")
        top.axhline(5.0, color="g", ls="--", lw=1, label="5 cm")
        top.set(ylabel="distance to target (cm)", ylim=(0, 25),
                title=f"{campaign.name}: heading look-ahead {lookahead:g} m\n"
                      f"{trial.summary.end_reason} at {trial.summary.sim_time:.1f} s, true "
                      f"point's closest {trial.summary.min_distance * 100:.1f} cm")
        middle.plot(t, contact[shown, 1], "k.", ms=3, label="skin l")
        middle.plot(t, estimate[shown, 1], "r-", lw=1, label="CPM l̂")
        middle.set(ylabel="l (m)", ylim=(-0.3, 0.3))
        bottom.plot(t, gamma[shown], "b-", lw=1, label="heading error γ on l̂ (rad)")
        bottom.plot(t, s["twist"][shown, 2] * 10, "m-", lw=1, label="ω × 10 (rad/s)")
        bottom.set(xlabel="time (s)", ylim=(-1.6, 1.6))
        for ax in column:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    save_figure(fig, args.out, dpi=100)
    plt.close(fig)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
