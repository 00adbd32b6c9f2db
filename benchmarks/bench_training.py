"""The CPM's training cost: a candidate recipe against the recipe that trained the shipped
model, in the same process.

    python benchmarks/bench_training.py [--data runs/repro/data/windows.npz] [--rounds 3]
        [--windows 30000] [--threads 2] [--batch-size 256] [--subsample 3] [--epochs 200]
        [--network-processes 2] [--precision float32] [--nan-fill-baseline | --float32-baseline]

Both recipes run `drake_push.perception.training.train_cpm` (CLE and CTE, and with
`--network-processes 2` the CTE in a second process, `background_fit`) on the same training
windows (the dataset's LiDAR windows, or random windows without `--data`) in interleaved rounds,
the median round kept: the shipped model's recipe (batch 256, every 3rd window per epoch, 200
epochs, both networks one after the other with 2 threads: 689 s for the paper data on this
machine), run as the shipped model was, with deterministic mode's NaN fill of new tensors on
(`torch.utils.deterministic.fill_uninitialized_memory`, which `enter_torch` turns off since
2026-12-24; the bench checks the two give the same networks), and the candidate
(`TrainingConfig()` with the options given; `--nan-fill-baseline` and `--float32-baseline`
time it against itself with the fill on, or in float32, instead). Each round times a run
of 1 and of 3 epochs: the difference over 2 is the cost of an epoch, the rest the run's fixed
cost (starting a second process and handing it the windows). Printed: both for each recipe, the
ratio, and the projected time of a full run (fixed + epochs × per epoch; early stopping only
shortens it). Per-epoch cost is half the story: a candidate that sees each window fewer times
must be shown to reach the same validation metrics with `drake-push train` (models/README.md,
"Training cost").
"""

import argparse
import contextlib
import dataclasses
import statistics

import numpy as np

from drake_push.perception import training
from drake_push.perception.dataset import load_dataset
from drake_push.perception.fitting import PRECISIONS
from drake_push.perception.training import TrainingConfig, train_cpm

import torch  # noqa: E402  (after pydrake, which drake_push.perception.training imports)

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


@contextlib.contextmanager
def nan_fill():
    """`train_cpm` in this process as it was before 2026-12-24: deterministic mode's NaN fill of
    every new tensor left on (the CTE of a second process is fitted without it)."""
    enter = training.enter_torch

    def enter_with_fill(config):
        saved = enter(config)
        torch.utils.deterministic.fill_uninitialized_memory = True
        return saved

    training.enter_torch = enter_with_fill
    try:
        yield
    finally:
        training.enter_torch = enter


def fit(config: TrainingConfig, epochs: int, arrays, fill: bool = False):
    """`train_cpm`'s TrainingResult for `epochs` epochs of `config` (with the NaN fill if
    `fill`)."""
    run = dataclasses.replace(config, epochs=epochs, progress=False, patience=0)
    with nan_fill() if fill else contextlib.nullcontext():
        return train_cpm(*arrays, run)


def run_seconds(config: TrainingConfig, epochs: int, arrays, fill: bool = False) -> float:
    """Wall time (s) of `train_cpm`'s fitting of both networks, `epochs` epochs of `config`."""
    return fit(config, epochs, arrays, fill).wall_time


def same_networks(a, b) -> bool:
    """Whether two TrainingResults hold bit-for-bit the same CLE and CTE weights."""
    return all(torch.equal(x, y) for net in ("cle", "cte")
               for x, y in zip(getattr(a.model, net).state_dict().values(),
                               getattr(b.model, net).state_dict().values()))


def epoch_and_fixed_seconds(config: TrainingConfig, arrays,
                            fill: bool = False) -> tuple[float, float]:
    """(seconds per epoch, fixed seconds per run) of `config`, from runs of 1 and 3 epochs."""
    one, three = run_seconds(config, 1, arrays, fill), run_seconds(config, 3, arrays, fill)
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
    parser.add_argument("--precision", choices=PRECISIONS,
                        default=defaults.precision)
    baselines = parser.add_mutually_exclusive_group()
    baselines.add_argument("--nan-fill-baseline", action="store_true",
                           help="time the candidate against itself with the NaN fill on, "
                                "instead of against the shipped recipe (needs one process)")
    baselines.add_argument("--float32-baseline", action="store_true",
                           help="time the candidate against itself in float32, instead of "
                                "against the shipped recipe")
    args = parser.parse_args()
    new = dataclasses.replace(defaults, batch_size=args.batch_size, num_threads=args.threads,
                              epoch_subsample=args.subsample, epochs=args.epochs,
                              network_processes=args.network_processes,
                              precision=args.precision).validate()
    if args.nan_fill_baseline and training.per_network_config(new) is not None:
        parser.error("--nan-fill-baseline needs --network-processes 1 or --threads 1: a second "
                     "process fits its network without the fill")
    arrays = windows(args.data, args.windows)
    if args.nan_fill_baseline:
        recipes = {"nan fill": new, "candidate": new}
    elif args.float32_baseline:
        recipes = {"float32": dataclasses.replace(new, precision="float32"), "candidate": new}
    else:
        recipes = {"shipped": OLD, "candidate": new}
    baseline = next(iter(recipes))
    times = {name: [] for name in recipes}
    check = tuple(a[:2000] for a in arrays)  # also the warm-up
    print("the NaN fill changes nothing: the shipped recipe's networks on 2,000 windows are "
          f"{'' if same_networks(fit(OLD, 2, check, True), fit(OLD, 2, check)) else 'NOT '}"
          "bit for bit the same with and without it")
    for _ in range(args.rounds):
        for name, config in recipes.items():
            fill = name in ("nan fill", "shipped")  # the shipped model was trained with it
            times[name].append(epoch_and_fixed_seconds(config, arrays, fill))
    projected = {}
    for name, config in recipes.items():
        per_epoch = statistics.median(t[0] for t in times[name])
        fixed = statistics.median(t[1] for t in times[name])
        projected[name] = (per_epoch, fixed + config.epochs * per_epoch)
        print(f"{name:9s} batch {config.batch_size:4d}, every {config.epoch_subsample}. window, "
              f"{config.num_threads} threads, {config.network_processes} process(es), "
              f"{config.precision}: "
              f"{per_epoch:6.2f} s per epoch of {len(arrays[0])} windows + {fixed:4.1f} s per "
              f"run, {config.epochs} epochs -> {projected[name][1]:7.1f} s at most")
    (old_epoch, old_run), (new_epoch, new_run) = projected[baseline], projected["candidate"]
    print(f"ratio candidate / {baseline} per epoch: {new_epoch / old_epoch:.2f}; per full run: "
          f"{new_run / old_run:.2f}")


if __name__ == "__main__":
    main()
