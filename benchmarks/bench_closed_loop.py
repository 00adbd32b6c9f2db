"""Real-time factor of the tactile closed loop against the plant alone, in one process.

For each paper object the tactile system (skin + RPS + OmniBase) pushes towards (2, 2) for
SIM_TIME seconds while the base command is recorded at every plant step. The baseline is the
same plant driven by that recorded command through a C++ TrajectorySource: the same physics
and contacts, no skin, no controller, no Python. Runs alternate and the median wall time of each
is kept, so machine noise hits both alike. Prints both real-time factors and the cost of skin +
controller + base as a fraction of the plant's time, by wall time and by the process's CPU time
(the steadier of the two when other processes share the cores); "skin alone" is the CPU cost of
the plant with only the skin attached (driven by the same command), over the plant alone. Goals (issue 17): closed-loop
RTF >= 40 and skin + RPS + base <= 10 % of the plant.

The memory allocator is the process's: run it as
`LD_PRELOAD=/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4 python benchmarks/...` to see the
loop under tcmalloc (benchmarks/bench_allocator.py compares allocators).

`--baseline DIR` also runs, in the same process and alternating with the others, the closed loop
with the station's Python systems (skin, RPS, OmniBase, contact-distance monitor) of another
checkout DIR (e.g. `git worktree add /tmp/before <commit>`), and prints its CPU overhead and the
loop's CPU time against it: a change to those systems measured without a second process.

    python benchmarks/bench_closed_loop.py [--sim-time 60] [--repeats 3] [--baseline DIR]
"""

import argparse
import contextlib
import importlib.util
import os
import statistics
import time
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_push.station import builder as station_builder
from drake_push.station.builder import build_system
from drake_push.station.config import SystemConfig
from drake_push.experiments.trial import configure
from drake_push.sim.objects import OBJECTS
from drake_push.sensing.tactile import TactileSkin
from drake_push.sim.world import add_world
from drake_push.station.poses import add_base_pose
from drake_push.station.timing import sensing_offset


def recorded_command(config: SystemConfig, sim_time: float) -> PiecewisePolynomial:
    """The closed loop's base command [q, v] at every plant step, as a zero-order hold."""
    system = build_system(config, [2.0, 2.0])
    simulator = Simulator(system.diagram)
    simulator.Initialize()
    context = system.omni_base.GetMyContextFromRoot(simulator.get_context())
    step = config.world.plant.time_step
    times, commands = [], []
    for k in range(int(round(sim_time / step)) + 1):
        simulator.AdvanceTo(k * step)
        times.append(k * step)
        commands.append(system.omni_base.get_desired_state_output_port().Eval(context).copy())
    return PiecewisePolynomial.ZeroOrderHold(times, np.array(commands).T)


def closed_loop(config: SystemConfig, _command) -> Simulator:
    return Simulator(build_system(config, [2.0, 2.0]).diagram)


BASELINE_SYSTEMS = {"TactileSkin": "sensing/tactile.py",
                    "ReactivePushingController": "control/rps.py",
                    "OmniBase": "sim/omni_base.py",
                    "ContactDistanceMonitor": "station/monitor.py"}
"""The builder's Python systems a `--baseline` checkout supplies, and their files in it."""


