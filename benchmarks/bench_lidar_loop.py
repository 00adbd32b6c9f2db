"""Real-time factor of the LiDAR closed loop with the LiDAR's two backends, in one process.

For each paper object (friction set mu1) the system `--system` (default `lidar`: LiDAR ->
descriptor -> CPM -> RPS, the skin logged) pushes towards (2, 2) for `--sim-time` seconds, once
with `lidar.backend: render` (the depth renders, the default) and once with `raycast` (each beam
cast in closed form; no renderer), in turn, `--repeats` times; the median wall time of each is
kept, so machine noise hits both alike. Prints both real-time factors, their ratio, and how far
apart the object ends in the two pushes (they are not the same pushes: the returns differ by the
renders' sampling, millimetres, and the CPM's estimate can then take another course). Goal
(issue 17): LiDAR loop RTF >= 20.

    python benchmarks/bench_lidar_loop.py [--sim-time 30] [--repeats 3] [--system lidar]
"""

import argparse
import dataclasses
import os
import statistics

import numpy as np
from bench_closed_loop import timed_push

from drake_push.experiments.trial import configure
from drake_push.sim.objects import OBJECTS
from drake_push.station.config import load_system_config


def with_backend(config, backend: str):
    lidar = dataclasses.replace(config.sensors.lidar, backend=backend)
    return dataclasses.replace(config, sensors=dataclasses.replace(config.sensors, lidar=lidar))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-time", type=float, default=30.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--system", default="lidar")
    args = parser.parse_args()
    print("load average (1, 5, 15 min): " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(f"{args.system}, {args.sim_time:g} s per push, {args.repeats} runs of each, in turn")
    print(f"{'object':16s} {'render RTF':>11s} {'raycast RTF':>12s} {'raycast/render':>15s} "
          f"{'final object positions apart':>30s}")
    ratios, casts = [], []
    for name in OBJECTS:
        base = configure(load_system_config(args.system), name, "mu1")
        configs = {backend: with_backend(base, backend) for backend in ("render", "raycast")}
        walls = {backend: [] for backend in configs}
        ends = {}
        for _ in range(args.repeats):
            for backend, config in configs.items():
                wall, _, ends[backend] = timed_push(config, args.sim_time)
                walls[backend].append(wall)
        render, cast = (statistics.median(walls[b]) for b in ("render", "raycast"))
        ratios.append(cast / render)
        casts.append(args.sim_time / cast)
        apart = np.linalg.norm(ends["render"][:2] - ends["raycast"][:2])
        print(f"{name:16s} {args.sim_time / render:11.1f} {args.sim_time / cast:12.1f} "
              f"{cast / render:14.3f}x {100 * apart:27.2f} cm")
    print(f"mean wall time of raycast over render: {np.mean(ratios):.3f}x; mean raycast loop "
          f"RTF {np.mean(casts):.1f}x (goal >= 20x)")


if __name__ == "__main__":
    main()
