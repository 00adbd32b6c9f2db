"""The `drake-push` command line: the top layer of drake_push (nothing below imports it).

Each command module `drake_push/cli/<name>.py` defines `register(commands)`, where `commands`
is the argparse subparsers action: it adds its parser(s) and sets `func` on each with
`set_defaults(func=...)`; `func(args)` returns the exit code. `COMMAND_MODULES` lists them in
the order of `drake-push --help`; a new command is a new module appended there. Argument types
shared by the commands are in `drake_push.arguments`.

Bad input raises ValueError anywhere below; `main` prints it as one line and exits with 2.

Started as a command (`drake-push ...` or `python -m drake_push.cli ...`), `main` starts itself
once more on tcmalloc before a command that simulates or trains (`drake_push.allocator`: the
same results to the bit, mostly in less time; `DRAKE_PUSH_ALLOCATOR=system` keeps glibc's
malloc).
"""

import argparse
import os
import sys

from drake_push.allocator import restart_under_allocator
from drake_push.cli import (
    calibrate,
    campaign,
    dagger,
    objects,
    perceive,
    reproduce,
    robustness,
    run,
    train,
)

COMMAND_MODULES = (run, campaign, train, calibrate, dagger, reproduce, robustness, objects,
                   perceive)
"""The command modules, each with `register(commands)`."""
QUICK_COMMANDS = ("systems", "objects", "dataset", "report")
"""Commands that neither simulate nor train: they do not restart on tcmalloc (a restart costs
the ~1.4 s of importing drake_push once more)."""


def make_parser() -> argparse.ArgumentParser:
    """The parser of every command of COMMAND_MODULES."""
    parser = argparse.ArgumentParser(
        prog="drake-push",
        description="Sensor substitution for non-prehensile mobile pushing, in Drake.")
    commands = parser.add_subparsers(dest="command", required=True)
    for module in COMMAND_MODULES:
        module.register(commands)
    return parser


def started_as_command() -> bool:
    """Whether this process is the `drake-push` console script or `python -m drake_push.cli`
    (not a user's script or a test calling `main`)."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    return os.path.basename(sys.argv[0]) == "drake-push" or (
        spec is not None and spec.name == "drake_push.cli.__main__")


def main(argv=None) -> int:
    """Runs the command of `argv` (default: sys.argv[1:]); returns its exit code. A ValueError
    is printed as one line, exit code 2."""
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        if argv is None and args.command not in QUICK_COMMANDS and started_as_command():
            restart_under_allocator()
        return args.func(args)
    except ValueError as error:
        parser.exit(2, f"drake-push: error: {error}\n")
