"""The Contact Perception Module's networks and its min-max scaler.

Two LSTMs read the same window of `window` (20) descriptors, oldest first, each descriptor the
S (12) proximity norms (m), min-max scaled per column to [0, 1] over the training windows:

- the Contact Location Estimator (CLE) regresses the lateral contact position l, scaled to
  [0, 1] over the training range of l (invert with the l scaler to get metres);
- the Contact Type Estimator (CTE) gives 3 logits, classes CLASS_NAMES = (none, point, line),
  the `ContactType` values 0, 1, 2.

Both are `nn.LSTM(S, 32, num_layers=2, batch_first=True)` -> output of the last step ->
`nn.Linear(32, 1)` / `nn.Linear(32, 3)` (REFERENCE.md §3).

`CpmModel` bundles the two networks, the two scalers and the descriptor they were trained on;
`predict_windows` is the one function that turns raw windows into contact estimates, used by the
training metrics and by the Drake System alike.
"""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from drake_push.sensing.descriptor import DescriptorConfig
from drake_push.sensing.tactile import ContactType  # imports pydrake, which must precede torch

import torch  # noqa: E402
from torch import nn  # noqa: E402

CLASS_NAMES = tuple(t.name.lower() for t in ContactType)
"""CTE class names, index = ContactType value: ('none', 'point', 'line')."""
HIDDEN_SIZE = 32
NUM_LAYERS = 2
WINDOW = 20
"""Descriptors per window: 2 s at 10 Hz."""


class MinMaxScaler:
    """Per-feature min-max scaling to [0, 1]: x' = (x - min) / (max - min).

    Features are the last axis: fit on inputs of shape (N, window, S) scales each of the S
    columns over all windows and steps; fit on l of shape (N,) treats it as one feature. A
    constant feature (max == min) maps to 0 and back to its value. Values outside the fitted
    range map outside [0, 1] (no clipping). JSON-serialisable with `to_dict` / `from_dict`.
    """

    def __init__(self, data_min, data_max):
        data_min = np.atleast_1d(np.asarray(data_min, dtype=np.float64))
        data_max = np.atleast_1d(np.asarray(data_max, dtype=np.float64))
        if data_min.ndim != 1 or data_min.shape != data_max.shape or data_min.size == 0:
            raise ValueError(f"MinMaxScaler: data_min and data_max must be two equal-length "
                             f"non-empty vectors, got shapes {data_min.shape} and "
                             f"{data_max.shape}")
        if not (np.all(np.isfinite(data_min)) and np.all(np.isfinite(data_max))):
            raise ValueError(f"MinMaxScaler: data_min and data_max must be finite, got "
                             f"{data_min.tolist()} and {data_max.tolist()}")
        if np.any(data_max < data_min):
            bad = int(np.argmax(data_max < data_min))
            raise ValueError(f"MinMaxScaler: feature {bad} has data_max {data_max[bad]} < "
                             f"data_min {data_min[bad]}")
        self.data_min = data_min
        self.data_max = data_max

    @classmethod
    def fit(cls, data) -> "MinMaxScaler":
        """Fits to `data` (..., F): min and max of each of the F features (last axis); a 1-D
        `data` is one feature. Raises ValueError on empty or non-finite data."""
        data = np.asarray(data, dtype=np.float64)
        if data.ndim == 1:
            data = data[:, None]
        flat = data.reshape(-1, data.shape[-1])
        if flat.shape[0] == 0:
            raise ValueError("MinMaxScaler.fit: no data to fit (0 samples)")
        if not np.all(np.isfinite(flat)):
            raise ValueError("MinMaxScaler.fit: data contains NaN or inf")
        return cls(flat.min(axis=0), flat.max(axis=0))

    @property
    def num_features(self) -> int:
        return int(self.data_min.size)

    @property
    def scale(self) -> np.ndarray:
        """max - min per feature, 1 where the feature is constant."""
        span = self.data_max - self.data_min
        return np.where(span > 0, span, 1.0)

    def _check(self, x: np.ndarray) -> None:
        if self.num_features > 1 and (x.ndim == 0 or x.shape[-1] != self.num_features):
            raise ValueError(f"MinMaxScaler: expected data with {self.num_features} features "
                             f"on the last axis, got shape {x.shape}")

    def transform(self, x) -> np.ndarray:
        """(x - min) / (max - min), float64, same shape as x."""
        x = np.asarray(x, dtype=np.float64)
        self._check(x)
        if self.num_features == 1:
            return (x - self.data_min[0]) / self.scale[0]
        return (x - self.data_min) / self.scale

    def inverse_transform(self, y) -> np.ndarray:
        """min + y (max - min), float64, same shape as y."""
        y = np.asarray(y, dtype=np.float64)
        self._check(y)
        if self.num_features == 1:
            return y * self.scale[0] + self.data_min[0]
        return y * self.scale + self.data_min

    def to_dict(self) -> dict:
        return {"data_min": self.data_min.tolist(), "data_max": self.data_max.tolist()}

    @classmethod
    def from_dict(cls, data) -> "MinMaxScaler":
        if not isinstance(data, dict) or set(data) != {"data_min", "data_max"}:
            raise ValueError(f"MinMaxScaler.from_dict: expected a dict with keys data_min and "
                             f"data_max, got {data!r}")
        return cls(data["data_min"], data["data_max"])

    def __eq__(self, other) -> bool:
        return (isinstance(other, MinMaxScaler) and np.array_equal(self.data_min, other.data_min)
                and np.array_equal(self.data_max, other.data_max))

    def __repr__(self) -> str:
        return f"MinMaxScaler(data_min={self.data_min.tolist()}, data_max={self.data_max.tolist()})"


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


