"""The Contact Perception Module's networks and the prediction math (the min-max scaler is in
`drake_push.perception.scaler`, re-exported here).

Two LSTMs read the same window of `window` (20) descriptors, oldest first, each descriptor the
S (12) proximity norms (m), min-max scaled per column to [0, 1] over the training windows:

- the Contact Location Estimator (CLE) regresses the lateral contact position l, scaled to
  [0, 1] over the training range of l (invert with the l scaler to get metres);
- the Contact Type Estimator (CTE) gives 3 logits, classes CLASS_NAMES = (none, point, line),
  the `ContactType` values 0, 1, 2.

Both are `nn.LSTM(S, 32, num_layers=2, batch_first=True)` -> output of the last step ->
`nn.Linear(32, 1)` / `nn.Linear(32, 3)` (docs/paper.md §3).

Uncertainty of l (`CpmModel.uncertainty`, trained by `drake_push.perception.uncertainty`):
'none' (the paper's CLE), 'ensemble' (`cle` plus `cle_members`, several CLEs of other seeds) or
'heteroscedastic' (a `HeteroscedasticCLE` whose head outputs the mean and the log-variance of
the scaled l). The members' outputs are combined as a Gaussian mixture (`mixture_moments`).

`CpmModel` bundles the networks, the two scalers and the descriptor they were trained on;
`predict_with_uncertainty` is the one function that turns raw windows into contact estimates
and σ_l, `predict_windows` the same without σ; used by the training metrics and by the Drake
System alike.
"""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from drake_push.perception.dataset import FEATURES, SENSOR_KINDS
from drake_push.perception.scaler import MinMaxScaler  # also re-exported from here
from drake_push.sensing.descriptor import DescriptorConfig
from drake_push.sensing.tactile import ContactType  # imports pydrake, which must precede torch
from drake_push.validation import check_positive

import torch  # noqa: E402
from torch import nn  # noqa: E402

CLASS_NAMES = tuple(t.name.lower() for t in ContactType)
"""CTE class names, index = ContactType value: ('none', 'point', 'line')."""
SCALED_TYPES = CLASS_NAMES[1:]
"""The contact types that can have a σ factor of their own (`CpmModel.sigma_scale_by_type`)."""
HIDDEN_SIZE = 32
NUM_LAYERS = 2
WINDOW = 20
"""Descriptors per window: 2 s at 10 Hz."""


class LstmHead(nn.Module):
    """LSTM over a (B, T, input_size) batch -> its last step's hidden output -> Linear."""

    def __init__(self, input_size: int, output_size: int, hidden_size: int = HIDDEN_SIZE,
                 num_layers: int = NUM_LAYERS):
        super().__init__()
        for name, value in (("input_size", input_size), ("output_size", output_size),
                            ("hidden_size", hidden_size), ("num_layers", num_layers)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{type(self).__name__}: {name} must be a positive integer, "
                                 f"got {value!r}")
        self.lstm = nn.LSTM(input_size, hidden_size, num_layers=num_layers, batch_first=True)
        self.head = nn.Linear(hidden_size, output_size)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out, _ = self.lstm(x)
        return self.head(out[:, -1, :])


class ContactLocationEstimator(LstmHead):
    """CLE: (B, T, S) scaled descriptors -> (B, 1) scaled contact location l."""

    def __init__(self, input_size: int = 12, hidden_size: int = HIDDEN_SIZE,
                 num_layers: int = NUM_LAYERS):
        super().__init__(input_size, 1, hidden_size, num_layers)


class ContactTypeEstimator(LstmHead):
    """CTE: (B, T, S) scaled descriptors -> (B, 3) logits of (none, point, line)."""

    def __init__(self, input_size: int = 12, hidden_size: int = HIDDEN_SIZE,
                 num_layers: int = NUM_LAYERS):
        super().__init__(input_size, len(CLASS_NAMES), hidden_size, num_layers)


class HeteroscedasticCLE(LstmHead):
    """CLE with a variance head: (B, T, S) scaled descriptors -> (B, 2) [mean, log variance]
    of the scaled contact location l (a Gaussian; trained with its negative log-likelihood)."""

    def __init__(self, input_size: int = 12, hidden_size: int = HIDDEN_SIZE,
                 num_layers: int = NUM_LAYERS):
        super().__init__(input_size, 2, hidden_size, num_layers)


