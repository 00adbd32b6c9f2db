"""`drake-push calibrate`: fit the σ_l scale of a CPM with uncertainty on validation windows.

    drake-push calibrate --model runs/unc/heteroscedastic --data runs/repro/data/windows.npz \
                         --out runs/unc/heteroscedastic_calibrated [--descriptor lidar] [--by-type]

writes the model with `uncertainty.sigma_scale` (with --by-type also `sigma_scale_by_type`)
fitted (`drake_push.perception.recalibration`) and its reliability figure calibration.png to OUT
(which may be the model folder itself), and prints the 1σ / 2σ coverage before, after and
cross-fitted by trial parity.
"""

import argparse
from pathlib import Path


def register(subparsers) -> argparse.ArgumentParser:
    """Adds the `calibrate` command to an argparse subparsers object; returns its parser."""
    parser = subparsers.add_parser(
        "calibrate", help="fit the σ_l scale of a CPM with uncertainty on validation windows",
        description="Fit one factor on a CPM's σ_l so that its 1σ and 2σ coverage of the "
                    "validation windows are nearest nominal (68.3 / 95.4 %%); the networks "
                    "are kept.")
    parser.add_argument("--model", type=Path, required=True, metavar="MODEL_DIR",
                        help="a model folder trained with --uncertainty")
    parser.add_argument("--data", type=Path, required=True, metavar="FILE_OR_DIR",
                        help="dataset .npz whose validation windows the factor is fitted on")
    parser.add_argument("--out", type=Path, required=True, metavar="MODEL_DIR",
                        help="folder for the calibrated model (may be --model)")
    parser.add_argument("--descriptor", default="lidar",
                        help="which descriptor's windows: lidar or rgbd, or lidar_end_x / "
                             "rgbd_end_x for a model on the ends (default: lidar)")
    parser.add_argument("--by-type", action="store_true",
                        help="also fit one factor for each contact type the CTE estimates "
                             "(point, line), on the windows it reads as that type")
    parser.set_defaults(func=cmd_calibrate)
    return parser


def _coverage(summary: dict) -> str:
    return (f"{summary['coverage_1sigma'] * 100:.1f} % within 1σ, "
            f"{summary['coverage_2sigma'] * 100:.1f} % within 2σ")


def cmd_calibrate(args) -> int:
    """Runs `drake-push calibrate`; ValueErrors propagate (the CLI prints them)."""
    # lazy: recalibration imports torch (≈ 1 s), which no other command's parser should pay for
    from drake_push.perception.recalibration import FIGURE, calibrate_model_dir

    report = calibrate_model_dir(args.model, args.data, args.out, args.descriptor,
                                 by_type=args.by_type)
    fitted = report["fitted_on"]
    print(f"σ_l scale {report['sigma_scale']:.4f}, fitted on {fitted['windows']} validation "
          f"windows with contact ({fitted['trials']} trials); nominal 68.3 % / 95.4 %")
    for name, factor in report["sigma_scale_by_type"].items():
        print(f"  where the CTE reads a {name}: σ_l scale {factor:.4f}")
    print(f"  before:     {_coverage(report['before'])}")
    print(f"  calibrated: {_coverage(report['calibrated'])}")
    for row in report["cross_fit"]:
        print(f"  fitted on the {row['fitted_on']} ({row['sigma_scale']:.4f}), judged on the "
              f"others: {_coverage(row['judged_on_the_others'])}")
    print(f"wrote {args.out / 'model.json'}, {args.out / FIGURE}")
    return 0
