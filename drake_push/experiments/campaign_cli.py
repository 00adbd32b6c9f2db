"""The `collect` and `campaign` commands of `drake-push`.

    drake-push collect --campaign paper-train --out DIR [--workers N]
        [--executor process|serial|ray] [--address ADDR]
    drake-push campaign --system lidar --campaign paper-nt --out DIR
    drake-push campaign --system tactile --objects box,cylinder --frictions mu1 \
        --targets "2,2;-2,0" --out DIR

`drake_push.cli` adds them with `add_campaign_commands(subparsers)`; `python -m
drake_push.experiments.campaign_cli ...` runs them on their own. Bad input raises ValueError,
which the caller turns into one line and exit code 2.
"""

import argparse
import sys
from pathlib import Path

from drake_push.arguments import positive_float, positive_int
from drake_push.experiments.campaign import (
    EXECUTORS,
    PRESETS,
    RECORD_SYSTEM,
    TARGET_SETS,
    check_specs,
    grid_specs,
    load_campaign_file,
    make_executor,
    parse_override,
    preset_specs,
    run_campaign,
    with_overrides,
)


def _split(text: str) -> list[str]:
    return [part.strip() for part in text.replace(";", ",").split(",") if part.strip()]


def parse_targets(text: str) -> list[tuple[float, float]]:
    """'2,2;-2,0' → [(2, 2), (-2, 0)]; the names tt, val, nt stand for the paper's sets and can
    be mixed in ('nt;3,0')."""
    targets = []
    for part in (p.strip() for p in text.split(";")):
        if part in TARGET_SETS:
            targets += TARGET_SETS[part]
            continue
        try:
            x, y = (float(v) for v in part.split(","))
        except ValueError:
            raise ValueError(f"invalid target {part!r} in --targets {text!r}: expected 'X,Y' "
                             f"pairs separated by ';' (e.g. '2,2;-2,0') or one of "
                             f"{', '.join(TARGET_SETS)}") from None
        targets.append((x, y))
    return targets


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parse_frictions(text: str) -> list[str]:
    """'mu1,mu2' → ['mu1', 'mu2']; consecutive numbers pair up as one custom set:
    'mu1,0.3,0.4' → ['mu1', '0.3,0.4']."""
    tokens, frictions, i = _split(text), [], 0
    while i < len(tokens):
        if not _is_number(tokens[i]):
            frictions.append(tokens[i])
            i += 1
        elif i + 1 < len(tokens) and _is_number(tokens[i + 1]):
            frictions.append(f"{tokens[i]},{tokens[i + 1]}")
            i += 2
        else:
            raise ValueError(f"invalid --frictions {text!r}: numbers must come in pairs "
                             "OBJECT_GROUND,OBJECT_ROBOT (e.g. 'mu1,0.3,0.35')")
    return frictions


def parse_seeds(text: str) -> list[int]:
    try:
        return [int(part) for part in _split(text)]
    except ValueError:
        raise ValueError(f"invalid --seeds {text!r}: expected integers, e.g. '0,1,2'") from None


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, required=True,
                        help="campaign folder: trials/, manifest.jsonl, summary.md; rerunning "
                             "the command skips the trials already there")
    parser.add_argument("--executor", choices=EXECUTORS, default="process",
                        help="where trials run: a local process pool (default), this process, "
                             "or a Ray cluster")
    parser.add_argument("--workers", type=positive_int, default=None,
                        help="processes of the pool (default: one per core); with ray, the "
                             "tasks in flight")
    parser.add_argument("--address", default=None,
                        help="Ray cluster address (default: RAY_ADDRESS or a local instance)")
    parser.add_argument("--override", action="append", default=[], metavar="PATH=VALUE",
                        help="set a SystemConfig field for every trial, e.g. "
                             "trial.max_time=60 (repeatable)")
    parser.add_argument("--max-time", type=positive_float, default=None,
                        help="simulated time limit per trial (s); same as "
                             "--override trial.max_time=T")
    parser.add_argument("--retry-errors", action="store_true",
                        help="run again the trials recorded with an error")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def add_campaign_commands(subparsers) -> None:
    """Adds `collect` and `campaign` to the `drake-push` subcommands."""
    presets = "; ".join(f"{name}: {text}" for name, text in PRESETS.items())
    collect = subparsers.add_parser(
        "collect", help="run a data-collection campaign (paper-train, paper-val) in parallel",
        description=f"Run a named campaign or a campaign YAML file. Presets: {presets}.")
    collect.add_argument("--campaign", required=True,
                         help=f"a preset ({', '.join(PRESETS)}) or a campaign YAML file")
    collect.add_argument("--system", default=None,
                         help=f"replace the campaign's system (presets: {RECORD_SYSTEM})")
    _add_run_arguments(collect)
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
                          help="custom grid: 'X,Y' pairs separated by ';' or tt, val, nt")
    campaign.add_argument("--seeds", default=None, help="custom grid: seeds, e.g. 0,1,2")
    _add_run_arguments(campaign)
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
    dataset.set_defaults(func=cmd_dataset)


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
            specs = preset_specs(args.campaign, args.system)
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
        from drake_push.experiments.campaign import PAPER_FRICTIONS, PAPER_OBJECTS

        specs = grid_specs(
            args.system,
            _split(grid["objects"]) if grid["objects"] is not None else PAPER_OBJECTS,
            parse_frictions(grid["frictions"]) if grid["frictions"] is not None
            else PAPER_FRICTIONS,
            parse_targets(grid["targets"]),
            parse_seeds(grid["seeds"]) if grid["seeds"] is not None else (0,))
    overrides = [parse_override(text) for text in args.override]
    if args.max_time is not None:
        overrides.append(("trial.max_time", args.max_time))
    return with_overrides(specs, overrides)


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
    from drake_push.perception.dataset import build_dataset

    for folder in (*args.train, *args.val):
        if not folder.is_dir():
            raise ValueError(f"campaign folder {str(folder)!r} does not exist")
    metadata = build_dataset(args.train, args.val, args.out, window=args.window)
    for key, counts in metadata["counts"].items():
        print(f"{key}: {counts}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":  # python -m ... runs the whole drake-push command line
    from drake_push.cli import main

    raise SystemExit(main())
