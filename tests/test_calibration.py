"""Calibration of σ_l (drake_push.perception.calibration) on synthetic errors with a known
answer: Gaussian errors with the predicted σ are covered 68.3 / 95.4 % of the time, a σ too
small by 2x only P(|Z| <= 1/2) = 38.3 / 68.3 %; non-finite σ is counted, never covered."""

import math

import numpy as np
import pytest

from drake_push.perception.calibration import (
    LEVELS,
    calibration_by_group,
    calibration_report,
    calibration_summary,
    coverage,
    gaussian_nll,
    k_for_level,
    nominal_coverage,
    plot_reliability,
    reliability_curve,
    sigma_floor_for_coverage,
    sigma_scale_for_coverage,
)


def gaussian_errors(n: int = 40000, seed: int = 0):
    """Errors e ~ N(0, σ²) with σ drawn per window from 0.5–5 cm: (errors, σ) in m."""
    rng = np.random.default_rng(seed)
    sigma = rng.uniform(0.005, 0.05, n)
    return rng.normal(0.0, sigma), sigma


def test_nominal_levels():
    assert nominal_coverage(1.0) == pytest.approx(0.682689, abs=1e-6)
    assert nominal_coverage(2.0) == pytest.approx(0.954500, abs=1e-6)
    assert k_for_level(0.95) == pytest.approx(1.959964, abs=1e-6)
    assert nominal_coverage(k_for_level(0.3)) == pytest.approx(0.3, abs=1e-12)
    for bad in (0.0, 1.0, -0.1):
        with pytest.raises(ValueError, match="coverage level must be in"):
            k_for_level(bad)


def test_calibrated_sigma_covers_68_and_95_percent():
    error, sigma = gaussian_errors()
    assert coverage(error, sigma, 1.0) == pytest.approx(0.6827, abs=0.01)
    assert coverage(error, sigma, 2.0) == pytest.approx(0.9545, abs=0.005)
    observed = reliability_curve(error, sigma)
    np.testing.assert_allclose(observed, LEVELS, atol=0.012)


def test_sigma_too_small_by_two_is_over_confident():
    error, sigma = gaussian_errors()
    half = sigma / 2
    assert coverage(error, half, 1.0) == pytest.approx(math.erf(0.5 / math.sqrt(2)), abs=0.01)
    assert coverage(error, half, 1.0) == pytest.approx(0.383, abs=0.01)
    assert coverage(error, half, 2.0) == pytest.approx(0.683, abs=0.01)
    # a σ twice too large is under-confident: P(|Z| <= 2) = 95.4 % at "1σ"
    assert coverage(error, 2 * sigma, 1.0) == pytest.approx(0.954, abs=0.01)
    # every nominal level below the diagonal when over-confident
    assert np.all(reliability_curve(error, half)[:-1] < np.asarray(LEVELS[:-1]) - 0.02)


def test_nll_hand_values_and_minimum_at_the_true_sigma():
    assert gaussian_nll([0.0], [1.0]) == pytest.approx(0.5 * math.log(2 * math.pi))
    assert gaussian_nll([0.02], [0.01]) == pytest.approx(0.5 * math.log(2 * math.pi * 1e-4) + 2)
    error, sigma = gaussian_errors()
    true = gaussian_nll(error, sigma)
    assert true < gaussian_nll(error, sigma / 2) and true < gaussian_nll(error, sigma * 2)
    # expected NLL of a calibrated Gaussian: E[½ log(2πσ²)] + ½
    assert true == pytest.approx(np.mean(0.5 * np.log(2 * np.pi * sigma ** 2)) + 0.5, abs=0.02)
    assert gaussian_nll([0.01], [0.0]) == math.inf


def test_nonfinite_sigma_is_counted_never_covered_nor_replaced():
    error = np.array([0.0, 0.001, 0.5, 0.0])
    sigma = np.array([0.01, np.nan, np.inf, 0.01])
    summary = calibration_summary(error, sigma, np.zeros(4))
    assert summary["windows"] == 4 and summary["sigma_nonfinite"] == 2
    # shares over the two finite-σ windows, both within 1σ; the inf one is not "covered"
    assert summary["coverage_1sigma"] == 1.0
    assert summary["mean_sigma_m"] == pytest.approx(0.01)
    none = calibration_summary(error, np.full(4, np.nan), np.zeros(4))
    assert none["sigma_nonfinite"] == 4
    assert math.isnan(none["coverage_1sigma"]) and math.isnan(none["nll"])
    assert math.isnan(none["mean_sigma_m"])
    with pytest.raises(ValueError, match="sigma must be >= 0"):
        coverage([0.0], [-0.01], 1.0)
    with pytest.raises(ValueError, match="errors .* must be finite"):
        coverage([np.nan], [0.01], 1.0)
    with pytest.raises(ValueError, match="equal length"):
        coverage([0.0, 0.0], [0.01], 1.0)


