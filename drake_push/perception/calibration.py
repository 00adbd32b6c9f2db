"""Calibration of σ_l, measured on labelled windows: plain numpy functions (torch only through
`predict_with_uncertainty`) and the reliability figure.

If the CLE's error e = l̂ − l were Gaussian with the predicted standard deviation σ_l, the share
of windows with |e| ≤ k σ_l would be erf(k / √2): 68.3 % at k = 1 and 95.4 % at k = 2
(`nominal_coverage`). The observed share (`coverage`) says whether σ_l is too small (below
nominal: over-confident) or too large. A reliability curve is the observed against the nominal
share over a range of levels p, at k_p = Φ⁻¹((1 + p) / 2).

Only windows with true contact count (as for the CLE's RMSE, `cpm_metrics.contact_metrics`).
A window whose σ_l is not finite (NaN: the model has no uncertainty; inf or NaN from the
networks) is never counted as covered or replaced by a value: it is left out of the shares
and the NLL and counted in `sigma_nonfinite`.
"""

import math
from statistics import NormalDist

import numpy as np

from drake_push.io import save_figure
from drake_push.perception.models import CLASS_NAMES, CpmModel, predict_with_uncertainty

LEVELS = tuple(round(p, 2) for p in np.arange(0.05, 0.951, 0.05)) + (0.99,)
"""Nominal coverage levels of the reliability curve."""


def nominal_coverage(k: float) -> float:
    """P(|Z| ≤ k) for a standard normal Z: erf(k / √2)."""
    return math.erf(k / math.sqrt(2.0))


def k_for_level(level: float) -> float:
    """k with P(|Z| ≤ k) = level, for 0 < level < 1."""
    if not 0.0 < level < 1.0:
        raise ValueError(f"a coverage level must be in (0, 1), got {level!r}")
    return NormalDist().inv_cdf((1.0 + level) / 2.0)


def _pairs(error, sigma) -> tuple[np.ndarray, np.ndarray]:
    error = np.asarray(error, dtype=np.float64)
    sigma = np.asarray(sigma, dtype=np.float64)
    if error.shape != sigma.shape or error.ndim != 1:
        raise ValueError(f"error and sigma must be two vectors of equal length, got shapes "
                         f"{error.shape} and {sigma.shape}")
    if not np.all(np.isfinite(error)):
        raise ValueError("the errors l̂ − l must be finite")
    if np.any(sigma < 0):
        raise ValueError(f"sigma must be >= 0, got {sigma[sigma < 0][0]!r}")
    finite = np.isfinite(sigma)
    return error[finite], sigma[finite]


def coverage(error, sigma, k: float) -> float:
    """Share of the windows with a finite σ whose |error| ≤ k σ (NaN when none has one)."""
    error, sigma = _pairs(error, sigma)
    return float(np.mean(np.abs(error) <= k * sigma)) if error.size else float("nan")


def reliability_curve(error, sigma, levels=LEVELS) -> np.ndarray:
    """Observed coverage at each nominal level (k = `k_for_level(level)`), finite σ only."""
    return np.array([coverage(error, sigma, k_for_level(level)) for level in levels])


def gaussian_nll(error, sigma) -> float:
    """Mean Gaussian negative log-likelihood (nats, l in m) of the errors under N(0, σ²) over
    the windows with a finite σ: ½ log(2π σ²) + e² / (2 σ²); inf if some σ is 0 (and its error
    is not), NaN when no σ is finite."""
    error, sigma = _pairs(error, sigma)
    if not error.size:
        return float("nan")
    with np.errstate(divide="ignore", invalid="ignore"):
        terms = 0.5 * np.log(2 * np.pi * sigma ** 2) + error ** 2 / (2 * sigma ** 2)
    terms = np.where(sigma == 0, np.where(error == 0, -np.inf, np.inf), terms)
    return float(np.mean(terms))


def sigma_floor_for_coverage(error, sigma, k: float = 1.0, level: float | None = None,
                             tolerance: float = 1e-6) -> float:
    """The smallest floor f (m) for which σ' = sqrt(σ² + f²) covers `level` (default
    `nominal_coverage(k)`) of the windows within k σ', by bisection to `tolerance` (m); 0 when
    σ alone already does. Fit it on windows other than those it is judged on (e.g. held-out
    training trials). Windows with a non-finite σ are left out (ValueError if none is left)."""
    error, sigma = _pairs(error, sigma)
    if not error.size:
        raise ValueError("sigma_floor_for_coverage: no window has a finite sigma")
    level = nominal_coverage(k) if level is None else level
    if not 0.0 < level < 1.0:
        raise ValueError(f"a coverage level must be in (0, 1), got {level!r}")

    def covered(floor):
        return np.mean(np.abs(error) <= k * np.sqrt(sigma ** 2 + floor ** 2)) >= level

    if covered(0.0):
        return 0.0
    low, high = 0.0, float(np.max(np.abs(error))) / k + tolerance
    while high - low > tolerance:
        middle = 0.5 * (low + high)
        low, high = (low, middle) if covered(middle) else (middle, high)
    return high


SCALES = np.geomspace(0.05, 20.0, 4001)
"""The candidate factors of `sigma_scale_for_coverage` (0.15 % apart)."""


