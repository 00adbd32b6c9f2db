"""The CPM's training cost: a candidate recipe against the recipe that trained the shipped
model, in the same process.

    python benchmarks/bench_training.py [--data runs/repro/data/windows.npz] [--rounds 3]
        [--windows 30000] [--threads 2] [--batch-size 256] [--subsample 3] [--epochs 200]
        [--network-processes 2]

Both recipes run `drake_push.perception.training.train_cpm` (CLE and CTE, and with
`--network-processes 2` the CTE in a second process, `background_fit`) on the same training
windows (the dataset's LiDAR windows, or random windows without `--data`) in interleaved rounds,
the median round kept: the shipped model's recipe (batch 256, every 3rd window per epoch, 200
epochs, both networks one after the other with 2 threads: 689 s for the paper data on this
machine) and the candidate (`TrainingConfig()` with the options given). Each round times a run
of 1 and of 3 epochs: the difference over 2 is the cost of an epoch, the rest the run's fixed
cost (starting a second process and handing it the windows). Printed: both for each recipe, the
ratio, and the projected time of a full run (fixed + epochs × per epoch; early stopping only
shortens it). Per-epoch cost is half the story: a candidate that sees each window fewer times
must be shown to reach the same validation metrics with `drake-push train` (models/README.md,
"Training cost").
"""

import argparse
import dataclasses
import statistics

import numpy as np

from drake_push.perception.dataset import load_dataset
from drake_push.perception.training import TrainingConfig, train_cpm

OLD = TrainingConfig(batch_size=256, lr=1e-3, epoch_subsample=3, epochs=200, patience=0,
                     num_threads=2, network_processes=1)
"""The recipe that trained the shipped model: 689 s on the paper data
(docs/results/reproduce.json)."""


def windows(data, count: int, seed: int = 0):
    """(X, l, type) training and validation windows: `count` training windows of the dataset's
    LiDAR split, or random ones, and a quarter as many validation windows."""
    if data is None:
        rng = np.random.default_rng(seed)

        def split(n):
            return (rng.random((n, 20, 12), dtype=np.float32), rng.random(n, np.float32),
                    rng.integers(0, 3, n))

        return split(count) + split(count // 4)
    arrays, _ = load_dataset(data)
    out = ()
    for split, n in (("train", count), ("val", count // 4)):
        out += tuple(np.ascontiguousarray(arrays[f"lidar_descriptor/{name}_{split}"][:n])
                     for name in ("X", "l", "type"))
    return out


def run_seconds(config: TrainingConfig, epochs: int, arrays) -> float:
    """Wall time (s) of `train_cpm`'s fitting of both networks, `epochs` epochs of `config`."""
    run = dataclasses.replace(config, epochs=epochs, progress=False, patience=0)
    return train_cpm(*arrays, run).wall_time


def epoch_and_fixed_seconds(config: TrainingConfig, arrays) -> tuple[float, float]:
    """(seconds per epoch, fixed seconds per run) of `config`, from runs of 1 and 3 epochs."""
    one, three = run_seconds(config, 1, arrays), run_seconds(config, 3, arrays)
    per_epoch = max(three - one, 0.0) / 2
    return per_epoch, max(one - per_epoch, 0.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None, help="a contact dataset .npz (default: random)")
    parser.add_argument("--windows", type=int, default=30000)
    parser.add_argument("--rounds", type=int, default=3)
    defaults = TrainingConfig()
    parser.add_argument("--threads", type=int, default=defaults.num_threads)
    parser.add_argument("--batch-size", type=int, default=defaults.batch_size)
    parser.add_argument("--subsample", type=int, default=defaults.epoch_subsample)
    parser.add_argument("--epochs", type=int, default=defaults.epochs)
    parser.add_argument("--network-processes", type=int, choices=(1, 2),
                        default=defaults.network_processes)
    args = parser.parse_args()
    arrays = windows(args.data, args.windows)
    new = dataclasses.replace(defaults, batch_size=args.batch_size, num_threads=args.threads,
                              epoch_subsample=args.subsample, epochs=args.epochs,
                              network_processes=args.network_processes)
    recipes = {"shipped": OLD, "candidate": new}
    times = {name: [] for name in recipes}
    run_seconds(new, 1, tuple(a[:2000] for a in arrays))  # warm-up
    for _ in range(args.rounds):
        for name, config in recipes.items():
            times[name].append(epoch_and_fixed_seconds(config, arrays))
    projected = {}
    for name, config in recipes.items():
        per_epoch = statistics.median(t[0] for t in times[name])
        fixed = statistics.median(t[1] for t in times[name])
        projected[name] = (per_epoch, fixed + config.epochs * per_epoch)
        print(f"{name:9s} batch {config.batch_size:4d}, every {config.epoch_subsample}. window, "
              f"{config.num_threads} threads, {config.network_processes} process(es): "
              f"{per_epoch:6.2f} s per epoch of {len(arrays[0])} windows + {fixed:4.1f} s per "
              f"run, {config.epochs} epochs -> {projected[name][1]:7.1f} s at most")
    (old_epoch, old_run), (new_epoch, new_run) = projected["shipped"], projected["candidate"]
    print(f"ratio candidate / shipped per epoch: {new_epoch / old_epoch:.2f}; per full run: "
          f"{new_run / old_run:.2f}")


if __name__ == "__main__":
    main()
