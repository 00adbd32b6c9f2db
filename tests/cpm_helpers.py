"""Shared by the σ_l tests (test_uncertainty, test_recalibration): synthetic windows whose l
is readable from the descriptor, and small random CPMs."""

import numpy as np

from drake_push.perception.models import (
    ContactLocationEstimator,
    ContactTypeEstimator,
    CpmModel,
    DescriptorSpec,
    MinMaxScaler,
)
from drake_push.sensing.descriptor import DescriptorConfig

import torch  # noqa: E402  (conftest imports pydrake first)

T = 5  # short windows keep the tiny trainings fast
SIGMA_QUIET, SIGMA_NOISY = 0.004, 0.03  # label noise (m) for l < 0 and l > 0


def located_windows(n: int, seed: int, T: int = T):
    """Windows whose l is readable from the descriptor (the columns near y = l are close), a
    tenth without contact; the label is l plus Gaussian noise of SIGMA_QUIET on the bumper's
    right half (l < 0) and SIGMA_NOISY on its left half. Returns X, noisy l, type, true l."""
    rng = np.random.default_rng(seed)
    cfg = DescriptorConfig()
    centres = cfg.column_centers_y()
    l = rng.uniform(-0.15, 0.15, n)
    kind = np.where(rng.random(n) < 0.1, 0, 1)
    near = 0.3 * np.exp(-((centres[None] - l[:, None]) ** 2) / (2 * 0.04 ** 2))
    X = 0.31 - near[:, None, :] * (kind[:, None, None] > 0) + rng.normal(0, 0.002, (n, T, 12))
    label = l + rng.normal(0, np.where(l < 0, SIGMA_QUIET, SIGMA_NOISY))
    label = np.where(kind > 0, label, 0.0)
    return X.astype(np.float32), label.astype(np.float32), kind, np.where(kind > 0, l, 0.0)


def random_model(cle_class=ContactLocationEstimator, members: int = 0, seed: int = 0, **kwargs):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    cles = [cle_class(12, 8, 1) for _ in range(members + 1)]
    return CpmModel(cles[0], ContactTypeEstimator(12, 8, 1),
                    MinMaxScaler.fit(rng.uniform(0.0, 0.31, (10, T, 12))),
                    MinMaxScaler([-0.2], [0.2]),
                    DescriptorSpec.from_config(DescriptorConfig(), "lidar", T),
                    cle_members=tuple(cles[1:]), **kwargs)
