"""The `drake-push` command line: the top layer of drake_push (nothing below imports it).

Each command module `drake_push/cli/<name>.py` defines `register(commands)`, where `commands`
is the argparse subparsers action: it adds its parser(s) and sets `func` on each with
`set_defaults(func=...)`; `func(args)` returns the exit code. `COMMAND_MODULES` lists them in
the order of `drake-push --help`; a new command is a new module appended there. Argument types
shared by the commands are in `drake_push.arguments`.

Bad input raises ValueError anywhere below; `main` prints it as one line and exits with 2.
"""

import argparse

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


def make_parser() -> argparse.ArgumentParser:
    """The parser of every command of COMMAND_MODULES."""
    parser = argparse.ArgumentParser(
        prog="drake-push",
        description="Sensor substitution for non-prehensile mobile pushing, in Drake.")
    commands = parser.add_subparsers(dest="command", required=True)
    for module in COMMAND_MODULES:
        module.register(commands)
    return parser


def main(argv=None) -> int:
    """Runs the command of `argv` (default: sys.argv[1:]); returns its exit code. A ValueError
    is printed as one line, exit code 2."""
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as error:
        parser.exit(2, f"drake-push: error: {error}\n")
