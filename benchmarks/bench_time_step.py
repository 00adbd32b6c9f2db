"""The plant and a closed loop at a longer plant time step against the default 10 ms, in one
process (`world.plant.time_step`).

For each paper object, each time step pushes towards (2, 2) for SIM_TIME seconds: the plant
alone, driven by the loop's own recorded command (`bench_closed_loop.py`), and the whole loop of
`--system` (the skin-driven `tactile` by default). Runs alternate between the time steps and the
median CPU time of each is kept, so machine noise hits both alike. Printed per object: the
real-time factors by CPU time, the ratio longer / default (below 1: the longer step is cheaper),
and how far apart the loops leave the object (the pushes' agreement).

    python benchmarks/bench_time_step.py [--time-step 0.02] [--system tactile]
        [--sim-time 60] [--repeats 2]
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

DEFAULT_STEP = 0.01


def with_time_step(config: SystemConfig, step: float) -> SystemConfig:
    config = copy.deepcopy(config)  # MultibodyPlantConfig is no dataclass: set it on a copy
    config.world.plant.time_step = step
    return config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time-step", type=float, default=0.02,
                        help="the plant time step (s) compared with the default 0.01")
    parser.add_argument("--system", default="tactile", help="the loop's shipped system")
    parser.add_argument("--sim-time", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    if not 0 < args.time_step <= 0.05:
        parser.error(f"--time-step must be in (0, 0.05] s, got {args.time_step}")
    steps = (DEFAULT_STEP, args.time_step)
    print("load average (1, 5, 15 min): " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(f"{args.system}, {args.sim_time:g} s per push, time steps {steps[0]:g} / "
          f"{steps[1]:g} s, {args.repeats} runs of each, in turn; RTF by CPU time")
    print(f"{'object':16s} {'plant RTF':>15s} {'ratio':>7s} {'loop RTF':>15s} {'ratio':>7s} "
          f"{'objects apart at the end':>25s}")
    for name in OBJECTS:
        base = configure(load_system_config(args.system), name, "mu1")
        configs = {step: with_time_step(base, step) for step in steps}
        commands = {step: recorded_command(configs[step], args.sim_time) for step in steps}
        cpu = {(step, what): [] for step in steps for what in ("plant", "loop")}
        ends = {}
        for _ in range(args.repeats):
            for step in steps:
                cpu[step, "plant"].append(timed(plant_alone, configs[step], commands[step],
                                                args.sim_time)[1])
                _, seconds, ends[step] = timed_push(configs[step], args.sim_time)
                cpu[step, "loop"].append(seconds)
        median = {key: statistics.median(values) for key, values in cpu.items()}
        line = f"{name:16s}"
        for what in ("plant", "loop"):
            short, long = median[steps[0], what], median[steps[1], what]
            line += (f" {args.sim_time / short:6.1f} / {args.sim_time / long:5.1f}"
                     f" {long / short:6.2f}x")
        apart = np.linalg.norm(ends[steps[0]][:2] - ends[steps[1]][:2])
        print(f"{line} {100 * apart:22.2f} cm")


if __name__ == "__main__":
    main()
