"""Validation metrics of the Contact Perception Module on labelled windows, and the training
curves figure: plain numpy functions (no torch except through `predict_windows`).

`contact_metrics` is the one definition of the CPM's figures (CLE RMSE on the windows where
both the truth and the estimate see contact, CTE type accuracy, contact-presence accuracy);
`cle_errors_by_group` / `cle_errors_by_flicker` split the CLE's error by object and type or by
the label's flicker (docs/index.md, "The Contact Perception Module").
"""

import numpy as np

from drake_push.io import save_figure
from drake_push.perception.models import CLASS_NAMES, CpmModel, predict_windows


def check_split(X, l, kind, name: str, S: int | None = None):
    """(X float32 (N, T, S), l float32 (N,), type int64 (N,)) of a split, validated."""
    X = np.asarray(X)
    l = np.asarray(l)
    kind = np.asarray(kind)
    if X.ndim != 3 or l.shape != (len(X),) or kind.shape != (len(X),):
        raise ValueError(f"{name}: expected X (N, T, S), l (N,) and type (N,) of equal N, got "
                         f"{X.shape}, {l.shape} and {kind.shape}")
    if S is not None and X.shape[2] != S:
        raise ValueError(f"{name}: windows have {X.shape[2]} descriptor columns, expected {S}")
    if len(X) == 0:
        raise ValueError(f"{name}: no windows (0 samples); the CPM needs training and "
                         f"validation windows")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(l))):
        raise ValueError(f"{name}: X or l contains NaN or inf")
    if not np.all(np.isin(kind, np.arange(len(CLASS_NAMES)))):
        bad = sorted(set(np.unique(kind).tolist()) - set(range(len(CLASS_NAMES))))
        raise ValueError(f"{name}: contact types must be 0, 1 or 2 ({', '.join(CLASS_NAMES)}), "
                         f"got {bad}")
    return X.astype(np.float32), l.astype(np.float32), kind.astype(np.int64)


def cle_mask(kind: np.ndarray, cle_windows: str) -> np.ndarray:
    """Which windows the CLE is fitted and validated on."""
    return kind > 0 if cle_windows == "contact" else np.ones(len(kind), bool)


def contact_metrics(contact_pred, l_raw_pred, l_true, type_true) -> dict:
    """Validation metrics from predictions (contact [type, l] (N, 2), raw l̂ (N,), m) and the
    labels: CLE RMSE (m, unscaled, windows with true contact), RMSE of the CPM's l output over
    all windows (l = 0 where it says none), CTE accuracy, contact-presence accuracy (none vs
    any), the 3 x 3 confusion matrix (rows true, columns predicted) and the window counts."""
    type_pred = np.rint(np.asarray(contact_pred)[:, 0]).astype(np.int64)
    type_true = np.asarray(type_true, dtype=np.int64)
    l_true = np.asarray(l_true, dtype=np.float64)
    touching = type_true > 0
    n = len(type_true)
    confusion = np.zeros((3, 3), dtype=np.int64)
    np.add.at(confusion, (type_true, type_pred), 1)
    rmse = (float(np.sqrt(np.mean((np.asarray(l_raw_pred)[touching] - l_true[touching]) ** 2)))
            if touching.any() else float("nan"))
    return {
        "cle_rmse_m": rmse,
        "contact_l_rmse_m": float(np.sqrt(np.mean((np.asarray(contact_pred)[:, 1] - l_true) ** 2)))
        if n else float("nan"),
        "cte_accuracy": float(np.mean(type_pred == type_true)) if n else float("nan"),
        "presence_accuracy": float(np.mean((type_pred > 0) == touching)) if n else float("nan"),
        "confusion": confusion.tolist(),
        "windows": int(n),
        "contact_windows": int(touching.sum()),
    }


def cle_errors_by_group(l_raw_pred, l_true, type_true, groups) -> dict:
    """{group: {type name: {windows, cle_rmse_m, median_abs_error_m}}} of the CLE over the
    windows with true contact, `groups` naming each window's group (e.g. its trial's object)."""
    error = np.asarray(l_raw_pred, dtype=np.float64) - np.asarray(l_true, dtype=np.float64)
    type_true, groups = np.asarray(type_true), np.asarray(groups)
    table = {}
    for group in dict.fromkeys(groups.tolist()):
        for kind, name in ((1, "point"), (2, "line")):
            chosen = (groups == group) & (type_true == kind)
            if chosen.any():
                table.setdefault(group, {})[name] = {
                    "windows": int(chosen.sum()),
                    "cle_rmse_m": float(np.sqrt(np.mean(error[chosen] ** 2))),
                    "median_abs_error_m": float(np.median(np.abs(error[chosen])))}
    return table


