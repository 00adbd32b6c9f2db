"""The simulation and the CPM's training under other memory allocators.

Drake's discrete hydroelastic step allocates and frees many small blocks (the SAP problem, its
constraints and contact surfaces are rebuilt every step): under perf, glibc's malloc/free take
about a quarter of the plant's time. torch's LSTM allocates its gates' buffers anew at every
step of every batch. The allocator is chosen when a process starts (LD_PRELOAD), so each run
here is a child process; the baseline is the same child under glibc's malloc
(DRAKE_PUSH_ALLOCATOR=system, so that no process it starts gets tcmalloc either), and the runs
alternate so machine noise hits all alike.

`--workload simulation` (the default): each child simulates `--sim-time` s of a system
(default `tactile`) pushing `--object` towards (2, 2), first the plant alone, driven by the
closed loop's recorded base command (as in bench_closed_loop.py), then the closed loop itself.
`--workload training`: each child runs `train_cpm` (the default recipe, the CTE in a second
process) for `--epochs` epochs on the first `--windows` LiDAR training windows of `--data` (a
dataset .npz; random windows without it). Each child prints its wall and CPU times and a
fingerprint of what it computed (the final state; the networks' weights), which must be the
same to the bit under every allocator.

    python benchmarks/bench_allocator.py [--object box] [--system tactile] [--sim-time 30]
                                         [--repeats 3]
    python benchmarks/bench_allocator.py --workload training [--data runs/repro/data/windows.npz]
                                         [--windows 60000] [--epochs 6] [--repeats 3]
                                         [--precision float32]

Allocators looked for (Debian packages): libtcmalloc-minimal4 (gperftools' tcmalloc) and
libjemalloc2; glibc with larger per-thread caches (GLIBC_TUNABLES) is a third candidate that
needs no package. Wall times on a shared machine are noisy: compare the ratios (CPU time is the
steadier of the two when other processes hold the cores).
"""

import argparse
import glob
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time

from drake_push.allocator import ALLOCATOR_VARIABLE
from drake_push.cli.train import PRECISIONS

LIBRARY_DIRS = ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib64",
                "/usr/lib", "/usr/local/lib")
TUNABLES = "glibc.malloc.tcache_count=2000:glibc.malloc.tcache_max=65536"


def find_library(pattern: str) -> str | None:
    for directory in LIBRARY_DIRS:
        found = sorted(glob.glob(os.path.join(directory, pattern)))
        if found:
            return found[0]
    return None


def variants() -> dict[str, dict[str, str]]:
    """Allocator name -> environment additions of its child process."""
    system = {ALLOCATOR_VARIABLE: "system"}
    out = {"glibc": system, "glibc tcache": {**system, "GLIBC_TUNABLES": TUNABLES}}
    for name, pattern in (("tcmalloc", "libtcmalloc_minimal.so.4"),
                          ("jemalloc", "libjemalloc.so.2")):
        path = find_library(pattern)
        if path:
            out[name] = {"LD_PRELOAD": path}
    return out


