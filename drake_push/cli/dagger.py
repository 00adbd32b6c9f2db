"""`drake-push dagger`: rounds of on-policy data aggregation for the CPM
(`drake_push.experiments.dagger`).

    drake-push dagger --out runs/dagger --rounds 2 \\
        --expert runs/repro/data/paper-train runs/fam/family-train \\
        --val runs/repro/data/paper-val runs/fam/family-val \\
        --campaign paper-train --campaign family-train:60 [--system lidar_delivery]
        [--model DIR] [--max-time 150] [--workers N] [training options of `train`]

writes OUT/round_<r>/{<campaign>/, windows.npz, model/} and OUT/dagger.md, dagger.json.
"""

import argparse
from pathlib import Path

from drake_push.arguments import positive_float, positive_int
from drake_push.cli.train import add_training_arguments, training_config
from drake_push.experiments.dagger import DaggerPlan, RoundCampaign, rounds_markdown, run_dagger
from drake_push.experiments.executors import EXECUTORS, make_executor


def register(subparsers) -> None:
    """Adds `dagger` to the `drake-push` subcommands."""
    parser = subparsers.add_parser(
        "dagger", help="train the CPM on its own pushes: rounds of drive, log the skin, retrain",
        description="DAgger for the CPM: each round the current model drives campaigns while "
                    "the skin is logged as the truth, their windows join the training set and "
                    "the CPM is trained again. Rerunning resumes.")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    parser.add_argument("--rounds", type=positive_int, default=2,
                        help="rounds of drive + retrain (default: 2)")
    parser.add_argument("--expert", nargs="+", type=Path, required=True, metavar="DIR",
                        help="campaign folders of pushes the skin drove (training windows)")
    parser.add_argument("--val", nargs="+", type=Path, required=True, metavar="DIR",
                        help="campaign folders of the validation windows")
    parser.add_argument("--campaign", action="append", required=True, type=RoundCampaign.parse,
                        metavar="PRESET[:N]",
                        help="a preset the rounds push on, optionally N of its trials spread "
                             "evenly over it (repeatable), e.g. paper-train:78 or "
                             "family-train:60")
    parser.add_argument("--system", default="lidar_delivery",
                        help="the system whose CPM drives (default: lidar_delivery)")
    parser.add_argument("--model", type=Path, default=None, metavar="DIR",
                        help="the model that drives round 1 (default: the shipped CPM)")
    parser.add_argument("--max-time", type=positive_float, default=150.0,
                        help="simulated time limit of the rounds' pushes (s; default: 150)")
    parser.add_argument("--executor", choices=EXECUTORS, default="process")
    parser.add_argument("--workers", type=positive_int, default=None)
    add_training_arguments(parser)
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    parser.set_defaults(func=cmd_dagger)


def cmd_dagger(args) -> int:
    plan = DaggerPlan(expert=args.expert, val=args.val, campaigns=args.campaign,
                      rounds=args.rounds, system=args.system,
                      start_model=str(args.model) if args.model is not None else None,
                      max_time=args.max_time, training=training_config(args))
    results = run_dagger(plan, args.out,
                         lambda: make_executor(args.executor, args.workers),
                         progress=not args.no_progress)
    print(rounds_markdown(results))
    print(f"wrote {args.out / 'dagger.md'}, {args.out / 'dagger.json'}")
    return 0
