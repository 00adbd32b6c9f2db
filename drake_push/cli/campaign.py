"""`drake-push collect`, `campaign` and `dataset`.

    drake-push collect --campaign paper-train --out DIR [--workers N]
        [--executor process|serial|ray] [--address ADDR]
    drake-push campaign --system lidar --campaign paper-nt --out DIR
    drake-push campaign --system tactile --objects box,cylinder --frictions mu1 \
        --targets "2,2;-2,0" --out DIR
    drake-push dataset --train DIR... --val DIR... --out FILE.npz
"""

import sys
from pathlib import Path

from drake_push.arguments import (
    add_campaign_run_arguments,
    parse_frictions,
    parse_seeds,
    parse_targets,
    positive_int,
    run_overrides,
    split_list,
)
from drake_push.experiments.campaign import check_specs, load_campaign_file, run_campaign
from drake_push.experiments.dataset import build_dataset
from drake_push.experiments.executors import make_executor
from drake_push.experiments.paper import (
    PAPER_FRICTIONS,
    PAPER_OBJECTS,
    PRESETS,
    RECORD_SYSTEM,
    preset_specs,
)
from drake_push.experiments.spec import grid_specs, with_overrides
from drake_push.perception.dataset import FEATURES, SENSOR_KINDS, series_key


def register(subparsers) -> None:
    """Adds `collect`, `campaign` and `dataset` to the `drake-push` subcommands."""
    presets = "; ".join(f"{name}: {text}" for name, text in PRESETS.items())
    collect = subparsers.add_parser(
        "collect", help="run a data-collection campaign (paper-train, paper-val) in parallel",
        description=f"Run a named campaign or a campaign YAML file. Presets: {presets}.")
    collect.add_argument("--campaign", required=True,
                         help=f"a preset ({', '.join(PRESETS)}) or a campaign YAML file")
    collect.add_argument("--system", default=None,
                         help=f"replace the campaign's system (presets: {RECORD_SYSTEM})")
    add_campaign_run_arguments(collect)
    _add_limit(collect)
    collect.set_defaults(func=cmd_campaign)

    campaign = subparsers.add_parser(
        "campaign", help="run a system on a preset, a campaign YAML or a custom grid",
        description=f"Run trials of one system in parallel. Presets: {presets}.")
    campaign.add_argument("--system", default=None,
                          help="a shipped system or a system YAML (required unless the "
                               "campaign file names one)")
    campaign.add_argument("--campaign", default=None,
                          help=f"a preset ({', '.join(PRESETS)}) or a campaign YAML file; "
                               "omit it for a custom grid")
    campaign.add_argument("--objects", default=None,
                          help="custom grid: comma-separated objects (default: the paper's 3)")
    campaign.add_argument("--frictions", default=None,
                          help="custom grid: comma-separated friction sets (default: mu1,mu2); "
                               "numbers pair up as OBJECT_GROUND,OBJECT_ROBOT")
    campaign.add_argument("--targets", default=None,
                          help="custom grid: 'X,Y' pairs separated by ';' or tt, val, nt, near-val")
    campaign.add_argument("--seeds", default=None, help="custom grid: seeds, e.g. 0,1,2")
    add_campaign_run_arguments(campaign)
    _add_limit(campaign)
    campaign.set_defaults(func=cmd_campaign)

    dataset = subparsers.add_parser(
        "dataset", help="turn collected campaigns into one training file of descriptor windows",
        description="Build the CPM's training windows (20 consecutive descriptors, targets at "
                    "the last step) from campaign folders, split into train and val.")
    dataset.add_argument("--train", nargs="+", type=Path, required=True, metavar="DIR",
                         help="campaign folders of the training split (e.g. paper-train)")
    dataset.add_argument("--val", nargs="+", type=Path, required=True, metavar="DIR",
                         help="campaign folders of the validation split (e.g. paper-val)")
    dataset.add_argument("--out", type=Path, required=True, help="the .npz file to write")
    dataset.add_argument("--window", type=positive_int, default=20)
    dataset.add_argument("--sensors", nargs="+", choices=SENSOR_KINDS, default=list(SENSOR_KINDS),
                         help="whose windows to build (default: both); a sensor that some "
                              "trials of a split did not record must be left out")
    dataset.add_argument("--feature", choices=FEATURES, default="norm",
                         help="what each window row holds: the paper's norms (keys "
                              "lidar_descriptor, rgbd_descriptor) or the ends' x in the base "
                              "frame (lidar_end_x, rgbd_end_x; train with --descriptor "
                              "lidar_end_x) (default: norm)")
    dataset.set_defaults(func=cmd_dataset)


