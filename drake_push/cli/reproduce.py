"""`drake-push evaluate`, `report` and `reproduce`: the paper's evaluation as commands.

    drake-push evaluate --system lidar --campaign paper-nt [--model DIR] --out DIR
    drake-push report DIR [DIR ...] --out REPORT_DIR [--group-by campaign|sensor|model]
    drake-push reproduce --out DIR [--quick]

`evaluate` is `drake_push.experiments.evaluate.evaluate`, `report`
`drake_push.report.markdown.write_report`, `reproduce`
`drake_push.experiments.reproduce.reproduce`.
"""

from pathlib import Path

from drake_push.arguments import add_campaign_run_arguments, positive_int, run_overrides
from drake_push.cli.train import PRECISIONS
from drake_push.experiments.evaluate import EVALUATION_FILE, evaluate
from drake_push.experiments.executors import EXECUTORS, make_executor
from drake_push.experiments.paper import PRESETS
from drake_push.experiments.reproduce import reproduce
from drake_push.report.loading import GROUP_BY
from drake_push.report.markdown import write_report
from drake_push.station.overrides import parse_override


def register(subparsers) -> None:
    """Adds `evaluate`, `report` and `reproduce` to the `drake-push` subcommands."""
    evaluate_parser = subparsers.add_parser(
        "evaluate", help="run one condition of the paper (a system on paper-tt or paper-nt)",
        description="Run a system on a test campaign with the campaign runner (resumable) and "
                    "record which condition, model and machine it was.")
    evaluate_parser.add_argument("--system", required=True,
                                 help="tactile, lidar, rgbd or a system YAML")
    evaluate_parser.add_argument("--campaign", required=True,
                                 help=f"a preset: {', '.join(PRESETS)}")
    evaluate_parser.add_argument("--model", type=Path, default=None, metavar="DIR",
                                 help="CPM model folder (default: the system's, i.e. the "
                                      "shipped model)")
    add_campaign_run_arguments(evaluate_parser)
    evaluate_parser.set_defaults(func=cmd_evaluate)

    report_parser = subparsers.add_parser(
        "report", help="tables and figures of evaluation folders, beside the paper's numbers",
        description="Write REPORT_DIR/report.md and PNG figures from evaluation folders "
                    "(any campaigns, systems and models; two folders of one condition are told "
                    "apart by their CPM models, else by their --override's).")
    report_parser.add_argument("folders", nargs="+", type=Path, metavar="DIR")
    report_parser.add_argument("--out", type=Path, required=True, metavar="REPORT_DIR")
    report_parser.add_argument("--group-by", choices=GROUP_BY, default="none",
                               help="one success, closeness and metrics table per campaign, "
                                    "sensor or CPM model, each with its own rows and columns "
                                    "(default: none, one table of all conditions)")
    report_parser.set_defaults(func=cmd_report)

    reproduce_parser = subparsers.add_parser(
        "reproduce", help="collect, train, evaluate and report the paper, resuming",
        description="The whole pipeline from data to tables in one folder; rerunning resumes.")
    reproduce_parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    reproduce_parser.add_argument("--quick", action="store_true",
                                  help="a small subset end to end in a few minutes")
    reproduce_parser.add_argument("--executor", choices=EXECUTORS, default="process")
    reproduce_parser.add_argument("--workers", type=positive_int, default=None)
    reproduce_parser.add_argument("--no-progress", action="store_true")
    reproduce_parser.add_argument("--override", action="append", default=[], metavar="PATH=VALUE",
                                  help="set a SystemConfig field in every trial of every step, "
                                       "e.g. sensors.lidar.backend=raycast (repeatable)")
    reproduce_parser.add_argument("--precision", choices=PRECISIONS,
                                  default="float32",
                                  help="the training step's arithmetic (drake-push train "
                                       "--precision; default: float32)")
    reproduce_parser.set_defaults(func=cmd_reproduce)


def cmd_evaluate(args) -> int:
    overrides = run_overrides(args)
    report = evaluate(args.system, args.campaign, args.out, args.model,
                      make_executor(args.executor, args.workers, args.address),
                      progress=not args.no_progress, overrides=overrides,
                      retry_errors=args.retry_errors)
    print(report.summary_markdown)
    print(f"wrote {args.out / EVALUATION_FILE}")
    return 1 if report.errors else 0


def cmd_report(args) -> int:
    path = write_report(args.folders, args.out, args.group_by)
    print(f"wrote {path}")
    return 0


def cmd_reproduce(args) -> int:
    log = reproduce(args.out, args.quick, args.executor, args.workers,
                    progress=not args.no_progress,
                    overrides=[parse_override(text) for text in args.override],
                    precision=args.precision)
    print(f"reproduced in {log['total_s']:.0f} s: {args.out / 'report' / 'report.md'}")
    return 0
