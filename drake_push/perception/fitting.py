"""The optimisation loop of the CPM's networks: `TrainingConfig`, `fit_network` (Adam over
shuffled mini-batches, keeping the epoch of the lowest validation loss) and its
`NetworkHistory`; `drake_push.perception.training` trains the CPM with them (and re-exports
them).

Runs are bit-for-bit reproducible for a seed and a thread count: batches are shuffled by
`numpy.random.default_rng(seed)` and `torch.use_deterministic_algorithms(True)` is on while
training (`enter_torch` / `exit_torch`, which restore the settings). Deterministic mode's fill
of every new tensor with NaN (`torch.utils.deterministic.fill_uninitialized_memory`, a debugging
aid: a tenth of an epoch's time with one thread) is off while training: the kernels write every
element they return, so the networks are bit for bit the same (models/README.md, "Training
cost").
"""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from drake_push.perception.models import UNCERTAINTY_METHODS
from drake_push.validation import check, check_choice, is_real

import torch  # noqa: E402  (after pydrake, which drake_push.perception.models imports)
from torch import nn  # noqa: E402

CLE_WINDOWS = ("contact", "all")
LR_SCHEDULES = ("constant", "cosine")
PRECISIONS = ("float32", "bfloat16")


@dataclass
class TrainingConfig:
    """Settings of one CPM training run."""

    epochs: int = 200
    """Passes over the training windows (the paper's 200)."""
    lr: float = 1e-3
    """Adam learning rate (the paper's 1e-3); with lr_schedule 'cosine', the first epoch's."""
    lr_schedule: str = "constant"
    """'constant' (the paper's) or 'cosine': epoch e of E uses lr·(f + (1 − f)·(1 + cos(π e /
    (E − 1)))/2) with f = lr_final_fraction, from lr down to f·lr at the last epoch
    (`learning_rate`)."""
    lr_final_fraction: float = 0.01
    """f: the last epoch's learning rate over lr, with lr_schedule 'cosine'."""
    batch_size: int = 256
    """Windows per mini-batch (not published; 256 keeps an epoch of ~10⁵ windows ≈ 10 s)."""
    seed: int = 0
    """Seeds the weight initialisation and the batch shuffling."""
    epoch_subsample: int = 3
    """k: epoch e fits the training windows whose index is e mod k (adjacent windows overlap in
    19 of 20 descriptors, so each epoch sees every trial at 3.3 Hz and every k epochs see
    every window) and selects on every k-th validation window; the final metrics use all of
    them. 1 is the plain recipe (≈ 3x slower)."""
    num_threads: int = 2
    """torch intra-op threads while training; runs are reproducible for a fixed thread count
    (0 leaves torch's setting)."""
    network_processes: int = 2
    """2: with num_threads >= 2, the CTE is fitted in a second process while the CLE is fitted
    in this one, each with num_threads // 2 threads (`background_fit`: 0.72 times the time on
    an idle 2-core machine, and no several-fold slow-down when other work shares the cores, as
    a 2-thread process suffers; models/README.md "Training cost"); 1, or fewer than 2 threads:
    one after the other, in this process, with num_threads threads."""
    precision: str = "float32"
    """The training forward passes' arithmetic: 'float32', or 'bfloat16' (`torch.autocast`:
    the LSTMs' and heads' products in bfloat16, the weights, the Adam state, the losses and
    the validation passes in float32; needs a CPU with AVX-512 BF16, which
    `bfloat16_supported` tells). The saved networks are float32 either way."""
    hidden_size: int = 32
    num_layers: int = 2
    cle_windows: str = "contact"
    """Which training windows the CLE is fitted on: 'contact' (type > 0) or 'all'."""
    progress: bool = True
    """Show a tqdm bar per network, one tick per epoch, with the losses."""
    patience: int = 0
    """Early stopping: a network's training ends after `patience` epochs without a lower
    validation loss (0: all `epochs` run, the paper's recipe)."""
    uncertainty: str = "none"
    """σ_l of the CLE (`drake_push.perception.uncertainty`): 'none' (the paper's CLE),
    'ensemble' (`ensemble_size` CLEs of seeds seed, seed + 1, ...; l̂ their mean, σ their
    spread) or 'heteroscedastic' (one CLE with a log-variance head, trained with the Gaussian
    negative log-likelihood on the scaled l)."""
    ensemble_size: int = 5
    """CLEs of an ensemble (>= 2; only used with uncertainty='ensemble')."""
    ensemble_member: str = "plain"
    """What an ensemble's members are: 'plain' CLEs (σ their spread) or 'heteroscedastic' CLEs
    (σ² their mean variance plus their spread: the Gaussian mixture)."""
    bootstrap: bool = False
    """Ensemble: fit every member but the first on a bootstrap resample (with replacement) of
    the CLE's training windows, drawn with the member's seed."""
    sigma_floor: float = 0.0
    """σ_l floor (m) stored with the model and added in quadrature to the networks' σ."""
    nll_beta: float = 0.0
    """Heteroscedastic: β of the β-NLL in [0, 1] (0: the plain Gaussian NLL)."""

    def validate(self) -> "TrainingConfig":
        for name in ("epochs", "batch_size", "hidden_size", "num_layers", "epoch_subsample"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"TrainingConfig.{name} must be a positive integer, got "
                                 f"{value!r}")
        if self.network_processes not in (1, 2) or isinstance(self.network_processes, bool):
            raise ValueError(f"TrainingConfig.network_processes must be 1 or 2, got "
                             f"{self.network_processes!r}")
        for name in ("seed", "num_threads", "patience"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"TrainingConfig.{name} must be an integer >= 0, got {value!r}")
        if isinstance(self.lr, bool) or not isinstance(self.lr, (int, float)) \
                or not math.isfinite(self.lr) or self.lr <= 0:
            raise ValueError(f"TrainingConfig.lr must be a positive number, got {self.lr!r}")
        check_choice("TrainingConfig.lr_schedule", self.lr_schedule, LR_SCHEDULES)
        check_choice("TrainingConfig.precision", self.precision, PRECISIONS)
        check(self.precision != "bfloat16" or bfloat16_supported(),
              "TrainingConfig.precision 'bfloat16' needs a CPU with AVX-512 BF16, which this "
              "one lacks; use 'float32'")
        fraction = self.lr_final_fraction
        check(is_real(fraction) and 0 < fraction <= 1,
              f"TrainingConfig.lr_final_fraction must be a number in (0, 1], got {fraction!r}")
        if self.cle_windows not in CLE_WINDOWS:
            raise ValueError(f"TrainingConfig.cle_windows must be one of {CLE_WINDOWS}, got "
                             f"{self.cle_windows!r}")
        if self.uncertainty not in UNCERTAINTY_METHODS:
            raise ValueError(f"TrainingConfig.uncertainty must be one of {UNCERTAINTY_METHODS}, "
                             f"got {self.uncertainty!r}")
        size = self.ensemble_size
        if isinstance(size, bool) or not isinstance(size, int) or size < 2:
            raise ValueError(f"TrainingConfig.ensemble_size must be an integer >= 2, got "
                             f"{size!r}")
        if self.ensemble_member not in ("plain", "heteroscedastic"):
            raise ValueError(f"TrainingConfig.ensemble_member must be 'plain' or "
                             f"'heteroscedastic', got {self.ensemble_member!r}")
        if not isinstance(self.bootstrap, bool):
            raise ValueError(f"TrainingConfig.bootstrap must be true or false, got "
                             f"{self.bootstrap!r}")
        floor = self.sigma_floor
        if isinstance(floor, bool) or not isinstance(floor, (int, float)) \
                or not math.isfinite(floor) or floor < 0:
            raise ValueError(f"TrainingConfig.sigma_floor must be a finite number >= 0 (m), "
                             f"got {floor!r}")
        beta = self.nll_beta
        if isinstance(beta, bool) or not isinstance(beta, (int, float)) or not 0 <= beta <= 1:
            raise ValueError(f"TrainingConfig.nll_beta must be a number in [0, 1], got "
                             f"{beta!r}")
        return self


