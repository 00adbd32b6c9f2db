"""The CPM's training cost: one epoch of a candidate recipe against the recipe that trained the
shipped model, in the same process.

    python benchmarks/bench_training.py [--data runs/repro/data/windows.npz] [--rounds 3]
        [--windows 30000] [--threads 2] [--batch-size 1024] [--subsample 3] [--epochs 200]

Both recipes fit the same networks (CLE and CTE, `drake_push.perception.fitting.fit_network`)
on the same training windows (the dataset's LiDAR windows, or random windows without `--data`)
for one epoch, in interleaved rounds (the median round kept): the shipped model's recipe at batch
256 with every 3rd window per epoch (`epoch_subsample` 3, 200 epochs: 689 s for the paper data
on this machine) and the candidate (`TrainingConfig()` with the options given). Printed: seconds
per epoch of each, the ratio, and the projected time of a full run (epochs × seconds per epoch;
early stopping only shortens it). Per-epoch cost is half the story: a candidate that sees each
window fewer times must be shown to reach the same validation metrics with `drake-push train`
(models/README.md, "Training cost").
"""

import argparse
import dataclasses
import statistics
import time

import numpy as np

from drake_push.perception.dataset import load_dataset
from drake_push.perception.fitting import TrainingConfig, enter_torch, exit_torch, fit_network
from drake_push.perception.models import ContactLocationEstimator, ContactTypeEstimator

import torch  # noqa: E402  (after pydrake, which drake_push.perception.models imports)
from torch import nn  # noqa: E402

OLD = TrainingConfig(batch_size=256, lr=1e-3, epoch_subsample=3, epochs=200, patience=0)
"""The recipe that trained the shipped model: 689 s on the paper data
(docs/results/reproduce.json)."""


def windows(data, count: int, seed: int = 0):
    """(X, l, type) float32 / int64 tensors of `count` training windows."""
    if data is None:
        rng = np.random.default_rng(seed)
        x = rng.random((count, 20, 12), dtype=np.float32)
        return (torch.from_numpy(x), torch.from_numpy(rng.random((count, 1), np.float32)),
                torch.from_numpy(rng.integers(0, 3, count)))
    arrays, _ = load_dataset(data)
    x = arrays["lidar_descriptor/X_train"][:count]
    l = arrays["lidar_descriptor/l_train"][:count, None]
    kind = arrays["lidar_descriptor/type_train"][:count]
    return torch.from_numpy(np.ascontiguousarray(x)), torch.from_numpy(l), torch.from_numpy(kind)


def epoch_seconds(config: TrainingConfig, x, l, kind) -> float:
    """Seconds of one epoch of both networks under `config` (the validation pass included)."""
    one = dataclasses.replace(config, epochs=1, progress=False, patience=0)
    saved = enter_torch(one)
    try:
        start = time.perf_counter()
        torch.manual_seed(0)
        fit_network(ContactLocationEstimator(12, 32, 2), nn.MSELoss(), x, l, x[:2000], l[:2000],
                    one, "CLE")
        fit_network(ContactTypeEstimator(12, 32, 2), nn.CrossEntropyLoss(), x, kind, x[:2000],
                    kind[:2000], one, "CTE")
        return time.perf_counter() - start
    finally:
        exit_torch(saved)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=None, help="a contact dataset .npz (default: random)")
    parser.add_argument("--windows", type=int, default=30000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    defaults = TrainingConfig()
    parser.add_argument("--batch-size", type=int, default=defaults.batch_size)
    parser.add_argument("--subsample", type=int, default=defaults.epoch_subsample)
    parser.add_argument("--epochs", type=int, default=defaults.epochs)
    args = parser.parse_args()
    x, l, kind = windows(args.data, args.windows)
    new = dataclasses.replace(defaults, batch_size=args.batch_size,
                              epoch_subsample=args.subsample, epochs=args.epochs)
    recipes = {"shipped": dataclasses.replace(OLD, num_threads=args.threads),
               "candidate": dataclasses.replace(new, num_threads=args.threads)}
    times = {name: [] for name in recipes}
    epoch_seconds(recipes["candidate"], x[:2000], l[:2000], kind[:2000])  # warm-up
    for _ in range(args.rounds):
        for name, config in recipes.items():
            times[name].append(epoch_seconds(config, x, l, kind))
    for name, config in recipes.items():
        seconds = statistics.median(times[name])
        print(f"{name:8s} batch {config.batch_size:5d}, every {config.epoch_subsample:2d}. "
              f"window, lr {config.lr:g}: {seconds:6.2f} s per epoch of {len(x)} windows, "
              f"{config.epochs} epochs -> {config.epochs * seconds:7.1f} s at most")
    old, current = (statistics.median(times[n]) for n in ("shipped", "candidate"))
    full = (OLD.epochs * old) / (new.epochs * current)
    print(f"ratio shipped / candidate per epoch: {old / current:.2f}; per full run: {full:.2f}")


if __name__ == "__main__":
    main()
