"""Where the CLE's error comes from: one recorded push, its skin label, the CPM's estimate and the
RPS's sideways command.

Reads one trial of a campaign folder recorded with the LiDAR (e.g. a reproduction's paper-val),
runs the CPM on its LiDAR windows and writes a PNG: the whole push on top (label, estimate, the
windows `label_flicker_mask` marks), a few seconds of it below with the RPS's v_y. It prints the
CLE RMSE inside and outside the flickering windows of that push.

    python docs/results/label_flicker.py --campaign runs/repro/data/paper-val \\
        --object nonuniform_box --friction mu2 --target 3 3 --zoom 25 31 \\
        --out docs/results/label_flicker.png
"""

import argparse
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    import pydrake  # noqa: F401  (before torch)

    from drake_push.arguments import finite_float
    from drake_push.experiments.store import TrialStore, load_trial
    from drake_push.io import save_figure
    from drake_push.perception.checkpoint import load_cpm
    from drake_push.perception.dataset import build_windows
    from drake_push.perception.models import predict_windows
    from drake_push.perception.cpm_metrics import cle_errors_by_flicker, label_flicker_mask
    from drake_push.station.config import CpmConfig

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", type=Path, required=True,
                        help="campaign folder whose trials recorded lidar_descriptor")
    parser.add_argument("--model", type=Path, default=None,
                        help="CPM folder (default: the shipped models/cpm)")
    parser.add_argument("--object", default="nonuniform_box")
    parser.add_argument("--friction", default="mu2")
    parser.add_argument("--target", nargs=2, type=finite_float, default=[3.0, 3.0],
                        metavar=("X", "Y"), help="the trial's target (m)")
    parser.add_argument("--zoom", nargs=2, type=finite_float, default=[25.0, 31.0],
                        metavar=("START", "END"), help="time span of the lower plot (s)")
    parser.add_argument("--out", type=Path, default=Path("label_flicker.png"))
    args = parser.parse_args(argv)
    target, zoom = tuple(args.target), tuple(args.zoom)

    records = TrialStore(args.campaign).records().values()
    chosen = [r for r in records if r.spec.object == args.object
              and r.spec.friction == args.friction and tuple(r.spec.target) == target]
    if not chosen:
        parser.error(f"{args.campaign} has no trial of {args.object} {args.friction} {target}")
    series = load_trial(chosen[0].path).series
    model_dir = args.model or CpmConfig().resolved_model_dir()
    model = load_cpm(model_dir)
    window = model.descriptor.window
    X, l, kind = build_windows([series], "lidar_descriptor", window)
    _, _, l_hat = predict_windows(model, X)
    trial = np.zeros(len(l), int)
    flicker = label_flicker_mask(l, kind, trial)
    split = cle_errors_by_flicker(l_hat, l, kind, trial)
    time = series["time"][window - 1:]
    v_y = series["twist"][window - 1:, 1]
    print(f"{chosen[0].spec.name}: "
          f"{split['windows_fraction'] * 100:.0f} % of its windows flicker, holding "
          f"{split['squared_error_share'] * 100:.0f} % of the squared error; CLE RMSE "
          f"{split['cle_rmse_flicker_m'] * 100:.1f} cm there, "
          f"{split['cle_rmse_steady_m'] * 100:.1f} cm elsewhere")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(12, 7))
    touching = kind > 0
    for ax in (top, bottom):
        ax.plot(time[touching], l[touching], "k.", ms=3, label="skin label l")
        ax.plot(time, l_hat, "r-", lw=1, label="CPM estimate l̂ (LiDAR)")
        ax.fill_between(time, -0.3, 0.3, where=flicker, color="orange", alpha=0.15, lw=0,
                        label="within 1 s of a label jump > 5 cm")
        ax.set(ylabel="l (m)", ylim=(-0.3, 0.3))
        ax.grid(alpha=0.3)
    top.set(title=f"{args.object}, {args.friction}, target {target}: CLE RMSE "
                  f"{split['cle_rmse_flicker_m'] * 100:.1f} cm in the flicker, "
                  f"{split['cle_rmse_steady_m'] * 100:.1f} cm elsewhere")
    top.legend(fontsize=8, loc="lower right")
    bottom.set_xlim(*zoom)
    twin = bottom.twinx()
    twin.step(time, v_y, "g-", where="post", lw=1)
    twin.set_ylabel("RPS v_y (m/s)", color="g")
    bottom.set(xlabel="time (s)", title="zoomed: the label swaps ends as the RPS slides sideways")
    fig.tight_layout()
    save_figure(fig, args.out, dpi=100)
    plt.close(fig)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