def sigma_scale_for_coverage(error, sigma_net, floor: float = 0.0, ks=(1.0, 2.0),
                             scales=SCALES) -> float:
    """The factor s of σ = sqrt((s σ_net)² + floor²) whose coverage is nearest the nominal
    share at every k of `ks`: of `scales`, the one with the smallest largest gap
    |coverage(k) − nominal_coverage(k)| (among equals, the nearest to 1 in ratio). With errors
    heavier-tailed than a Gaussian no s makes 1σ and 2σ both nominal; this one balances them.
    Fit it on windows other than those it is judged on. Windows with a non-finite σ_net are
    left out (ValueError if none is left)."""
    error, sigma_net = _pairs(error, sigma_net)
    if not error.size:
        raise ValueError("sigma_scale_for_coverage: no window has a finite sigma")
    if not (math.isfinite(floor) and floor >= 0):
        raise ValueError(f"sigma_scale_for_coverage: floor must be a finite number >= 0 (m), "
                         f"got {floor!r}")
    scales = np.asarray(scales, dtype=np.float64)
    magnitude = np.abs(error)
    gaps = np.zeros(len(scales))
    for k in ks:
        nominal = nominal_coverage(k)
        observed = np.array([np.mean(magnitude <= k * np.sqrt((s * sigma_net) ** 2 + floor ** 2))
                             for s in scales])
        gaps = np.maximum(gaps, np.abs(observed - nominal))
    best = np.flatnonzero(gaps <= gaps.min() + 1e-12)
    return float(scales[best[np.argmin(np.abs(np.log(scales[best])))]])


def calibration_summary(l_hat, sigma, l_true) -> dict:
    """σ_l against the errors of l̂ (m) on some windows: their count, how many have a
    non-finite σ, the 1σ and 2σ coverage (and their nominal 68.3 / 95.4 %), the NLL, the RMSE
    (m, all windows) and the mean and median σ (m, finite σ)."""
    error = np.asarray(l_hat, dtype=np.float64) - np.asarray(l_true, dtype=np.float64)
    sigma = np.asarray(sigma, dtype=np.float64)
    finite = sigma[np.isfinite(sigma)]
    return {"windows": int(error.size),
            "sigma_nonfinite": int(error.size - finite.size),
            "coverage_1sigma": coverage(error, sigma, 1.0),
            "coverage_2sigma": coverage(error, sigma, 2.0),
            "nominal_1sigma": nominal_coverage(1.0), "nominal_2sigma": nominal_coverage(2.0),
            "nll": gaussian_nll(error, sigma),
            "rmse_m": float(np.sqrt(np.mean(error ** 2))) if error.size else float("nan"),
            "mean_sigma_m": float(finite.mean()) if finite.size else float("nan"),
            "median_sigma_m": float(np.median(finite)) if finite.size else float("nan")}


def calibration_by_group(l_hat, sigma, l_true, type_true, groups) -> dict:
    """{group: {type name: calibration_summary}} over the windows with true contact, `groups`
    naming each window's group (e.g. its trial's object); the shape of
    `cpm_metrics.cle_errors_by_group`."""
    l_hat, sigma, l_true = (np.asarray(a, dtype=np.float64) for a in (l_hat, sigma, l_true))
    type_true, groups = np.asarray(type_true), np.asarray(groups)
    table = {}
    for group in dict.fromkeys(groups.tolist()):
        for kind in range(1, len(CLASS_NAMES)):
            chosen = (groups == group) & (type_true == kind)
            if chosen.any():
                table.setdefault(group, {})[CLASS_NAMES[kind]] = calibration_summary(
                    l_hat[chosen], sigma[chosen], l_true[chosen])
    return table


def calibration_report(l_hat, sigma, l_true, type_true, groups=None, levels=LEVELS) -> dict:
    """The calibration of σ_l on labelled windows (contact windows only): `overall` and
    `by_type` summaries, `by_group` (with `groups`, see `calibration_by_group`) and the
    `reliability` curve {levels, observed}."""
    l_hat, sigma, l_true = (np.asarray(a, dtype=np.float64) for a in (l_hat, sigma, l_true))
    type_true = np.asarray(type_true)
    touching = type_true > 0
    report = {"overall": calibration_summary(l_hat[touching], sigma[touching],
                                             l_true[touching]),
              "by_type": {CLASS_NAMES[kind]: calibration_summary(
                  l_hat[type_true == kind], sigma[type_true == kind], l_true[type_true == kind])
                  for kind in range(1, len(CLASS_NAMES)) if np.any(type_true == kind)},
              "reliability": {"levels": list(levels), "observed": reliability_curve(
                  l_hat[touching] - l_true[touching], sigma[touching], levels).tolist()}}
    if groups is not None:
        report["by_group"] = calibration_by_group(l_hat, sigma, l_true, type_true, groups)
    return report


def evaluate_calibration(model: CpmModel, X, l, kind, groups=None) -> dict:
    """`calibration_report` of `model` on the windows X (N, T, S) (m) with labels l (m) and
    type, plus the model's uncertainty method."""
    _, _, l_raw, sigma = predict_with_uncertainty(model, X)
    return {"method": model.uncertainty, **calibration_report(l_raw, sigma, l, kind, groups)}


def plot_reliability(panels: dict, path, title: str = "σ_l calibration"):
    """Writes a PNG reliability figure to `path` atomically (matplotlib Agg): one panel per key
    of `panels` (e.g. 'all windows', then each object), each {method: (levels, observed)},
    observed against nominal coverage with the diagonal of a calibrated σ. Returns the path."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    figure = Figure(figsize=(3.6 * max(1, len(panels)), 3.8), layout="constrained")
    axes = np.atleast_1d(figure.subplots(1, max(1, len(panels))))
    for ax, (name, curves) in zip(axes, panels.items()):
        ax.plot([0, 1], [0, 1], color="k", ls=":", lw=1, label="calibrated")
        for method, (levels, observed) in curves.items():
            ax.plot(levels, observed, marker=".", label=method)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_aspect("equal")
        ax.set_xlabel("nominal coverage")
        ax.set_ylabel("observed share within k σ_l")
        ax.set_title(name)
        ax.legend(loc="upper left", fontsize=8)
    figure.suptitle(title)
    return save_figure(figure, path)