UNCERTAINTY_METHODS = ("none", "ensemble", "heteroscedastic")
"""How a CPM estimates σ_l: not at all, by a deep ensemble's spread, by a variance head."""
DESCRIPTOR_KINDS = SENSOR_KINDS


class DescriptorMismatchError(ValueError):
    """A CPM trained on one descriptor configuration put into a system with another."""


@dataclass
class DescriptorSpec:
    """The descriptor a CPM reads: the `DescriptorConfig` fields (ROI bounds and cell sizes, m),
    S, the window length (descriptors), the kind (lidar / rgbd) it was trained on and the
    feature of each column (the paper's norm, or the end's x)."""

    config: dict
    """`dataclasses.asdict(DescriptorConfig)`: x_min ... z_max, g_x, g_y (m)."""
    S: int
    window: int = WINDOW
    kind: str = "lidar"
    feature: str = "norm"
    """'norm' (the paper's, series `<kind>_descriptor`) or 'end_x' (series `<kind>_end_x`):
    `drake_push.perception.dataset.FEATURES`. A model.json without it is 'norm'."""

    @classmethod
    def from_config(cls, config: DescriptorConfig, kind: str = "lidar",
                    window: int = WINDOW, feature: str = "norm") -> "DescriptorSpec":
        config.validate()
        if kind not in DESCRIPTOR_KINDS:
            raise ValueError(f"descriptor kind must be one of {DESCRIPTOR_KINDS}, got {kind!r}")
        return cls(config=dataclasses.asdict(config), S=config.S, window=int(window), kind=kind,
                   feature=feature).validate()

    def descriptor_config(self) -> DescriptorConfig:
        """The `DescriptorConfig` of this spec."""
        return DescriptorConfig(**self.config)

    def validate(self) -> "DescriptorSpec":
        """Raise ValueError naming the first bad field (the config's fields and bounds, S equal
        to the config's, a positive window, a known kind); return self when valid."""
        known = {f.name for f in dataclasses.fields(DescriptorConfig)}
        if not isinstance(self.config, dict) or not set(self.config) <= known:
            raise ValueError(f"descriptor.config must hold DescriptorConfig fields "
                             f"({', '.join(sorted(known))}), got {self.config!r}")
        config = self.descriptor_config().validate()
        if self.S != config.S:
            raise ValueError(f"descriptor.S = {self.S!r} but its config has S = {config.S}")
        if isinstance(self.window, bool) or not isinstance(self.window, int) or self.window < 1:
            raise ValueError(f"descriptor.window must be a positive integer, got "
                             f"{self.window!r}")
        if self.kind not in DESCRIPTOR_KINDS:
            raise ValueError(f"descriptor.kind must be one of {DESCRIPTOR_KINDS}, got "
                             f"{self.kind!r}")
        if self.feature not in FEATURES:
            raise ValueError(f"descriptor.feature must be one of {FEATURES}, got "
                             f"{self.feature!r}")
        return self

    def to_dict(self) -> dict:
        """model.json's entry; the feature only when it is not the norm, so a model on the
        norms is written exactly as before the feature existed."""
        d = {"config": dict(self.config), "S": self.S, "window": self.window, "kind": self.kind}
        return d if self.feature == "norm" else {**d, "feature": self.feature}


def descriptor_mismatch(model: DescriptorSpec, config=None, kind: str | None = None,
                        window: int | None = None) -> str | None:
    """None if a model trained on `model` fits a system with DescriptorConfig `config`, descriptor
    `kind` and window length `window` (each None = not checked); else a message naming the first
    differing field with both values."""
    pairs = []
    if config is not None:
        system = dataclasses.asdict(config)
        for name in sorted(set(system) | set(model.config)):
            pairs.append((f"descriptor.{name}", model.config.get(name), system.get(name)))
        pairs.append(("descriptor.S", model.S, config.S))
    if window is not None:
        pairs.append(("window", model.window, window))
    if kind is not None:
        pairs.append(("descriptor kind", model.kind, kind))
    for name, ours, theirs in pairs:
        same = ours == theirs
        if isinstance(ours, (int, float)) and isinstance(theirs, (int, float)) \
                and not isinstance(ours, bool):
            same = math.isclose(ours, theirs, rel_tol=1e-9, abs_tol=1e-12)
        if not same:
            return f"{name} differs: {ours!r} in the model, {theirs!r} in the system"
    return None