def baseline_systems(tree: Path) -> dict:
    """The classes of BASELINE_SYSTEMS loaded from the checkout `tree` as modules of their own
    (their imports of the rest of drake_push resolve to this checkout)."""
    classes = {}
    for name, path in BASELINE_SYSTEMS.items():
        spec = importlib.util.spec_from_file_location(f"baseline_{name}",
                                                      tree / "drake_push" / path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        classes[name] = getattr(module, name)
    return classes


@contextlib.contextmanager
def systems_in_builder(classes: dict):
    """`build_system` building with `classes` in place of its own, for the block."""
    own = {name: getattr(station_builder, name) for name in classes}
    for name, cls in classes.items():
        setattr(station_builder, name, cls)
    try:
        yield
    finally:
        for name, cls in own.items():
            setattr(station_builder, name, cls)


def baseline_loop(classes: dict):
    def make(config: SystemConfig, command) -> Simulator:
        with systems_in_builder(classes):
            return closed_loop(config, command)
    return make


def plant_alone(config: SystemConfig, command) -> Simulator:
    builder = DiagramBuilder()
    world = add_world(builder, config.world)
    source = builder.AddSystem(TrajectorySource(command))
    builder.Connect(source.get_output_port(), world.plant.get_desired_state_input_port(world.base))
    return Simulator(builder.Build())


def plant_and_skin(config: SystemConfig, command) -> Simulator:
    """The plant alone plus the tactile skin reading it (its outputs unused): the skin's own
    cost, apart from the controller's and the base's."""
    builder = DiagramBuilder()
    world = add_world(builder, config.world)
    source = builder.AddSystem(TrajectorySource(command))
    builder.Connect(source.get_output_port(), world.plant.get_desired_state_input_port(world.base))
    skin = builder.AddSystem(TactileSkin(world.bumper_geometries, world.object_geometries,
                                         config.tactile, offset=sensing_offset(config)))
    builder.Connect(world.plant.get_contact_results_output_port(),
                    skin.get_contact_results_input_port())
    builder.Connect(add_base_pose(builder, world).get_output_port(),
                    skin.get_base_pose_input_port())
    return Simulator(builder.Build())


def wall_time(make, config, command, sim_time) -> float:
    return timed(make, config, command, sim_time)[0]


def timed_push(config: SystemConfig, sim_time: float) -> tuple[float, float, np.ndarray]:
    """(wall s, CPU s, the object's final position in the world (m)) of the closed loop of
    `config` pushing towards (2, 2) for `sim_time` simulated seconds, Initialize included."""
    system = build_system(config, [2.0, 2.0])
    simulator = Simulator(system.diagram)
    start, cpu = time.perf_counter(), time.process_time()
    simulator.Initialize()
    simulator.AdvanceTo(sim_time)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu
    plant = system.world.plant
    context = plant.GetMyContextFromRoot(simulator.get_context())
    body = plant.GetBodyByName(system.world.object_body_name, system.world.object)
    return wall, cpu, plant.EvalBodyPoseInWorld(context, body).translation()


def timed(make, config, command, sim_time) -> tuple[float, float]:
    """(wall, CPU) seconds of simulating `sim_time` s of the Diagram `make` builds."""
    simulator = make(config, command)
    simulator.Initialize()
    start, cpu = time.perf_counter(), time.process_time()
    simulator.AdvanceTo(sim_time)
    return time.perf_counter() - start, time.process_time() - cpu


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sim-time", type=float, default=60.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--baseline", type=Path, default=None,
                        help="a checkout whose Python systems the loop is also timed with")
    args = parser.parse_args()
    baseline = None if args.baseline is None else baseline_loop(baseline_systems(args.baseline))
    print("load average (1, 5, 15 min): " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    print(f"{'object':16s} {'plant RTF':>10s} {'loop RTF':>10s} {'loop/plant':>11s} "
          f"{'overhead':>9s} {'CPU overhead':>13s} {'skin alone':>11s}"
          + ("" if baseline is None else f" {'baseline CPU':>13s} {'CPU vs base':>12s}"))
    ratios, cpu_ratios, loops, base_ratios, versus = [], [], [], [], []
    for name in OBJECTS:
        config = configure(SystemConfig(), name, "mu1")
        command = recorded_command(config, args.sim_time)
        plant_runs, loop_runs, skin_runs, base_runs = [], [], [], []
        for _ in range(args.repeats):
            plant_runs.append(timed(plant_alone, config, command, args.sim_time))
            loop_runs.append(timed(closed_loop, config, command, args.sim_time))
            skin_runs.append(timed(plant_and_skin, config, command, args.sim_time))
            if baseline is not None:
                base_runs.append(timed(baseline, config, command, args.sim_time))
        skin_cpu = statistics.median(c for _, c in skin_runs)
        plant, loop = (statistics.median(w for w, _ in runs) for runs in (plant_runs, loop_runs))
        plant_cpu, loop_cpu = (statistics.median(c for _, c in runs)
                               for runs in (plant_runs, loop_runs))
        ratios.append(loop / plant)
        cpu_ratios.append(loop_cpu / plant_cpu)
        loops.append(args.sim_time / loop)
        line = (f"{name:16s} {args.sim_time / plant:10.1f} {args.sim_time / loop:10.1f} "
                f"{loop / plant:10.3f}x {100 * (loop / plant - 1):8.1f}% "
                f"{100 * (loop_cpu / plant_cpu - 1):12.1f}% "
                f"{100 * (skin_cpu / plant_cpu - 1):10.1f}%")
        if baseline is not None:
            base_cpu = statistics.median(c for _, c in base_runs)
            base_ratios.append(base_cpu / plant_cpu)
            versus.append(loop_cpu / base_cpu)
            line += f" {100 * (base_cpu / plant_cpu - 1):12.1f}% {loop_cpu / base_cpu:11.3f}x"
        print(line)
    print(f"mean cost of skin + RPS + OmniBase: {100 * (np.mean(ratios) - 1):.1f}% of the "
          f"plant's wall time, {100 * (np.mean(cpu_ratios) - 1):.1f}% of its CPU time (goal "
          f"<= 10%); mean closed-loop RTF {np.mean(loops):.1f}x (goal >= 40x)")
    if baseline is not None:
        print(f"baseline ({args.baseline}): {100 * (np.mean(base_ratios) - 1):.1f}% of the "
              f"plant's CPU time; the loop's CPU time is {np.mean(versus):.3f}x the baseline's")


if __name__ == "__main__":
    main()
