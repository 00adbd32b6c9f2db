"""Argument types and shared argument groups of the `drake-push` commands.

Each type rejects bad text with a message naming the value and what was expected: the numeric
ones raise `argparse.ArgumentTypeError` (argparse prints it with the option's name), the list
parsers (`parse_targets`, `parse_frictions`, ...) raise ValueError naming the option, which the
command line prints as one line with exit code 2.
"""

import argparse
import math
from pathlib import Path

from drake_push.experiments.executors import EXECUTORS
from drake_push.experiments.paper import TARGET_SETS
from drake_push.station.overrides import parse_override


def _parse(text: str, convert, valid, expected: str):
    try:
        value = convert(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if not valid(value):
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return value


def finite_float(text: str) -> float:
    return _parse(text, float, math.isfinite, "a finite number")


def positive_float(text: str) -> float:
    return _parse(text, float, lambda v: math.isfinite(v) and v > 0, "a positive number")


def positive_int(text: str) -> int:
    return _parse(text, int, lambda v: v >= 1, "a positive integer")


def non_negative_float(text: str) -> float:
    return _parse(text, float, lambda v: math.isfinite(v) and v >= 0, "a number >= 0")


def non_negative_int(text: str) -> int:
    return _parse(text, int, lambda v: v >= 0, "an integer >= 0")


def float_list(text: str) -> tuple:
    """'0,1,2' -> (0.0, 1.0, 2.0); '' -> () (an argparse type)."""
    if text.strip() == "":
        return ()
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}") from None


def split_list(text: str) -> list[str]:
    """'box, cylinder;x' -> ['box', 'cylinder', 'x']: items separated by ',' or ';'."""
    return [part.strip() for part in text.replace(";", ",").split(",") if part.strip()]


def parse_targets(text: str) -> list[tuple[float, float]]:
    """'2,2;-2,0' → [(2, 2), (-2, 0)]; the names tt, val, nt (the paper's sets) and near-val
    (paper-near-val's) stand for their targets and can be mixed in ('nt;3,0')."""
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
    tokens, frictions, i = split_list(text), [], 0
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
        return [int(part) for part in split_list(text)]
    except ValueError:
        raise ValueError(f"invalid --seeds {text!r}: expected integers, e.g. '0,1,2'") from None


def add_campaign_run_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of every command that runs a campaign into a folder (collect, campaign,
    evaluate): --out, --executor, --workers, --address, --override, --max-time,
    --retry-errors, --no-progress. `run_overrides(args)` reads the overrides back."""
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


def run_overrides(args) -> list[tuple[str, object]]:
    """The (dotted.path, value) overrides of `add_campaign_run_arguments`'s options."""
    overrides = [parse_override(text) for text in args.override]
    if args.max_time is not None:
        overrides.append(("trial.max_time", args.max_time))
    return overrides
