"""`drake-push robustness`: the sensor-fault sweep (`drake_push.experiments.robustness`).

    drake-push robustness --out DIR [--noise-cm 0,1,2,3] [--dropout 0,10,30]
        [--rgbd-holes 0,10,30] [--objects box,cylinder,nonuniform_box] [--frictions mu1,mu2]
        [--targets nt] [--model DIR] [--workers N]
"""

import dataclasses
from pathlib import Path

from drake_push.arguments import (
    float_list,
    parse_frictions,
    parse_targets,
    positive_float,
    positive_int,
    split_list,
)
from drake_push.experiments.executors import make_executor
from drake_push.experiments.paper import PAPER_FRICTIONS, PAPER_OBJECTS
from drake_push.experiments.robustness import (
    DROPOUT_PERCENT,
    HOLES_PERCENT,
    NOISE_CM,
    fault_settings,
    run_sweep,
    sweep_markdown,
    sweep_trials,
)


def register(subparsers) -> None:
    """Adds `robustness` to the `drake-push` subcommands."""
    parser = subparsers.add_parser(
        "robustness", help="success of the CPM-driven robot under LiDAR noise / dropout and "
                           "RGB-D depth holes",
        description="Sensor-fault sweep: every setting runs the same trials (default: the "
                    "paper-nt grid); writes DIR/robustness.md, .json and .png.")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    parser.add_argument("--noise-cm", type=float_list, default=NOISE_CM,
                        help="LiDAR range-noise σ values (cm), e.g. 0,1,2,3 ('' skips LiDAR)")
    parser.add_argument("--dropout", type=float_list, default=DROPOUT_PERCENT,
                        help="LiDAR frame-dropout values (%%), e.g. 0,10,30")
    parser.add_argument("--rgbd-holes", type=float_list, default=HOLES_PERCENT,
                        help="RGB-D depth-hole values (%% of 8x8 blocks), e.g. 0,10,30 ('' "
                             "skips the RGB-D)")
    parser.add_argument("--objects", default=",".join(PAPER_OBJECTS))
    parser.add_argument("--frictions", default=",".join(PAPER_FRICTIONS))
    parser.add_argument("--targets", default="nt",
                        help="'X,Y' pairs separated by ';', or tt, val, nt, near-val (default: nt)")
    parser.add_argument("--max-time", type=positive_float, default=None,
                        help="simulated time limit per trial (s)")
    parser.add_argument("--model", type=Path, default=None, metavar="DIR",
                        help="CPM model folder (default: the shipped model)")
    parser.add_argument("--workers", type=positive_int, default=None)
    parser.add_argument("--no-progress", action="store_true")
    parser.set_defaults(func=cmd_robustness)


def cmd_robustness(args) -> int:
    settings = fault_settings(args.noise_cm, args.dropout, args.rgbd_holes)
    if args.max_time is not None:
        settings = [dataclasses.replace(
            s, overrides=s.overrides + (("trial.max_time", float(args.max_time)),))
            for s in settings]
    trials = sweep_trials(split_list(args.objects), parse_frictions(args.frictions),
                          parse_targets(args.targets))
    rows = run_sweep(args.out, settings, trials, args.model,
                     lambda: make_executor("process", args.workers),
                     progress=not args.no_progress)
    print(sweep_markdown(rows))
    return 0