def label_flicker_mask(l_true, type_true, trial, jump: float = 0.05,
                       radius: int = 10) -> np.ndarray:
    """Windows whose label flickers: within `radius` windows (10 = 1 s at 10 Hz) of a jump of l
    by more than `jump` (m) between consecutive contact windows of the same trial. `trial`
    gives each window's trial; a trial's windows are consecutive and in time order."""
    l_true, type_true, trial = (np.asarray(a) for a in (l_true, type_true, trial))
    mask = np.zeros(len(l_true), bool)
    for start, stop in _runs(trial):
        l, touching = l_true[start:stop], type_true[start:stop] > 0
        jumps = np.flatnonzero((np.abs(np.diff(l)) > jump) & touching[1:] & touching[:-1])
        near = np.zeros(stop - start + 1, int)  # +1 at [j - radius, j + 1 + radius]
        np.add.at(near, np.clip(jumps - radius, 0, None), 1)
        np.add.at(near, np.clip(jumps + 2 + radius, None, stop - start), -1)
        mask[start:stop] = np.cumsum(near)[:-1] > 0
    return mask


def _runs(values: np.ndarray):
    """(start, stop) of each run of equal consecutive values."""
    edges = np.flatnonzero(np.diff(values)) + 1
    return zip(np.r_[0, edges], np.r_[edges, len(values)])


def cle_errors_by_flicker(l_raw_pred, l_true, type_true, trial, jump: float = 0.05,
                          radius: int = 10) -> dict:
    """The CLE over the contact windows split by `label_flicker_mask`: the flickering windows'
    share of them and of the squared error, and the RMSE (m) inside and outside."""
    flicker = label_flicker_mask(l_true, type_true, trial, jump, radius)
    touching = np.asarray(type_true) > 0
    error = np.asarray(l_raw_pred, dtype=np.float64) - np.asarray(l_true, dtype=np.float64)
    squared = error[touching] ** 2
    flicker = flicker[touching]

    def rmse(chosen):
        return float(np.sqrt(np.mean(squared[chosen]))) if chosen.any() else float("nan")

    return {"jump_m": jump, "radius_windows": radius,
            "windows_fraction": float(flicker.mean()) if flicker.size else float("nan"),
            "squared_error_share": float(squared[flicker].sum() / squared.sum())
            if squared.sum() > 0 else float("nan"),
            "cle_rmse_flicker_m": rmse(flicker), "cle_rmse_steady_m": rmse(~flicker)}


def evaluate_cpm(model: CpmModel, X, l, kind) -> dict:
    """`contact_metrics` of `model` on the windows X (N, T, S) with labels l (m) and type."""
    X, l, kind = check_split(X, l, kind, "evaluation windows", model.descriptor.S)
    contact, _, l_raw = predict_windows(model, X)
    return contact_metrics(contact, l_raw, l, kind)


def plot_training_curves(cle_history, cte_history, path):
    """Writes a PNG of both networks' (`training.NetworkHistory`) training and validation losses per epoch, the kept epoch
    marked, to `path` atomically (matplotlib Agg). Returns the path."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 3.8), layout="constrained")
    axes = figure.subplots(1, 2)
    for ax, history, title, label in (
            (axes[0], cle_history, "Contact Location Estimator", "MSE (scaled l)"),
            (axes[1], cte_history, "Contact Type Estimator", "cross-entropy")):
        epochs = np.arange(1, len(history.train_loss) + 1)
        ax.plot(epochs, history.train_loss, label="train")
        ax.plot(epochs, history.val_loss, label="validation")
        if history.best_epoch >= 0:
            ax.axvline(history.best_epoch + 1, color="k", ls=":", lw=1,
                       label=f"kept: epoch {history.best_epoch + 1}")
        ax.set_yscale("log")
        ax.set_xlabel("epoch")
        ax.set_ylabel(label)
        ax.set_title(title)
        ax.legend()
    return save_figure(figure, path)