DESCRIPTOR_KINDS = ("lidar", "rgbd")


class DescriptorMismatchError(ValueError):
    """A CPM trained on one descriptor configuration put into a system with another."""


@dataclass
class DescriptorSpec:
    """The descriptor a CPM reads: the `DescriptorConfig` fields (ROI bounds and cell sizes, m),
    S, the window length (descriptors) and the kind (lidar / rgbd) it was trained on."""

    config: dict
    """`dataclasses.asdict(DescriptorConfig)`: x_min ... z_max, g_x, g_y (m)."""
    S: int
    window: int = WINDOW
    kind: str = "lidar"

    @classmethod
    def from_config(cls, config: DescriptorConfig, kind: str = "lidar",
                    window: int = WINDOW) -> "DescriptorSpec":
        config.validate()
        if kind not in DESCRIPTOR_KINDS:
            raise ValueError(f"descriptor kind must be one of {DESCRIPTOR_KINDS}, got {kind!r}")
        return cls(config=dataclasses.asdict(config), S=config.S, window=int(window), kind=kind)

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
        return self

    def to_dict(self) -> dict:
        return {"config": dict(self.config), "S": self.S, "window": self.window,
                "kind": self.kind}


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
    cte: ContactTypeEstimator
    input_scaler: MinMaxScaler
    l_scaler: MinMaxScaler
    descriptor: DescriptorSpec
    class_names: tuple = CLASS_NAMES
    metadata: dict = field(default_factory=dict)

    def __post_init__(self):
        self.cle.eval()
        self.cte.eval()
        if self.input_scaler.num_features != self.descriptor.S:
            raise ValueError(f"CpmModel: input scaler has {self.input_scaler.num_features} "
                             f"features, the descriptor S = {self.descriptor.S}")
        if self.l_scaler.num_features != 1:
            raise ValueError(f"CpmModel: l scaler must have 1 feature, got "
                             f"{self.l_scaler.num_features}")

    def predict(self, windows) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """See `predict_windows`."""
        return predict_windows(self, windows)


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


def predict_windows(model: CpmModel, windows, batch_size: int = 4096):
    """Raw windows (N, T, S) or one window (T, S) (m, oldest first) -> (contact [type, l]
    (N, 2), probabilities (N, 3), raw l̂ (N,) in m before zeroing for type none); one window
    gives the leading axis dropped. Runs both networks under torch.no_grad. T and S must be the
    model's (`model.descriptor.window`, `.S`) and every value finite, else ValueError."""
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
    scaled = scale_windows(windows, model.input_scaler)
    logits, l_scaled = [], []
    with torch.no_grad():
        for start in range(0, len(scaled), batch_size):
            batch = torch.from_numpy(scaled[start:start + batch_size])
            logits.append(model.cte(batch).numpy())
            l_scaled.append(model.cle(batch)[:, 0].numpy())
    if not logits:
        logits, l_scaled = [np.zeros((0, 3), np.float32)], [np.zeros(0, np.float32)]
    logits, l_scaled = np.concatenate(logits), np.concatenate(l_scaled)
    contact, probabilities = contact_from_outputs(logits, l_scaled, model.l_scaler)
    l_raw = model.l_scaler.inverse_transform(l_scaled.astype(np.float64))
    if single:
        return contact[0], probabilities[0], l_raw[0]
    return contact, probabilities, l_raw
