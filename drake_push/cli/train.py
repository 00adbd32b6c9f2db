"""`drake-push train`: fit the Contact Perception Module on a contact dataset.

    drake-push train --data data/contact.npz --out models/lidar [--descriptor lidar]
                     [--epochs 200] [--seed 0] [--batch-size 256] [--lr 1e-3] [--threads 2]
                     [--subsample 3] [--precision float32]
                     [--system SYSTEM] [--no-progress]

writes MODEL_DIR/cle.pt, cte.pt, model.json and training_curves.png and prints the validation
metrics.
"""

import argparse
from pathlib import Path

from drake_push.arguments import non_negative_float, non_negative_int, positive_float, positive_int
from drake_push.station.config import load_system_config

# TrainingConfig's defaults, repeated so that building the CLI parser does not import torch
# (≈ 1 s); tests/test_training.py checks that they agree.
DEFAULTS = {"epochs": 200, "seed": 0, "batch_size": 256, "lr": 1e-3, "lr_schedule": "constant",
            "lr_final_fraction": 0.01, "num_threads": 2,
            "network_processes": 2, "epoch_subsample": 3,
            "cle_windows": "contact", "uncertainty": "none", "ensemble_size": 5,
            "ensemble_member": "plain", "patience": 0, "sigma_floor": 0.0,
            "precision": "float32"}
PRECISIONS = ("float32", "bfloat16")
"""TrainingConfig.precision's choices, repeated for the same reason (tests/test_training.py)."""


def register(subparsers) -> argparse.ArgumentParser:
    """Adds the `train` command to an argparse subparsers object; returns its parser. The
    command's function is in `args.func` (returns the exit code). Imports no torch."""
    train = subparsers.add_parser(
        "train", help="train the Contact Perception Module (CLE + CTE LSTMs) on a dataset",
        description="Train the CPM on the windows of a contact dataset (built with "
                    "drake-push dataset) and write the model folder.")
    train.add_argument("--data", type=Path, required=True, metavar="FILE_OR_DIR",
                       help="dataset .npz file, or a folder holding exactly one")
    train.add_argument("--out", type=Path, required=True, metavar="MODEL_DIR",
                       help="folder for cle.pt, cte.pt, model.json and training_curves.png")
    train.add_argument("--descriptor", default="lidar",
                       help="which descriptor's windows to train on: lidar or rgbd (the "
                            "norms), or lidar_end_x / rgbd_end_x (the ends' x, from a dataset "
                            "built with --feature end_x) (default: lidar)")
    add_training_arguments(train)
    train.add_argument("--system", default=None,
                       help="system name or YAML whose sensors.descriptor the dataset was "
                            "recorded with (default: the default DescriptorConfig)")
    train.add_argument("--no-progress", action="store_true", help="hide the progress bars")
    train.set_defaults(func=cmd_train)
    return train


def add_training_arguments(parser: argparse.ArgumentParser) -> None:
    """The training options shared by `train` and `dagger`; `training_config(args)` reads them."""
    defaults = argparse.Namespace(**DEFAULTS)
    parser.add_argument("--epochs", type=positive_int, default=defaults.epochs,
                       help=f"epochs (default: {defaults.epochs})")
    parser.add_argument("--seed", type=non_negative_int, default=defaults.seed,
                       help=f"seed of the initialisation and shuffling (default: {defaults.seed})")
    parser.add_argument("--batch-size", type=positive_int, default=defaults.batch_size,
                       help=f"windows per mini-batch (default: {defaults.batch_size})")
    parser.add_argument("--lr", type=positive_float, default=defaults.lr,
                       help=f"Adam learning rate (default: {defaults.lr:g})")
    parser.add_argument("--lr-schedule", choices=("constant", "cosine"),
                       default=defaults.lr_schedule,
                       help="constant: every epoch at --lr; cosine: from --lr down to "
                            "--lr-final-fraction times it at the last epoch (default: "
                            f"{defaults.lr_schedule})")
    parser.add_argument("--lr-final-fraction", type=positive_float,
                       default=defaults.lr_final_fraction,
                       help="the cosine schedule's last learning rate over --lr, in (0, 1] "
                            f"(default: {defaults.lr_final_fraction:g})")
    parser.add_argument("--precision", choices=PRECISIONS,
                       default=defaults.precision,
                       help="the training forward passes' arithmetic: bfloat16 (torch.autocast; "
                            "the weights, Adam and the losses stay float32) needs a CPU with "
                            f"AVX-512 BF16 (default: {defaults.precision})")
    parser.add_argument("--threads", type=non_negative_int, default=defaults.num_threads,
                       help="torch threads; a run is reproducible for a fixed count, 0 leaves "
                            f"torch's default (default: {defaults.num_threads})")
    parser.add_argument("--network-processes", type=int, choices=(1, 2),
                       default=defaults.network_processes,
                       help="2: with 2 or more threads, the CTE trains in a second process "
                            "beside the CLE, each with half the threads; 1: one after the other "
                            f"(default: {defaults.network_processes})")
    parser.add_argument("--subsample", type=positive_int, default=defaults.epoch_subsample,
                       help="k: each epoch fits every k-th training window, the offset "
                            "rotating by epoch; 1 fits all of them every epoch (default: "
                            f"{defaults.epoch_subsample})")
    parser.add_argument("--cle-windows", choices=("contact", "all"),
                       default=defaults.cle_windows,
                       help="fit the CLE on the windows with contact only, or on all "
                            f"(default: {defaults.cle_windows})")
    parser.add_argument("--uncertainty", choices=("none", "ensemble", "heteroscedastic"),
                       default=defaults.uncertainty,
                       help="σ_l of the contact location: a deep ensemble of CLEs or a CLE with "
                            "a variance head (Gaussian NLL); models/README.md compares them "
                            f"(default: {defaults.uncertainty})")
    parser.add_argument("--ensemble-size", type=positive_int, default=defaults.ensemble_size,
                       help=f"CLE members of an ensemble (default: {defaults.ensemble_size})")
    parser.add_argument("--ensemble-member", choices=("plain", "heteroscedastic"),
                       default=defaults.ensemble_member,
                       help="the ensemble's CLEs: plain or each with a variance head "
                            f"(default: {defaults.ensemble_member})")
    parser.add_argument("--patience", type=non_negative_int, default=defaults.patience,
                       help="stop a network after this many epochs without a better validation "
                            f"loss; 0 never stops early (default: {defaults.patience})")
    parser.add_argument("--sigma-floor", type=non_negative_float, default=defaults.sigma_floor,
                       help="σ_l floor (m) added in quadrature (default: "
                            f"{defaults.sigma_floor:g})")


