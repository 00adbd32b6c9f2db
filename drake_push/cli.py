"""The `drake-push` command line."""

import argparse
import sys
from pathlib import Path

from drake_push.arguments import finite_float, positive_float
from drake_push.experiments.system import available_systems, load_system_config
from drake_push.experiments.trial import configure, run_trial
from drake_push.io import write_text_atomic
from drake_push.sim.objects import OBJECTS
from drake_push.sim.world import FRICTION_SETS


def _add_trial_arguments(parser: argparse.ArgumentParser, defaults: dict) -> None:
    parser.add_argument("--system", default=defaults.get("system", "tactile"),
                        help=f"a shipped system ({', '.join(available_systems())}) or a YAML file")
    parser.add_argument("--object", default=defaults.get("object", "box"),
                        help=f"a catalogue object ({', '.join(OBJECTS)}) or a URDF/SDFormat path")
    parser.add_argument("--friction", default=defaults.get("friction", "mu1"),
                        help=f"a friction set ({', '.join(FRICTION_SETS)}) or "
                             "'OBJECT_GROUND,OBJECT_ROBOT', e.g. 0.3,0.35")
    parser.add_argument("--target", nargs=2, type=finite_float, metavar=("X", "Y"),
                        default=defaults.get("target", [2.0, 2.0]),
                        help="target of the contact point in the world (m)")
    parser.add_argument("--max-time", type=positive_float, default=None,
                        help="simulated time limit (s); default: the system's (300 s)")
    parser.add_argument("--html", type=Path, default=None,
                        help="write a self-contained Meshcat replay to this file")
    parser.add_argument("--plot", type=Path, default=None,
                        help="write a PNG of the paths, the contact and the target")
    parser.add_argument("--progress", action="store_true", help="show a progress bar")


def _run_one(args, system_name: str):
    config = configure(load_system_config(system_name), args.object, args.friction)
    if args.max_time is not None:
        config.trial.max_time = args.max_time
    meshcat = None
    if args.html is not None:
        from pydrake.geometry import Meshcat, MeshcatParams

        meshcat = Meshcat(MeshcatParams(host="localhost"))
    result = run_trial(config, args.target, system_name=Path(system_name).stem,
                       meshcat=meshcat, progress=args.progress)
    if meshcat is not None:
        write_text_atomic(args.html, meshcat.StaticHtml())
    return result, config


def _cmd_run(args) -> int:
    result, config = _run_one(args, args.system)
    if args.plot is not None:
        from drake_push.experiments.plotting import plot_trials

        plot_trials({result.summary.system: result}, args.plot, config.rps.contact_x)
    if args.json:
        print(result.summary.to_json())
    else:
        print(result.summary.one_line())
    if result.summary.end_reason == "error":
        print(f"error: the simulation failed: {result.summary.error}", file=sys.stderr)
        return 1
    return 0


def _cmd_demo(args) -> int:
    args.html = args.out / "replay.html"
    args.plot = args.out / "trial.png"
    args.progress = True
    result, config = _run_one(args, args.system)
    from drake_push.experiments.plotting import plot_trials

    plot_trials({result.summary.system: result}, args.plot, config.rps.contact_x)
    write_text_atomic(args.out / "summary.json", result.summary.to_json() + "\n")
    print(result.summary.one_line())
    print(f"wrote {args.html} (Meshcat replay), {args.plot} (paths and contact), "
          f"{args.out / 'summary.json'}")
    return 0 if result.summary.end_reason != "error" else 1


def _cmd_systems(_args) -> int:
    for name in available_systems():
        print(f"{name}: {load_system_config(name).description}")
    return 0


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drake-push",
        description="Sensor substitution for non-prehensile mobile pushing, in Drake.")
    commands = parser.add_subparsers(dest="command", required=True)

    run = commands.add_parser("run", help="run one trial and print its summary")
    _add_trial_arguments(run, {})
    run.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    run.set_defaults(func=_cmd_run)

    demo = commands.add_parser("demo", help="the main job on built-in defaults: push the box "
                                            "to (2, 2), write a replay and a plot")
    _add_trial_arguments(demo, {})
    demo.add_argument("--out", type=Path, default=Path("out/demo"),
                      help="folder for the replay, the plot and the summary")
    demo.set_defaults(func=_cmd_demo)

    systems = commands.add_parser("systems", help="list the shipped systems")
    systems.set_defaults(func=_cmd_systems)

    from drake_push.experiments.campaign_cli import add_campaign_commands
    from drake_push.perception.train_cli import add_train_command

    add_campaign_commands(commands)
    add_train_command(commands)
    return parser


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as error:
        parser.exit(2, f"drake-push: error: {error}\n")


if __name__ == "__main__":
    sys.exit(main())