def child(object_name: str, system_name: str, sim_time: float) -> None:
    """Runs in the child: prints one JSON line of times and the final-state fingerprints."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import numpy as np
    from pydrake.systems.analysis import Simulator

    from bench_closed_loop import plant_alone, recorded_command
    from drake_push.experiments.trial import configure
    from drake_push.station.builder import build_system
    from drake_push.station.config import load_system_config

    config = configure(load_system_config(system_name), object_name, "mu1")
    command = recorded_command(config, sim_time)
    out = {}
    for label, make in (("plant", lambda: plant_alone(config, command)),
                        ("loop", lambda: Simulator(build_system(config, [2.0, 2.0]).diagram))):
        simulator = make()
        simulator.Initialize()
        wall, cpu = time.perf_counter(), time.process_time()
        simulator.AdvanceTo(sim_time)
        out[label] = {"wall": time.perf_counter() - wall, "cpu": time.process_time() - cpu}
        discrete = simulator.get_context().get_discrete_state()
        state = np.concatenate([discrete.get_vector(i).value()
                                for i in range(discrete.num_groups())])
        out[label]["state"] = hashlib.sha256(state.tobytes()).hexdigest()[:16]
    print(json.dumps(out))


def training_child(data: str | None, windows: int, epochs: int, precision: str) -> None:
    """Runs in the child: trains the CPM and prints one JSON line of times and the weights'
    fingerprint."""
    import numpy as np

    from drake_push.perception.dataset import load_dataset
    from drake_push.perception.training import TrainingConfig, descriptor_key, train_cpm

    if data:
        arrays, _ = load_dataset(data)
        key = descriptor_key("lidar")
        split = [arrays[f"{key}/{name}_{part}"][:windows if part == "train" else windows // 3]
                 for part in ("train", "val") for name in ("X", "l", "type")]
    else:
        rng = np.random.default_rng(0)
        split = []
        for n in (windows, windows // 3):
            split += [rng.random((n, 20, 12), dtype=np.float32), rng.uniform(-0.3, 0.3, n),
                      rng.integers(1, 3, n)]
    config = TrainingConfig(epochs=epochs, progress=False, precision=precision)
    wall, cpu = time.perf_counter(), time.process_time()
    result = train_cpm(*split, config=config)
    out = {"wall": time.perf_counter() - wall, "cpu": time.process_time() - cpu}
    digest = hashlib.sha256()
    for net in (result.model.cle, result.model.cte):
        for value in net.state_dict().values():
            digest.update(value.numpy().tobytes())
    out["state"] = digest.hexdigest()[:16]
    print(json.dumps({"training": out}))


def run_child(env_extra: dict, args) -> dict:
    env = dict(os.environ, **env_extra)
    if args.workload == "training":
        options = ["--workload", "training", "--windows", str(args.windows), "--epochs",
                   str(args.epochs), "--precision", args.precision]
        options += ["--data", args.data] if args.data else []
    else:
        options = ["--object", args.object, "--system", args.system, "--sim-time",
                   str(args.sim_time)]
    done = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", *options],
                          env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="box")
    parser.add_argument("--system", default="tactile")
    parser.add_argument("--sim-time", type=float, default=30.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workload", choices=("simulation", "training"), default="simulation")
    parser.add_argument("--data", default=None, help="training: a dataset .npz (default: random)")
    parser.add_argument("--windows", type=int, default=60000, help="training windows")
    parser.add_argument("--epochs", type=int, default=6)
    parser.add_argument("--precision", choices=PRECISIONS, default="float32",
                        help="training: the TrainingConfig.precision")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        if args.workload == "training":
            training_child(args.data, args.windows, args.epochs, args.precision)
        else:
            child(args.object, args.system, args.sim_time)
        return
    print("load average (1, 5, 15 min): " + " ".join(f"{x:.2f}" for x in os.getloadavg()))
    found = variants()
    runs = {name: [] for name in found}
    for _ in range(args.repeats):
        for name, env in found.items():  # alternate
            runs[name].append(run_child(env, args))
    parts = ("training",) if args.workload == "training" else ("plant", "loop")
    base = {k: {m: statistics.median(r[k][m] for r in runs["glibc"]) for m in ("wall", "cpu")}
            for k in parts}
    if args.workload == "training":
        print(f"train_cpm in {args.precision}, {args.epochs} epochs on {args.windows} windows "
              f"({args.data or 'random'}), median of {args.repeats} (ratio = time / glibc's)")
        print(f"{'allocator':14s} {'wall s':>8s} {'ratio':>6s} {'cpu':>6s}")
    else:
        print(f"{args.system} pushing {args.object}, {args.sim_time:g} s simulated, median of "
              f"{args.repeats} (RTF = simulated / wall time; ratio = time / glibc's)")
        print(f"{'allocator':14s} {'plant RTF':>9s} {'ratio':>6s} {'cpu':>6s}   "
              f"{'loop RTF':>8s} {'ratio':>6s} {'cpu':>6s}")
    for name, rs in runs.items():
        row = f"{name:14s}"
        for k in parts:
            wall = statistics.median(r[k]["wall"] for r in rs)
            cpu = statistics.median(r[k]["cpu"] for r in rs)
            shown = wall if args.workload == "training" else args.sim_time / wall
            row += (f" {shown:9.1f} {wall / base[k]['wall']:5.2f}x "
                    f"{cpu / base[k]['cpu']:5.2f}x  ")
        print(row)
    same = all(len({r[k]["state"] for rs in runs.values() for r in rs}) == 1 for k in parts)
    what = "networks" if args.workload == "training" else "final states"
    print(f"{what} identical under every allocator: {'yes' if same else 'NO'}")
    if not same:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