def training_config(args):
    """The TrainingConfig of `add_training_arguments`'s options (imports torch)."""
    # lazy: training imports torch (≈ 1 s), which no other command's parser should pay for
    from drake_push.perception.training import TrainingConfig

    return TrainingConfig(epochs=args.epochs, seed=args.seed, batch_size=args.batch_size,
                          lr=args.lr, lr_schedule=args.lr_schedule,
                          lr_final_fraction=args.lr_final_fraction, num_threads=args.threads,
                          network_processes=args.network_processes,
                          epoch_subsample=args.subsample, cle_windows=args.cle_windows,
                          uncertainty=args.uncertainty, ensemble_size=args.ensemble_size,
                          ensemble_member=args.ensemble_member, patience=args.patience,
                          sigma_floor=args.sigma_floor, precision=args.precision,
                          progress=not args.no_progress)


def cmd_train(args) -> int:
    """Runs `drake-push train`; ValueErrors propagate (the CLI prints them)."""
    # lazy: training imports torch (≈ 1 s), which no other command's parser should pay for
    from drake_push.perception.training import train_from_dataset

    descriptor_config = None
    if args.system is not None:
        descriptor_config = load_system_config(args.system).sensors.descriptor
    config = training_config(args)
    result = train_from_dataset(args.data, args.out, args.descriptor, config, descriptor_config)
    m = result.metrics
    print(f"trained in {result.wall_time:.1f} s on {m['windows']} validation windows: "
          f"CLE RMSE {m['cle_rmse_m'] * 100:.2f} cm (epoch {m['cle_best_epoch'] + 1}), "
          f"CTE accuracy {m['cte_accuracy'] * 100:.2f} % (epoch {m['cte_best_epoch'] + 1}), "
          f"contact presence accuracy {m['presence_accuracy'] * 100:.2f} %")
    for kind, other in m.get("by_descriptor", {}).items():
        print(f"  {kind} validation windows ({other['windows']}): CLE RMSE "
              f"{other['cle_rmse_m'] * 100:.2f} cm, CTE accuracy "
              f"{other['cte_accuracy'] * 100:.2f} %, presence accuracy "
              f"{other['presence_accuracy'] * 100:.2f} %")
    for name, by_type in m.get("by_object", {}).items():
        print(f"  {name}: " + ", ".join(
            f"{kind} {row['windows']} windows CLE RMSE {row['cle_rmse_m'] * 100:.1f} cm "
            f"(median {row['median_abs_error_m'] * 100:.1f} cm)" for kind, row in by_type.items()))
    calibration = (m.get("calibration") or {}).get("overall")
    if calibration:
        print(f"  σ_l ({m['calibration']['method']}): |l̂ - l| within 1σ in "
              f"{calibration['coverage_1sigma'] * 100:.1f} % of the windows (nominal 68.3 %), "
              f"within 2σ in {calibration['coverage_2sigma'] * 100:.1f} % (nominal 95.4 %)")
    flicker = m.get("label_flicker")
    if flicker:
        print(f"  {flicker['windows_fraction'] * 100:.1f} % of the contact windows are within "
              f"{flicker['radius_windows']} windows of a label jump > {flicker['jump_m'] * 100:g} "
              f"cm and hold {flicker['squared_error_share'] * 100:.0f} % of the squared error: "
              f"CLE RMSE {flicker['cle_rmse_flicker_m'] * 100:.2f} cm there, "
              f"{flicker['cle_rmse_steady_m'] * 100:.2f} cm elsewhere")
    print(f"wrote {args.out / 'model.json'}, {args.out / 'cle.pt'}, {args.out / 'cte.pt'}, "
          f"{args.out / 'training_curves.png'}")
    return 0
