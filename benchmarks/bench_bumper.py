"""The plant and the tactile closed loop with a rigid bumper against the compliant one, in one
process (`WorldConfig.bumper_compliance`).

For each paper object, each bumper pushes towards (2, 2) for SIM_TIME seconds: the plant alone,
driven by the loop's own recorded command (`bench_closed_loop.py`), and the whole tactile loop
(skin + RPS + OmniBase). Runs alternate between the two bumpers and the median CPU time of each
is kept, so machine noise hits both alike. Printed per object: the real-time factors by CPU
time and the ratio rigid / compliant (below 1: the rigid bumper is cheaper).

    python benchmarks/bench_bumper.py [--sim-time 60] [--repeats 2]
"""

import argparse
import dataclasses
import os
import statistics

from bench_closed_loop import closed_loop, plant_alone, recorded_command, timed

from drake_push.experiments.trial import configure
from drake_push.sim.objects import OBJECTS
from drake_push.station.config import SystemConfig

BUMPERS = ("compliant", "rigid")


def with_bumper(config: SystemConfig, compliance: str) -> SystemConfig:
    return dataclasses.replace(config, world=dataclasses.replace(config.world,
                                                                 bumper_compliance=compliance))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-time", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    print("load average (1, 5, 15 min): " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(f"{'object':16s} {'plant RTF compliant / rigid':>28s} {'ratio':>6s} "
          f"{'loop RTF compliant / rigid':>27s} {'ratio':>6s}")
    for name in OBJECTS:
        configs = {b: with_bumper(configure(SystemConfig(), name, "mu1"), b) for b in BUMPERS}
        commands = {b: recorded_command(configs[b], args.sim_time) for b in BUMPERS}
        cpu = {(b, what): [] for b in BUMPERS for what in ("plant", "loop")}
        for _ in range(args.repeats):
            for b in BUMPERS:
                cpu[b, "plant"].append(timed(plant_alone, configs[b], commands[b],
                                             args.sim_time)[1])
                cpu[b, "loop"].append(timed(closed_loop, configs[b], None, args.sim_time)[1])
        median = {key: statistics.median(values) for key, values in cpu.items()}
        line = f"{name:16s}"
        for what in ("plant", "loop"):
            compliant, rigid = median["compliant", what], median["rigid", what]
            line += (f" {args.sim_time / compliant:13.1f} / {args.sim_time / rigid:5.1f}"
                     f"       {rigid / compliant:5.2f}x")
        print(line)


if __name__ == "__main__":
    main()
