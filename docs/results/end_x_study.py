"""Does the unfolded descriptor tell a learner more than the paper's norms?

The descriptor's norm |end_x − start_x| folds the first cell's front half onto its back half
(`drake_push.sensing.descriptor.descriptor_norms`), so it hides which end of a slanted face
presses on the bumper. This study fits the same small per-frame network (12 → 64 → 64 → 1, MSE
on the skin's l) once on the norms and once on the gaps end_x − x_min (both clipped at 6 cm),
over the contact frames of a campaign folder whose trials recorded `lidar_end_x`, with a
4-fold split by trial (each trial its own object in the family presets: the held-out fold's
objects are never trained on), and prints the pooled RMSE and median |error| of each.

    drake-push evaluate --system lidar_geometric_delivery --campaign family-val \
        --out runs/eval/geometric_val
    python docs/results/end_x_study.py runs/eval/geometric_val
"""

import argparse
from pathlib import Path

import numpy as np


def frames(folder: Path):
    """(norms, gaps, l, trial index) of the contact frames of every trial in `folder`."""
    from drake_push.experiments.store import TrialStore, load_trial
    from drake_push.sensing.descriptor import DescriptorConfig

    face_x = DescriptorConfig().x_min  # the bumper face, the ROI's near edge
    norms, gaps, l, group = [], [], [], []
    for k, record in enumerate(TrialStore(folder).records().values()):
        series = load_trial(record.path).series
        if "lidar_end_x" not in series:
            raise SystemExit(f"{record.path} has no lidar_end_x series (recorded before the "
                             "descriptor Systems gave the proximity-vector ends)")
        touching = series["contact"][:, 0] > 0
        norms.append(np.minimum(series["lidar_descriptor"][touching], 0.06))
        gaps.append(np.minimum(series["lidar_end_x"][touching] - face_x, 0.06))
        l.append(series["contact"][touching, 1])
        group.append(np.full(touching.sum(), k))
    return tuple(np.concatenate(a) for a in (norms, gaps, l, group))


def cross_validated_errors(X, y, group, folds=4, epochs=60, seed=0) -> np.ndarray:
    """Errors (m) of the per-frame network on each held-out fold of trials."""
    import torch

    torch.set_num_threads(1)
    rng = np.random.default_rng(seed)
    trials = np.unique(group)
    rng.shuffle(trials)
    errors = []
    for held_out in np.array_split(trials, folds):
        test = np.isin(group, held_out)
        mean, std = X[~test].mean(0), X[~test].std(0) + 1e-6
        x_train = torch.tensor((X[~test] - mean) / std, dtype=torch.float32)
        y_train = torch.tensor(y[~test], dtype=torch.float32)
        torch.manual_seed(seed)
        net = torch.nn.Sequential(torch.nn.Linear(X.shape[1], 64), torch.nn.ReLU(),
                                  torch.nn.Linear(64, 64), torch.nn.ReLU(), torch.nn.Linear(64, 1))
        optimizer = torch.optim.Adam(net.parameters(), 1e-3)
        for _ in range(epochs):
            order = torch.randperm(len(y_train))
            for start in range(0, len(order), 256):
                batch = order[start:start + 256]
                optimizer.zero_grad()
                loss = ((net(x_train[batch]).squeeze(1) - y_train[batch]) ** 2).mean()
                loss.backward()
                optimizer.step()
        with torch.no_grad():
            x_test = torch.tensor((X[test] - mean) / std, dtype=torch.float32)
            errors.append(net(x_test).squeeze(1).numpy() - y[test])
    return np.concatenate(errors)


def main(argv=None) -> int:
    import pydrake  # noqa: F401  (before torch)

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("campaign", type=Path, help="campaign folder with lidar_end_x series")
    args = parser.parse_args(argv)
    norms, gaps, l, group = frames(args.campaign)
    print(f"{len(l)} contact frames of {len(np.unique(group))} trials")
    for name, X in (("norms", norms), ("ends (gaps)", gaps)):
        e = cross_validated_errors(X, l, group)
        print(f"{name:12s} RMSE {100 * np.sqrt(np.mean(e ** 2)):.2f} cm, "
              f"median |error| {100 * np.median(np.abs(e)):.2f} cm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
