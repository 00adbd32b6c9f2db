"""The CPM's training against this machine's matrix products: how far `fit_network` is from
the floor that its arithmetic sets, both measured in the same process.

    python benchmarks/bench_training_floor.py [--precision float32] [--threads 1]
        [--train-windows 144728] [--val-windows 46520] [--subsample 3] [--epochs 200]

A CPM network is an LSTM (12 inputs, 2 layers of 32 units) over a window of 20 descriptors and
a Linear head. Nearly all of its training arithmetic is in matrix products, and
`training_macs` counts them: 790,528 multiply-adds per window for one training step (forward,
backward; the count that torch's FlopCounterMode gives for an LSTM written step by step),
276,480 for a validation forward. They come in two shapes:

- recurrent: batch x hidden by hidden x 4 hidden (256 x 32 by 32 x 128), one per step and
  layer in the forward pass and again in the backward pass, because each step needs the
  previous one's state (319,488 of the 790,528);
- batched over the window: the input projections, the weight gradients and the gradient of
  each layer's input, which torch computes for all 20 steps in one product (471,040).

The benchmark times `torch.mm` at each shape, in float32 and bfloat16 (the two precisions of
`TrainingConfig.precision`), and one epoch of `fit_network` (the CLE's fit: Adam over batches,
then the validation loss; random windows, which cost what real ones do). It prints each rate,
the epoch's achieved rate and its ratio to the products' own, and a full run of one network
(the default recipe: 200 epochs of every 3rd window of the paper data set's 144,728 contact
windows, validation on every 3rd of 46,520): its floor, with every product at its shape's
measured rate and nothing else costing time, against the run that the epoch projects. With
`network_processes: 2` (the default) the CLE and the CTE fit at the same time, one per core,
so one network's run is the training's wall time (the CTE's products are nearly the same:
three outputs, and every window rather than those with contact). The
validation passes, float32 in either precision, are counted at float32's rates of the training
shapes (their chunks of 4,096 windows run at a rate of their own).
"""

import argparse
import dataclasses
import time

import numpy as np

from drake_push.perception.fitting import (PRECISIONS, TrainingConfig, enter_torch,
                                           fit_network)

import torch  # noqa: E402  (after pydrake, which drake_push.perception.fitting imports)
from torch import nn  # noqa: E402

from drake_push.perception.models import ContactLocationEstimator  # noqa: E402

DTYPES = {"float32": torch.float32, "bfloat16": torch.bfloat16}


def training_macs(input_size: int = 12, hidden: int = 32, layers: int = 2,
                  window: int = 20) -> dict:
    """Multiply-adds per window of an LSTM's matrix products (no gradient for the network's
    input): {"recurrent": those that run one step at a time, "batched": those over the whole
    window} of a training step (forward and backward), and "forward_recurrent" and
    "forward_batched" of a forward pass. The backward pass has no product for the gradient of
    the zero initial state, so one recurrent product per layer fewer than the forward's."""
    gates = 4 * hidden
    recurrent = batched = forward_recurrent = forward_batched = 0
    for layer in range(layers):
        inputs = input_size if layer == 0 else hidden
        forward_recurrent += window * gates * hidden       # W_hh h, one step at a time
        forward_batched += window * gates * inputs         # W_ih x over the window
        recurrent += (2 * window - 1) * gates * hidden     # and W_hhᵀ dz back, but at step 0
        batched += window * (gates * inputs + gates * hidden)  # W_ih x, and dW_hh
        batched += window * gates * inputs * (2 if layer else 1)  # dW_ih, the input's gradient
    return {"recurrent": recurrent, "batched": batched,
            "forward_recurrent": forward_recurrent, "forward_batched": forward_batched}


def product_rate(shape: tuple, dtype, seconds: float = 0.5) -> float:
    """Multiply-adds per second of `torch.mm` for (m, k) x (k, n) = `shape` (m, k, n)."""
    m, k, n = shape
    a, b = torch.randn(m, k, dtype=dtype), torch.randn(k, n, dtype=dtype)
    for _ in range(3):
        a @ b
    calls, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(10):
            a @ b
        calls += 10
    return calls * m * k * n / (time.perf_counter() - start)