def _add_limit(parser) -> None:
    parser.add_argument("--limit", type=positive_int, default=None, metavar="N",
                        help="run only the campaign's first N trials (in the preset's order; "
                             "a family preset's first N cover its classes in turn); rerun with "
                             "a larger N to extend the folder")


def specs_from_args(args) -> list:
    """The campaign's specs from parsed `collect`/`campaign` arguments."""
    grid = {name: getattr(args, name, None) for name in ("objects", "frictions", "targets",
                                                          "seeds")}
    given = [f"--{name}" for name, value in grid.items() if value is not None]
    if args.campaign is not None:
        if given:
            raise ValueError(f"{', '.join(given)} define a custom grid and cannot be combined "
                             f"with --campaign {args.campaign}")
        if args.campaign in PRESETS:
            specs = preset_specs(args.campaign, args.system, objects_dir=Path(args.out) / "objects")
        elif Path(args.campaign).suffix in (".yaml", ".yml"):
            specs = load_campaign_file(args.campaign, args.system)
        else:
            raise ValueError(f"unknown campaign {args.campaign!r}: expected one of "
                             f"{sorted(PRESETS)} or a campaign .yaml file")
    else:
        if args.system is None:
            raise ValueError("a custom grid needs --system (or give --campaign)")
        if grid["targets"] is None:
            raise ValueError("a custom grid needs --targets (e.g. '2,2;-2,0' or tt), or give "
                             "--campaign")
        specs = grid_specs(
            args.system,
            split_list(grid["objects"]) if grid["objects"] is not None else PAPER_OBJECTS,
            parse_frictions(grid["frictions"]) if grid["frictions"] is not None
            else PAPER_FRICTIONS,
            parse_targets(grid["targets"]),
            parse_seeds(grid["seeds"]) if grid["seeds"] is not None else (0,))
    limit = getattr(args, "limit", None)
    if limit is not None:
        specs = specs[:limit]
    return with_overrides(specs, run_overrides(args))


def cmd_campaign(args) -> int:
    """Runs the campaign of `args`, prints the summary table; 1 if any trial had an error."""
    specs = specs_from_args(args)
    executor = make_executor(args.executor, args.workers, args.address)
    check_specs(specs)
    report = run_campaign(specs, args.out, executor, progress=not args.no_progress,
                          retry_errors=args.retry_errors)
    for line in report.repairs:
        print(f"drake-push: store: {line}", file=sys.stderr)
    print(report.summary_markdown)
    print(f"{report.ran} trials run, {report.skipped} already in {args.out}; wrote "
          f"{Path(args.out) / 'summary.md'}")
    if report.errors:
        print(f"drake-push: {report.errors} trials failed with an error (listed in "
              f"{Path(args.out) / 'summary.md'}; rerun with --retry-errors)", file=sys.stderr)
        return 1
    return 0


def cmd_dataset(args) -> int:
    for folder in (*args.train, *args.val):
        if not folder.is_dir():
            raise ValueError(f"campaign folder {str(folder)!r} does not exist")
    keys = tuple(series_key(kind, args.feature) for kind in args.sensors)
    metadata = build_dataset(args.train, args.val, args.out, descriptor_keys=keys,
                             window=args.window)
    for key, counts in metadata["counts"].items():
        print(f"{key}: {counts}")
    print(f"wrote {args.out}")
    return 0