def bfloat16_supported() -> bool:
    """Whether this CPU computes bfloat16 products natively (AVX-512 BF16), as
    precision='bfloat16' needs to be fast."""
    return bool(torch.cpu._is_avx512_bf16_supported())


def per_network_config(config: TrainingConfig) -> "TrainingConfig | None":
    """The config of each of the two processes that fit the CLE and the CTE side by side
    (`TrainingConfig.network_processes`): num_threads // 2 threads; None when they are fitted
    one after the other in this process."""
    if config.network_processes < 2 or config.num_threads < 2:
        return None
    return dataclasses.replace(config, num_threads=config.num_threads // 2)


@dataclass
class NetworkHistory:
    """Per-epoch mean losses of one network and the epoch (0-based) whose weights were kept."""

    train_loss: list = field(default_factory=list)
    val_loss: list = field(default_factory=list)
    best_epoch: int = -1

    @property
    def best_val_loss(self) -> float:
        return self.val_loss[self.best_epoch] if self.val_loss else float("nan")

    def to_dict(self) -> dict:
        return {"train_loss": list(self.train_loss), "val_loss": list(self.val_loss),
                "best_epoch": self.best_epoch}


@dataclass
class TorchSettings:
    """torch's global settings that `enter_torch` changes and `exit_torch` restores."""

    deterministic: bool
    threads: int
    fill_uninitialized_memory: bool


def enter_torch(config: TrainingConfig) -> TorchSettings:
    """Deterministic algorithms on, without their NaN fill of new tensors, and
    `config.num_threads` threads; returns the old settings."""
    saved = TorchSettings(torch.are_deterministic_algorithms_enabled(), torch.get_num_threads(),
                          torch.utils.deterministic.fill_uninitialized_memory)
    torch.use_deterministic_algorithms(True)
    torch.utils.deterministic.fill_uninitialized_memory = False
    if config.num_threads:
        torch.set_num_threads(config.num_threads)
    return saved


def exit_torch(saved: TorchSettings) -> None:
    torch.use_deterministic_algorithms(saved.deterministic)
    torch.utils.deterministic.fill_uninitialized_memory = saved.fill_uninitialized_memory
    torch.set_num_threads(saved.threads)


def learning_rate(config: TrainingConfig, epoch: int) -> float:
    """The learning rate of 0-based `epoch` under `config.lr_schedule` (see TrainingConfig)."""
    if config.lr_schedule == "constant" or config.epochs < 2:
        return config.lr
    f = config.lr_final_fraction
    return config.lr * (f + (1 - f) * 0.5 * (1 + math.cos(math.pi * epoch / (config.epochs - 1))))


def _mean_loss(net, loss_fn, X, y, batch_size: int = 4096) -> float:
    net.eval()
    total = 0.0
    with torch.no_grad():
        for start in range(0, len(X), batch_size):
            xb, yb = X[start:start + batch_size], y[start:start + batch_size]
            total += float(loss_fn(net(xb), yb)) * len(xb)
    return total / len(X)


def fit_network(net: nn.Module, loss_fn, X_train, y_train, X_val, y_val, config: TrainingConfig,
                name: str, val_loss_fn=None, bar_position: int = 0) -> NetworkHistory:
    """Adam over shuffled mini-batches, at `learning_rate(config, epoch)`, for `config.epochs`
    (fewer when `config.patience` epochs pass without a lower validation loss); loads into `net`
    the state of the epoch with the lowest validation loss (the first such epoch on ties).
    Tensors are float32 scaled inputs and the targets `loss_fn` expects. `val_loss_fn`
    (default `loss_fn`) is the validation loss that selects the epoch; `bar_position` the line
    of its progress bar."""
    optimizer = torch.optim.Adam(net.parameters(), lr=config.lr)
    rng = np.random.default_rng(config.seed)
    history = NetworkHistory()
    best_state, best = None, math.inf
    k = config.epoch_subsample
    bfloat16 = config.precision == "bfloat16"
    X_val, y_val = X_val[::k], y_val[::k]
    bar = None
    if config.progress:
        from tqdm import tqdm

        bar = tqdm(total=config.epochs, desc=f"training {name}", unit="epoch", leave=True,
                   position=bar_position)
    try:
        for epoch in range(config.epochs):
            for group in optimizer.param_groups:
                group["lr"] = learning_rate(config, epoch)
            net.train()
            subset = np.arange(epoch % k, len(X_train), k)
            if subset.size == 0:  # fewer than k windows
                subset = np.arange(len(X_train))
            n = subset.size
            order = torch.from_numpy(subset[rng.permutation(n)])
            total = 0.0
            for start in range(0, n, config.batch_size):
                index = order[start:start + config.batch_size]
                optimizer.zero_grad()
                with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bfloat16):
                    out = net(X_train[index])
                loss = loss_fn(out.float(), y_train[index])
                loss.backward()
                optimizer.step()
                total += float(loss.detach()) * len(index)
            history.train_loss.append(total / n)
            val = _mean_loss(net, val_loss_fn or loss_fn, X_val, y_val)
            history.val_loss.append(val)
            if val < best:
                best, history.best_epoch = val, epoch
                best_state = {k: v.detach().clone() for k, v in net.state_dict().items()}
            if bar is not None:
                bar.set_postfix(train=f"{history.train_loss[-1]:.4g}", val=f"{val:.4g}",
                                best=f"{best:.4g}@{history.best_epoch + 1}")
                bar.update(1)
            if config.patience and epoch - history.best_epoch >= config.patience:
                break
    finally:
        if bar is not None:
            bar.close()
    if best_state is None:  # every validation loss was NaN
        raise ValueError(f"training {name}: the validation loss was never finite")
    net.load_state_dict(best_state)
    net.eval()
    return history


def history_from_dict(data: dict) -> NetworkHistory:
    """A NetworkHistory from its `to_dict` form (as stored in model.json)."""
    return NetworkHistory(list(data["train_loss"]), list(data["val_loss"]),
                          int(data["best_epoch"]))