def epoch_seconds(config: TrainingConfig, train: int, val: int, window: int = 20,
                  inputs: int = 12) -> float:
    """Wall time (s) of one epoch of `fit_network` on the CLE: `train` random windows in
    batches, then the validation loss over `val`."""
    rng = np.random.default_rng(0)

    def split(n):
        return (torch.from_numpy(rng.random((n, window, inputs), dtype=np.float32)),
                torch.from_numpy(rng.random((n, 1), dtype=np.float32)))

    (X, y), (X_val, y_val) = split(train), split(val)
    run = dataclasses.replace(config, epochs=1, epoch_subsample=1, patience=0, progress=False)
    torch.manual_seed(0)
    fit_network(ContactLocationEstimator(), nn.MSELoss(), X[:512], y[:512], X_val[:256],
                y_val[:256], run, "warm-up")
    start = time.perf_counter()
    fit_network(ContactLocationEstimator(), nn.MSELoss(), X, y, X_val, y_val, run, "cle")
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    defaults = TrainingConfig()
    parser.add_argument("--precision", choices=PRECISIONS, default=defaults.precision)
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads (default 1: one per network, as 2 processes fit)")
    parser.add_argument("--batch-size", type=int, default=defaults.batch_size)
    parser.add_argument("--train-windows", type=int, default=144728,
                        help="the CLE's training windows (default: the paper data set's "
                             "windows with contact)")
    parser.add_argument("--val-windows", type=int, default=46520)
    parser.add_argument("--subsample", type=int, default=defaults.epoch_subsample)
    parser.add_argument("--epochs", type=int, default=defaults.epochs)
    parser.add_argument("--epoch-windows", type=int, default=12800,
                        help="training windows of the timed epoch (validation: a third)")
    args = parser.parse_args()
    for name in ("threads", "batch_size", "train_windows", "val_windows", "subsample",
                 "epochs", "epoch_windows"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    config = dataclasses.replace(defaults, batch_size=args.batch_size, num_threads=args.threads,
                                 network_processes=1, precision=args.precision).validate()
    enter_torch(config)  # as train_cpm runs: deterministic algorithms, the threads
    window, hidden, batch = 20, 32, args.batch_size
    macs = training_macs(window=window)
    shapes = {"recurrent": (batch, hidden, 4 * hidden),
              "batched": (batch * window, hidden, 4 * hidden)}
    rates = {(kind, dtype): product_rate(shape, DTYPES[dtype])
             for kind, shape in shapes.items() for dtype in DTYPES}
    rates["largest", "float32"] = product_rate((1024, 1024, 1024), torch.float32)
    for (kind, dtype), rate in rates.items():
        shape = shapes.get(kind, (1024, 1024, 1024))
        print(f"torch.mm {kind:9s} {'x'.join(map(str, shape)):13s} {dtype:8s} "
              f"{2 * rate / 1e9:7.1f} GFLOP/s")

    def seconds_per_window(kind_rates, step: bool) -> float:
        prefix = "" if step else "forward_"
        return sum(macs[prefix + kind] / kind_rates[kind] for kind in ("recurrent", "batched"))

    def seconds(train: int, val: int, kind_rates, val_rates) -> float:
        """The products of an epoch of `train` + `val` windows at these rates (s)."""
        return (train * seconds_per_window(kind_rates, True)
                + val * seconds_per_window(val_rates, False))

    here = {kind: rates[kind, args.precision] for kind in shapes}
    float32 = {kind: rates[kind, "float32"] for kind in shapes}  # validation is float32
    best = {kind: max(rates[kind, dtype] for dtype in DTYPES) for kind in shapes}
    val = max(args.epoch_windows // 3, 1)
    epoch = epoch_seconds(config, args.epoch_windows, val)
    epoch_floor = seconds(args.epoch_windows, val, here, float32)
    step, forward = (sum(macs[p + k] for k in ("recurrent", "batched")) for p in ("", "forward_"))
    achieved = (args.epoch_windows * step + val * forward) / epoch
    print(f"fit_network, one epoch of {args.epoch_windows} + {val} validation windows, "
          f"{args.precision}, {args.threads} thread(s): {epoch:.2f} s, {2 * achieved / 1e9:.1f} "
          f"GFLOP/s; its products alone at their rates {epoch_floor:.2f} s: ratio "
          f"{epoch_floor / epoch:.2f}")
    train, val_full = args.train_windows // args.subsample, args.val_windows // args.subsample
    projected = (args.epochs * epoch * (train * step + val_full * forward)
                 / (args.epoch_windows * step + val * forward))
    print(f"a full run of one network ({args.epochs} epochs of {train} + {val_full} validation "
          f"windows): the products alone {args.epochs * seconds(train, val_full, here, float32):.0f}"
          f" s at {args.precision}'s rates, "
          f"{args.epochs * seconds(train, val_full, best, best):.0f} s at the faster precision "
          f"of each shape; projected from the epoch {projected:.0f} s")


if __name__ == "__main__":
    main()
