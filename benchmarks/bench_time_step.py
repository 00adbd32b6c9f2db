"""The plant and a closed loop at a longer plant time step, or with triangle contact surfaces,
against the defaults (10 ms, polygons), in one process (`world.plant.time_step`,
`world.plant.contact_surface_representation`).

For each paper object, the default and the candidate each push towards (2, 2) for SIM_TIME
seconds: the plant alone, driven by the loop's own recorded command (`bench_closed_loop.py`),
and the whole loop of `--system` (the skin-driven `tactile` by default, or a system YAML file;
`--baseline-system` gives the default another system).
Runs alternate between the two and the median CPU time of each is kept, so machine noise hits
both alike. Printed per object: the real-time factors by CPU time, the ratio candidate / default
(below 1: the candidate is cheaper), and how far apart the loops leave the object (the pushes'
agreement).

    python benchmarks/bench_time_step.py [--time-step 0.02] [--representation polygon]
        [--system tactile] [--sim-time 60] [--repeats 2]
    python benchmarks/bench_time_step.py --time-step 0.01 --representation triangle
    python benchmarks/bench_time_step.py --system tactile_fast --baseline-system tactile
"""

import argparse
import copy
import os
import statistics

import numpy as np
from bench_closed_loop import plant_alone, recorded_command, timed, timed_push

from drake_push.experiments.trial import configure
from drake_push.sim.objects import OBJECTS
from drake_push.station.config import SystemConfig, load_system_config

DEFAULT_STEP, DEFAULT_SURFACE = 0.01, "polygon"


def with_plant(config: SystemConfig, step: float, representation: str) -> SystemConfig:
    config = copy.deepcopy(config)  # MultibodyPlantConfig is no dataclass: set it on a copy
    config.world.plant.time_step = step
    config.world.plant.contact_surface_representation = representation
    return config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time-step", type=float, default=0.02,
                        help="the plant time step (s) compared with the default 0.01")
    parser.add_argument("--representation", choices=("polygon", "triangle"), default="polygon",
                        help="the candidate's contact-surface representation")
    parser.add_argument("--system", default="tactile",
                        help="the loop's shipped system or a system YAML file")
    parser.add_argument("--baseline-system", default=None,
                        help="the default's system, if not --system's (e.g. --system "
                             "tactile_fast --baseline-system tactile: the fast plant against "
                             "the default one)")
    parser.add_argument("--sim-time", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    settings = ((DEFAULT_STEP, DEFAULT_SURFACE), (args.time_step, args.representation))
    try:  # the world's own check of the time step
        with_plant(SystemConfig(), *settings[1]).world.validate()
    except ValueError as error:
        parser.error(f"--time-step: {error}")
    systems = (args.baseline_system or args.system, args.system)
    if settings[0] == settings[1] and systems[0] == systems[1]:
        parser.error(f"the candidate (--time-step {args.time_step}, --representation "
                     f"{args.representation}) is the default; change one of them")
    print("load average (1, 5, 15 min): " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(f"{args.sim_time:g} s per push, default / candidate: "
          + " / ".join(f"{system} at {step:g} s with {surface}s"
                       for system, (step, surface) in zip(systems, settings))
          + f", {args.repeats} runs of each, in turn; RTF by CPU time")
    print(f"{'object':16s} {'plant RTF':>15s} {'ratio':>7s} {'loop RTF':>15s} {'ratio':>7s} "
          f"{'objects apart at the end':>25s}")
    for name in OBJECTS:
        runs = (0, 1)  # the default, the candidate (the same plant setting if the systems differ)
        configs = [with_plant(configure(load_system_config(system), name, "mu1"), *setting)
                   for system, setting in zip(systems, settings)]
        commands = [recorded_command(config, args.sim_time) for config in configs]
        cpu = {(run, what): [] for run in runs for what in ("plant", "loop")}
        ends = {}
        for _ in range(args.repeats):
            for run in runs:
                cpu[run, "plant"].append(timed(plant_alone, configs[run], commands[run],
                                               args.sim_time)[1])
                _, seconds, ends[run] = timed_push(configs[run], args.sim_time)
                cpu[run, "loop"].append(seconds)
        median = {key: statistics.median(values) for key, values in cpu.items()}
        line = f"{name:16s}"
        for what in ("plant", "loop"):
            default, candidate = median[0, what], median[1, what]
            line += (f" {args.sim_time / default:6.1f} / {args.sim_time / candidate:5.1f}"
                     f" {candidate / default:6.2f}x")
        apart = np.linalg.norm(ends[0][:2] - ends[1][:2])
        print(f"{line} {100 * apart:22.2f} cm")


if __name__ == "__main__":
    main()