@dataclass
class CpmModel:
    """A trained CPM: both networks (eval mode, float32), the scalers and the descriptor spec.

    `metadata` holds what `model.json` records beyond that (data, training, metrics).
    """

    cle: ContactLocationEstimator
    """The CLE (a `HeteroscedasticCLE` for the heteroscedastic method; an ensemble's first)."""
    cte: ContactTypeEstimator
    input_scaler: MinMaxScaler
    l_scaler: MinMaxScaler
    descriptor: DescriptorSpec
    class_names: tuple = CLASS_NAMES
    metadata: dict = field(default_factory=dict)
    cle_members: tuple = ()
    """The ensemble's further CLEs, of `cle`'s class and sizes; empty without an ensemble."""
    sigma_floor: float = 0.0
    """σ_l floor (m), added in quadrature: σ = sqrt((scale σ_net)² + floor²)."""
    sigma_scale: float = 1.0
    """Calibration factor of the networks' σ_net (> 0; 1 as trained), fitted after training on
    validation windows (`drake_push.perception.recalibration`)."""
    sigma_scale_by_type: dict = field(default_factory=dict)
    """Calibration factors by the contact type the CTE estimates ({"point": s, "line": s},
    each > 0), used instead of `sigma_scale` in the windows it reads as that type; empty (as
    trained): `sigma_scale` in every window (`sigma_scales`)."""

    def __post_init__(self):
        self.cle_members = tuple(self.cle_members)
        for net in (self.cle, self.cte, *self.cle_members):
            net.eval()
        for i, member in enumerate(self.cle_members, start=1):
            if type(member) is not type(self.cle) or member.lstm.hidden_size != \
                    self.cle.lstm.hidden_size or member.lstm.num_layers != self.cle.lstm.num_layers:
                raise ValueError(f"CpmModel: ensemble member {i} is a {type(member).__name__} "
                                 f"with other sizes than the first CLE, a "
                                 f"{type(self.cle).__name__}")
        floor = self.sigma_floor
        if isinstance(floor, bool) or not isinstance(floor, (int, float)) \
                or not math.isfinite(floor) or floor < 0:
            raise ValueError(f"CpmModel.sigma_floor must be a finite number >= 0 (m), got "
                             f"{floor!r}")
        check_positive("CpmModel.sigma_scale", self.sigma_scale)
        self.sigma_scale_by_type = dict(self.sigma_scale_by_type)
        for name, factor in self.sigma_scale_by_type.items():
            if name not in SCALED_TYPES:
                raise ValueError(f"CpmModel.sigma_scale_by_type has the type {name!r}, "
                                 f"expected one of {SCALED_TYPES}")
            check_positive(f"CpmModel.sigma_scale_by_type[{name!r}]", factor)
        if self.input_scaler.num_features != self.descriptor.S:
            raise ValueError(f"CpmModel: input scaler has {self.input_scaler.num_features} "
                             f"features, the descriptor S = {self.descriptor.S}")
        if self.l_scaler.num_features != 1:
            raise ValueError(f"CpmModel: l scaler must have 1 feature, got "
                             f"{self.l_scaler.num_features}")

    @property
    def uncertainty(self) -> str:
        """'ensemble', 'heteroscedastic' or 'none' (σ_l is NaN); see UNCERTAINTY_METHODS."""
        if self.cle_members:
            return "ensemble"
        return "heteroscedastic" if isinstance(self.cle, HeteroscedasticCLE) else "none"

    @property
    def cles(self) -> tuple:
        """Every CLE network: `cle`, then `cle_members`."""
        return (self.cle, *self.cle_members)

    def predict(self, windows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """See `predict_windows`."""
        return predict_windows(self, windows)


def require_uncertainty(model: CpmModel, source: str = "the CPM model") -> CpmModel:
    """`model` if it estimates σ_l; else one ValueError naming `source` (e.g. its folder) and
    what it lacks. For what cannot run without σ_l, e.g. an uncertainty-aware stop."""
    if model.uncertainty == "none":
        raise ValueError(f"{source} has no uncertainty of the contact location (σ_l): it was "
                         f"trained without TrainingConfig.uncertainty (its model.json has no "
                         f"'uncertainty' entry and no ensemble members or variance head); "
                         f"train one with uncertainty 'heteroscedastic' or 'ensemble', or turn "
                         f"the option that needs σ_l off")
    return model


def scale_windows(windows, scaler: MinMaxScaler, chunk: int = 65536) -> np.ndarray:
    """Raw descriptor windows (..., T, S) (m) -> float32 scaled windows, as in training: the
    raw values are first rounded to float32 (the dataset's dtype), then scaled in float64."""
    raw = np.asarray(windows, dtype=np.float32)
    if raw.ndim < 3 or len(raw) <= chunk:
        return scaler.transform(raw).astype(np.float32)
    out = np.empty(raw.shape, dtype=np.float32)
    for start in range(0, len(raw), chunk):
        out[start:start + chunk] = scaler.transform(raw[start:start + chunk])
    return out


def contact_from_outputs(logits, l_scaled, l_scaler: MinMaxScaler):
    """CTE logits (N, 3) and CLE outputs (N,) -> (contact (N, 2) [type, l] float64,
    probabilities (N, 3) float64). type = argmax of the logits; l = the unscaled CLE output
    (m), or exactly 0 where type is none (the TactileSkin's convention)."""
    logits = np.asarray(logits, dtype=np.float64)
    kind = np.argmax(logits, axis=-1)
    l = l_scaler.inverse_transform(np.asarray(l_scaled, dtype=np.float64))
    l = np.where(kind == ContactType.NONE, 0.0, l)
    shifted = np.exp(logits - logits.max(axis=-1, keepdims=True))
    probabilities = shifted / shifted.sum(axis=-1, keepdims=True)
    return np.stack([kind.astype(np.float64), l], axis=-1), probabilities


def mixture_moments(means, variances=None) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of an equal-weight Gaussian mixture over the leading (member) axis:
    means (K, N), variances (K, N) or None (point estimates, variance 0) -> (mean (N,),
    variance (N,)) float64, variance = mean of the variances + the members' spread
    (population variance, ddof 0). One member gives its own mean and variance."""
    means = np.asarray(means, dtype=np.float64)
    variances = np.zeros_like(means) if variances is None else np.asarray(variances, np.float64)
    mean = means.mean(axis=0)
    return mean, variances.mean(axis=0) + ((means - mean) ** 2).mean(axis=0)


def _checked_windows(model: CpmModel, windows) -> tuple[np.ndarray, bool]:
    S, T = model.descriptor.S, model.descriptor.window
    try:
        windows = np.asarray(windows)
    except ValueError:  # ragged
        windows = np.asarray(None)
    if windows.dtype.kind not in "biuf":
        raise ValueError(f"windows must be a numeric array of shape (N, T, {S}) or (T, {S}) "
                         f"with T = {T}, got {windows.dtype} data")
    single = windows.ndim == 2
    if single:
        windows = windows[None]
    if windows.ndim != 3 or windows.shape[1:] != (T, S):
        raise ValueError(f"windows must have shape (N, T, {S}) or (T, {S}) with T = {T} (the "
                         f"model's window), got "
                         f"{np.shape(windows) if not single else windows.shape[1:]}")
    if not np.all(np.isfinite(windows)):
        index = tuple(int(i) for i in np.argwhere(~np.isfinite(windows))[0])
        raise ValueError(f"windows must be finite, got {windows[index]} at (window, step, "
                         f"column) {index if not single else index[1:]}")
    return windows, single


def _network_outputs(model: CpmModel, scaled: np.ndarray, batch_size: int):
    """CTE logits (N, 3) and each CLE's scaled mean (K, N) and variance (K, N; None without a
    variance head), float32, under torch.no_grad."""
    logits, means, log_vars = [], [], []
    with torch.no_grad():
        for start in range(0, len(scaled), batch_size):
            batch = torch.from_numpy(scaled[start:start + batch_size])
            logits.append(model.cte(batch).numpy())
            outputs = [net(batch).numpy() for net in model.cles]
            means.append(np.stack([out[:, 0] for out in outputs]))
            log_vars.append(np.stack([out[:, 1] for out in outputs]) if outputs[0].shape[1] > 1
                            else None)
    K = len(model.cles)
    if not logits:
        return np.zeros((0, 3), np.float32), np.zeros((K, 0), np.float32), None
    variances = None
    if log_vars[0] is not None:
        with np.errstate(over="ignore"):  # an overflow is an inf σ, reported as such
            variances = np.exp(np.concatenate(log_vars, axis=1))
    return np.concatenate(logits), np.concatenate(means, axis=1), variances


def sigma_scales(contact_type, scale: float, by_type: dict) -> np.ndarray:
    """The σ factor of each window (N,) from its estimated ContactType (N,): its type's factor
    in `by_type` ({"point"|"line": factor}) where it has one, else `scale`."""
    kind = np.rint(np.asarray(contact_type, dtype=np.float64))
    factors = np.full(kind.shape, float(scale))
    for name, factor in by_type.items():
        factors[kind == CLASS_NAMES.index(name)] = factor
    return factors


def predict_with_uncertainty(model: CpmModel, windows, batch_size: int = 4096, networks=None):
    """Raw windows (N, T, S) or one window (T, S) (m, oldest first) -> (contact [type, l]
    (N, 2), probabilities (N, 3), raw l̂ (N,) in m before zeroing for type none, σ_l (N,) in m);
    one window gives the leading axis dropped.

    l̂ is the CLE's output, for an ensemble the members' mean; σ_l the standard deviation of
    the Gaussian mixture of the members (`mixture_moments`: their spread, plus the variance
    head's variance when they have one), unscaled to metres, times the window's factor
    (`sigma_scales`: `model.sigma_scale`, or the factor of its estimated type), with
    `model.sigma_floor` added in quadrature. σ_l describes l̂ also where the type is none. It
    is NaN for a model without uncertainty ('none'); a non-finite σ_l from the networks (an
    overflowing log-variance) is returned as it is, never replaced. T and S must be the model's
    and every value finite, else ValueError. Runs every network under torch.no_grad, or with
    `networks` (the model's `WindowNetworks`) in numpy, to float32 rounding (the System's path)."""
    windows, single = _checked_windows(model, windows)
    scaled = scale_windows(windows, model.input_scaler)
    logits, means, variances = (_network_outputs(model, scaled, batch_size) if networks is None
                                else networks.network_outputs(scaled))
    plain = model.uncertainty == "none"
    l_scaled, variance = (means[0], None) if plain else mixture_moments(means, variances)
    contact, probabilities = contact_from_outputs(logits, l_scaled, model.l_scaler)
    if plain:
        sigma = np.full(len(l_scaled), np.nan)
    else:   # the factor of each window's estimated type
        scale = model.l_scaler.scale[0] * sigma_scales(contact[:, 0], model.sigma_scale,
                                                       model.sigma_scale_by_type)
        with np.errstate(over="ignore", invalid="ignore"):
            sigma = np.sqrt(variance * scale ** 2 + model.sigma_floor ** 2)
    l_raw = model.l_scaler.inverse_transform(l_scaled.astype(np.float64))
    if single:
        return contact[0], probabilities[0], l_raw[0], sigma[0]
    return contact, probabilities, l_raw, sigma


def predict_windows(model: CpmModel, windows, batch_size: int = 4096):
    """Raw windows (N, T, S) or one window (T, S) (m, oldest first) -> (contact [type, l]
    (N, 2), probabilities (N, 3), raw l̂ (N,) in m before zeroing for type none); one window
    gives the leading axis dropped. `predict_with_uncertainty` without σ_l (see there)."""
    contact, probabilities, l_raw, _ = predict_with_uncertainty(model, windows, batch_size)
    return contact, probabilities, l_raw
