"""`drake-push run`, `demo` and `systems`: one trial, the demo's two trials, the shipped
systems."""

import sys
from pathlib import Path

from pydrake.geometry import Meshcat, MeshcatParams

from drake_push.arguments import finite_float, positive_float
from drake_push.experiments.plotting import plot_trials
from drake_push.experiments.summary import paper_success, true_success
from drake_push.experiments.trial import configure, run_trial
from drake_push.io import write_text_atomic
from drake_push.io.record import add_record_arguments, record_trial
from drake_push.replay import add_trial_markers
from drake_push.sim.objects import OBJECTS
from drake_push.sim.world import FRICTION_SETS
from drake_push.station.config import available_systems, load_system_config
from drake_push.station.overrides import apply_overrides, parse_override


def _add_trial_arguments(parser, defaults: dict,
                         with_system: bool = True) -> None:
    if with_system:
        parser.add_argument("--system", default=defaults.get("system", "tactile"),
                            help=f"a shipped system ({', '.join(available_systems())}) or a "
                                 "YAML file")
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
                        help="write a self-contained Meshcat replay to this file (the robot "
                             "and object, the target, the true contact point and, where a CPM "
                             "drives, the estimated one, and the object's path)")
    parser.add_argument("--plot", type=Path, default=None,
                        help="write a PNG of the paths, the contact and the target")
    parser.add_argument("--progress", action="store_true", help="show a progress bar")
    parser.add_argument("--override", action="append", default=[], metavar="PATH=VALUE",
                        help="set a SystemConfig field, e.g. sensors.lidar.backend=raycast "
                             "(repeatable)")


def _run_one(args, system_name: str):
    config = configure(load_system_config(system_name), args.object, args.friction)
    if args.override:
        config = apply_overrides(config, [parse_override(text) for text in args.override])
        config.validate()
    if args.max_time is not None:
        config.trial.max_time = args.max_time
    meshcat = None
    if args.html is not None:
        meshcat = Meshcat(MeshcatParams(host="localhost"))
    with record_trial(args, config) as (config, observers):  # --record DIR (run only)
        result = run_trial(config, args.target, system_name=Path(system_name).stem,
                           meshcat=meshcat, progress=args.progress, observers=observers)
    if meshcat is not None:
        add_trial_markers(meshcat, result.series, args.target, config.rps.contact_x)
        write_text_atomic(args.html, meshcat.StaticHtml())
    return result, config


def _cmd_run(args) -> int:
    result, config = _run_one(args, args.system)
    if args.plot is not None:
        plot_trials({result.summary.system: result}, args.plot, config.rps.contact_x)
    if args.json:
        print(result.summary.to_json())
    else:
        print(result.summary.one_line())
    if result.summary.end_reason == "error":
        print(f"error: the simulation failed: {result.summary.error}", file=sys.stderr)
        return 1
    return 0


DEMO_SYSTEMS = {"skin": "tactile", "lidar_cpm": "lidar", "delivery": "lidar_delivery"}
"""The demo's runs: label -> shipped system (the skin drives; the paper's LiDAR CPM drives; the
LiDAR CPM trained on its own pushes drives with the delivery stop)."""


def comparison_table(summaries: dict) -> str:
    """A plain-text table of TrialSummaries by label: the outcome judged by the true contact
    point and the paper's way (by the contact point the controller used), the closest approach,
    mean |l|, the CPM's estimate quality and the real-time factor."""
    header = (f"{'run':<10} {'result (true contact)':<22} {'paper':<8} {'min dist (m)':>12} "
              f"{'at (s)':>7} "
              f"{'mean |l| (m)':>12} {'l RMSE (cm)':>11} {'presence':>8} {'type':>6} "
              f"{'x RT':>5}")
    rows = [header, "-" * len(header)]
    for label, s in summaries.items():
        verdict = "success" if true_success(s) else f"fail ({s.end_reason})"
        estimate = (f"{s.l_rmse * 100:>11.2f} {s.presence_accuracy * 100:>7.1f}% "
                    f"{s.type_accuracy * 100:>5.1f}%" if s.l_rmse == s.l_rmse
                    else f"{'-':>11} {'-':>8} {'-':>6}")
        paper = "success" if paper_success(s) else "fail"
        rows.append(f"{label:<10} {verdict:<22} {paper:<8} {s.min_distance:>12.3f} "
                    f"{s.min_distance_time:>7.1f} {s.mean_abs_l:>12.3f} {estimate} "
                    f"{s.real_time_factor:>5.1f}")
    return "\n".join(rows)


def _cmd_demo(args) -> int:
    args.progress = True
    args.out.mkdir(parents=True, exist_ok=True)
    results, configs = {}, {}
    for label, system in DEMO_SYSTEMS.items():
        args.html = args.out / f"replay_{label}.html"
        print(f"{label}: pushing the {args.object} to {tuple(args.target)} with the "
              f"'{system}' system", flush=True)
        results[label], configs[label] = _run_one(args, system)
    plot = args.out / "demo.png"
    plot_trials(results, plot, configs["skin"].rps.contact_x)
    summaries = {label: result.summary for label, result in results.items()}
    write_text_atomic(args.out / "summary.json", "{" + ", ".join(
        f'"{label}": {s.to_json()}' for label, s in summaries.items()) + "}\n")
    print(comparison_table(summaries))
    replays = ", ".join(str(args.out / f"replay_{label}.html") for label in results)
    print(f"wrote {replays} (Meshcat replays), {plot} (paths, true and estimated contact), "
          f"{args.out / 'summary.json'}")
    return 0 if all(s.end_reason != "error" for s in summaries.values()) else 1


def _cmd_systems(_args) -> int:
    for name in available_systems():
        print(f"{name}: {load_system_config(name).description}")
    return 0


def register(commands) -> None:
    """Adds `run`, `demo` and `systems` to the `drake-push` subcommands."""
    run = commands.add_parser("run", help="run one trial and print its summary")
    _add_trial_arguments(run, {})
    add_record_arguments(run)
    run.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    run.set_defaults(func=_cmd_run)

    demo = commands.add_parser(
        "demo", help="the main job on built-in defaults: push the box to (2, 2) with the skin "
                     "and with the LiDAR CPM, write replays and a plot, print a comparison")
    _add_trial_arguments(demo, {}, with_system=False)
    demo.add_argument("--out", type=Path, default=Path("out/demo"),
                      help="folder for the replay, the plot and the summary")
    demo.set_defaults(func=_cmd_demo)

    systems = commands.add_parser("systems", help="list the shipped systems")
    systems.set_defaults(func=_cmd_systems)
