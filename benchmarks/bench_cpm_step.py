"""Cost of the CPM's update with its networks in numpy (`WindowNetworks`, the System's path)
against torch (the same networks through `nn.LSTM`, as before), in one process.

Two measurements, each taking the two in turn so that a change of the machine's load hits
both alike:
  - one window, called in a loop (`cpm_step`, median of `--calls` calls each) for every shipped
    model: the networks' cost with warm caches;
  - inside the closed loop: the system `--system` (default `lidar`) with the `--override`s
    pushes each paper object (mu1) towards (2, 2) for `--sim-time` s, `--repeats` times with
    each path. Printed: the time spent in `cpm_step` per update, the loop's CPU time, their
    ratios (numpy over torch) and the loop's real-time factor by CPU time (medians). Between
    two updates the plant and the sensors run, so the networks start with cold caches; that is
    the cost a trial pays.
The estimates differ by float32 rounding (tests/test_window_networks.py), so the two pushes
of an object need not be the same push; their final object positions are printed apart.

    python benchmarks/bench_cpm_step.py [--sim-time 30] [--repeats 2] [--calls 300]
        [--system lidar] [--override sensors.lidar.backend=raycast ...]
"""

import argparse
import os
import statistics
import time

import numpy as np
from bench_closed_loop import timed_push

import drake_push.perception.cpm_system as cpm_system
from drake_push.experiments.trial import configure
from drake_push.perception.checkpoint import load_cpm
from drake_push.perception.window_networks import WindowNetworks
from drake_push.resources import data_dir
from drake_push.sim.objects import OBJECTS
from drake_push.station.config import load_system_config
from drake_push.station.overrides import apply_overrides, parse_override

SHIPPED = ("cpm", "cpm_dagger", "cpm_dagger_sigma")


def one_window_rows(calls: int) -> None:
    rng = np.random.default_rng(0)
    print(f"{'model':18s} {'torch ms':>9s} {'numpy ms':>9s} {'numpy/torch':>12s}")
    for name in SHIPPED:
        model = load_cpm(data_dir("models") / name)
        networks = WindowNetworks.of_model(model)
        window = rng.uniform(0.05, 0.5, (model.descriptor.window, model.descriptor.S))
        times = {"torch": [], "numpy": []}
        with cpm_system.single_torch_thread():
            for _ in range(calls):
                for path, nets in (("torch", None), ("numpy", networks)):
                    start = time.perf_counter()
                    cpm_system.cpm_step(model, window, model.descriptor.window, "none", nets)
                    times[path].append(time.perf_counter() - start)
        torch_ms, numpy_ms = (1e3 * statistics.median(times[p]) for p in ("torch", "numpy"))
        print(f"{name:18s} {torch_ms:9.3f} {numpy_ms:9.3f} {numpy_ms / torch_ms:11.3f}x")


class StepTimer:
    """Adds up the wall time and the calls of `cpm_system.cpm_step`, which the System's update
    looks up at each call. With `torch` set, Systems made from then on have no numpy networks
    (`WindowNetworks.of_model` gives None), so their updates take the System's torch path."""

    def __init__(self):
        self.original, self.of_model = cpm_system.cpm_step, WindowNetworks.of_model
        self.seconds, self.calls, self.torch = 0.0, 0, False
        cpm_system.cpm_step = self
        WindowNetworks.of_model = classmethod(
            lambda cls, model: None if self.torch else self.of_model(model))

    def __call__(self, *args, **kwargs):
        start = time.perf_counter()
        result = self.original(*args, **kwargs)
        self.seconds += time.perf_counter() - start
        self.calls += 1
        return result


def loop_rows(system: str, overrides, sim_time: float, repeats: int) -> None:
    timer = StepTimer()
    print(f"{system} {' '.join(f'{p}={v}' for p, v in overrides)}, {sim_time:g} s per push, "
          f"{repeats} runs of each path, in turn")
    print(f"{'object':16s} {'torch ms/update':>16s} {'numpy ms/update':>16s} {'ratio':>7s} "
          f"{'torch CPU s':>12s} {'numpy CPU s':>12s} {'ratio':>7s} {'RTF torch':>10s} "
          f"{'RTF numpy':>10s} {'ends apart':>11s}")
    step_ratios, cpu_ratios, rtfs = [], [], []
    for name in OBJECTS:
        config = apply_overrides(configure(load_system_config(system), name, "mu1"), overrides)
        per_update, cpu, ends = {"torch": [], "numpy": []}, {"torch": [], "numpy": []}, {}
        for _ in range(repeats):
            for path in ("torch", "numpy"):
                timer.torch, timer.seconds, timer.calls = path == "torch", 0.0, 0
                _, seconds, ends[path] = timed_push(config, sim_time)
                per_update[path].append(1e3 * timer.seconds / max(timer.calls, 1))
                cpu[path].append(seconds)
        step = {p: statistics.median(v) for p, v in per_update.items()}
        loop = {p: statistics.median(v) for p, v in cpu.items()}
        step_ratios.append(step["numpy"] / step["torch"])
        cpu_ratios.append(loop["numpy"] / loop["torch"])
        apart = np.linalg.norm(ends["torch"][:2] - ends["numpy"][:2])
        rtfs.append((sim_time / loop["torch"], sim_time / loop["numpy"]))
        print(f"{name:16s} {step['torch']:16.3f} {step['numpy']:16.3f} {step_ratios[-1]:6.3f}x "
              f"{loop['torch']:12.2f} {loop['numpy']:12.2f} {cpu_ratios[-1]:6.3f}x "
              f"{rtfs[-1][0]:10.1f} {rtfs[-1][1]:10.1f} {100 * apart:8.2f} cm")
    print(f"mean numpy/torch: CPM update {np.mean(step_ratios):.3f}x, loop CPU time "
          f"{np.mean(cpu_ratios):.3f}x; loop RTF by CPU time (Initialize included) "
          f"{np.mean([r[0] for r in rtfs]):.1f} -> {np.mean([r[1] for r in rtfs]):.1f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-time", type=float, default=30.0)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--calls", type=int, default=300)
    parser.add_argument("--system", default="lidar")
    parser.add_argument("--override", action="append", default=[], type=parse_override,
                        metavar="PATH=VALUE")
    args = parser.parse_args()
    print("load average (1, 5, 15 min): " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    one_window_rows(args.calls)
    loop_rows(args.system, args.override, args.sim_time, args.repeats)


if __name__ == "__main__":
    main()