def test_by_group_and_type_and_report_use_contact_windows_only():
    error, sigma = gaussian_errors(24000, seed=1)
    n = len(error)
    groups = np.where(np.arange(n) % 2 == 0, "box", "cylinder")
    kind = np.where(np.arange(n) % 3 == 0, 2, 1)
    kind[:: 7] = 0  # no contact: left out whatever its error
    sigma = np.where(groups == "cylinder", sigma / 2, sigma)  # the cylinder's σ too small
    l_true = np.zeros(n)
    error[kind == 0] = 10.0
    table = calibration_by_group(error, sigma, l_true, kind, groups)
    assert set(table) == {"box", "cylinder"} and set(table["box"]) == {"point", "line"}
    for name in ("point", "line"):
        assert table["box"][name]["coverage_1sigma"] == pytest.approx(0.683, abs=0.03)
        assert table["cylinder"][name]["coverage_1sigma"] == pytest.approx(0.383, abs=0.03)
        assert table["box"][name]["windows"] == int(np.sum((groups == "box") & (kind == (
            1 if name == "point" else 2))))
    report = calibration_report(error, sigma, l_true, kind, groups)
    assert report["overall"]["windows"] == int(np.sum(kind > 0))
    assert report["overall"]["coverage_2sigma"] == pytest.approx((0.954 + 0.683) / 2, abs=0.02)
    assert report["by_group"] == table
    assert len(report["reliability"]["observed"]) == len(LEVELS)
    assert set(report["by_type"]) == {"point", "line"}


def test_reliability_figure_is_written(tmp_path):
    error, sigma = gaussian_errors(2000)
    panels = {"all": {"calibrated": (LEVELS, reliability_curve(error, sigma)),
                      "too small": (LEVELS, reliability_curve(error, sigma / 2))},
              "box": {"calibrated": (LEVELS, reliability_curve(error, sigma))}}
    (tmp_path / "sub").mkdir()
    path = plot_reliability(panels, tmp_path / "sub" / "reliability.png")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10000
    assert not list((tmp_path / "sub").glob("*.tmp*"))


def test_sigma_floor_for_coverage_recovers_a_missing_noise():
    rng = np.random.default_rng(2)
    error = rng.normal(0.0, 0.01, 40000)  # 1 cm noise the σ does not know about
    floor = sigma_floor_for_coverage(error, np.zeros_like(error))
    assert floor == pytest.approx(0.01, rel=0.02)
    # with a partial σ of 0.6 cm, the missing part is 0.8 cm (0.6² + 0.8² = 1²)
    assert sigma_floor_for_coverage(error, np.full_like(error, 0.006)) == \
        pytest.approx(0.008, rel=0.04)
    # already calibrated (or too large): no floor
    assert sigma_floor_for_coverage(error, np.full_like(error, 0.012)) == 0.0
    # the 2σ variant aims at 95.4 %
    assert sigma_floor_for_coverage(error, np.zeros_like(error), k=2.0) == \
        pytest.approx(0.01, rel=0.03)
    with pytest.raises(ValueError, match="no window has a finite sigma"):
        sigma_floor_for_coverage([0.1], [np.nan])


def test_sigma_scale_for_coverage_undoes_a_known_factor():
    error, sigma = gaussian_errors()
    # σ_net twice the true σ: the factor is 1/2; a third of it: 3
    assert sigma_scale_for_coverage(error, 2 * sigma) == pytest.approx(0.5, rel=0.01)
    assert sigma_scale_for_coverage(error, sigma / 3) == pytest.approx(3.0, rel=0.01)
    assert sigma_scale_for_coverage(error, sigma) == pytest.approx(1.0, rel=0.01)
    # with a floor: σ = sqrt((s · 2σ_true)² + f²) is calibrated for some s < 1/2
    floored = sigma_scale_for_coverage(error, 2 * sigma, floor=0.005)
    assert floored < 0.5
    assert coverage(error, np.sqrt((floored * 2 * sigma) ** 2 + 0.005 ** 2), 1.0) == \
        pytest.approx(0.683, abs=0.02)
    with pytest.raises(ValueError, match="no window has a finite sigma"):
        sigma_scale_for_coverage([0.1], [np.nan])
    with pytest.raises(ValueError, match="floor must be a finite number >= 0"):
        sigma_scale_for_coverage([0.1], [0.1], floor=-0.01)


def test_sigma_scale_balances_1_and_2_sigma_for_heavy_tails():
    """Laplace errors with σ_net their standard deviation: 1σ covers 75.7 % (too many), 2σ
    94.1 %. A factor s gives 1 − exp(−√2 k s); the fitted s balances both gaps."""
    rng = np.random.default_rng(3)
    error = rng.laplace(0.0, 0.01 / math.sqrt(2), 200000)
    sigma = np.full_like(error, 0.01)
    assert coverage(error, sigma, 1.0) == pytest.approx(1 - math.exp(-math.sqrt(2)), abs=0.005)
    scale = sigma_scale_for_coverage(error, sigma)
    gap1 = abs(1 - math.exp(-math.sqrt(2) * scale) - nominal_coverage(1.0))
    gap2 = abs(1 - math.exp(-2 * math.sqrt(2) * scale) - nominal_coverage(2.0))
    assert scale < 1 and gap1 == pytest.approx(gap2, abs=0.005)
    # the closed-form balance: 1 − e^{−a} − 0.6827 = 0.9545 − 1 + e^{−2a}, a = √2 s
    a = -math.log((-1 + math.sqrt(1 + 4 * (2 - nominal_coverage(1.0) - nominal_coverage(2.0))))
                  / 2)
    assert scale == pytest.approx(a / math.sqrt(2), rel=0.01)
