"""The σ_l scale (CpmModel.sigma_scale, drake_push.perception.recalibration, `drake-push
calibrate`): σ is multiplied exactly, saved and loaded (old folders load with 1), and a model
whose errors are twice its σ is recalibrated with a factor of 2 that then covers 68 % / 95 %.
With factors by the estimated contact type (`sigma_scale_by_type`, `--by-type`), only that
type's σ is multiplied, and errors of a different size per type are fitted per type."""

import json

import numpy as np
import pytest

from drake_push.cli import main
from drake_push.perception.checkpoint import CheckpointError, load_cpm, save_cpm
from drake_push.perception.models import CpmModel, HeteroscedasticCLE, predict_with_uncertainty
from drake_push.perception.recalibration import (
    FIGURE,
    calibrate_model_dir,
    factors_label,
    recalibrate,
)

from cpm_helpers import located_windows, random_model  # noqa: E402

FACTOR = 2.0  # the labels' errors are FACTOR times the networks' σ


def with_scale(model: CpmModel, scale: float, floor: float = 0.0, by_type=None) -> CpmModel:
    return CpmModel(model.cle, model.cte, model.input_scaler, model.l_scaler, model.descriptor,
                    sigma_floor=floor, sigma_scale=scale, sigma_scale_by_type=by_type or {})


def test_sigma_scale_multiplies_sigma_and_leaves_the_estimate():
    model = random_model(HeteroscedasticCLE)
    X = located_windows(40, seed=4)[0]
    contact, _, l_raw, sigma = predict_with_uncertainty(model, X)
    half = predict_with_uncertainty(with_scale(model, 0.5), X)
    np.testing.assert_allclose(half[3], 0.5 * sigma, rtol=1e-12)
    np.testing.assert_array_equal(half[2], l_raw)
    np.testing.assert_array_equal(half[0], contact)
    floored = predict_with_uncertainty(with_scale(model, 0.5, floor=0.01), X)[3]
    np.testing.assert_allclose(floored, np.sqrt((0.5 * sigma) ** 2 + 0.01 ** 2), rtol=1e-12)
    for bad in (0.0, -1.0, float("nan"), float("inf"), True):
        with pytest.raises(ValueError, match="CpmModel.sigma_scale must be a positive number"):
            with_scale(model, bad)


def test_sigma_scale_is_saved_and_old_folders_load_with_one(tmp_path):
    model = with_scale(random_model(HeteroscedasticCLE), 0.7)
    save_cpm(model, tmp_path / "m")
    sidecar_path = tmp_path / "m" / "model.json"
    sidecar = json.loads(sidecar_path.read_text())
    assert sidecar["uncertainty"]["sigma_scale"] == 0.7
    X = located_windows(5, seed=5)[0]
    loaded = load_cpm(tmp_path / "m")
    assert loaded.sigma_scale == 0.7
    np.testing.assert_array_equal(predict_with_uncertainty(loaded, X)[3],
                                  predict_with_uncertainty(model, X)[3])
    del sidecar["uncertainty"]["sigma_scale"]  # written before the scale existed
    sidecar_path.write_text(json.dumps(sidecar))
    assert load_cpm(tmp_path / "m").sigma_scale == 1.0
    sidecar["uncertainty"]["sigma_scale"] = 0
    sidecar_path.write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match="uncertainty.sigma_scale is 0, expected"):
        load_cpm(tmp_path / "m")


def windows_with_errors(model: CpmModel, n: int = 20000, seed: int = 7):
    """Windows, and labels l whose error l̂ − l is N(0, (FACTOR σ_net)²); a tenth without
    contact (l = 0, left out of the fit); trial index = window index mod 12."""
    X, _, kind, _ = located_windows(n, seed=seed)
    _, _, l_hat, sigma = predict_with_uncertainty(model, X)
    rng = np.random.default_rng(seed)
    l = np.where(kind > 0, l_hat - FACTOR * sigma * rng.standard_normal(n), 0.0)
    return X, l, kind, np.arange(n) % 12


def test_recalibrate_finds_the_factor_and_covers_nominal():
    model = random_model(HeteroscedasticCLE, seed=1)
    X, l, kind, trial = windows_with_errors(model)
    groups = np.where(trial < 6, "box", "cylinder")
    calibrated, report = recalibrate(model, X, l, kind, trial, groups)
    assert report["sigma_scale"] == pytest.approx(FACTOR, rel=0.03)
    assert calibrated.sigma_scale == report["sigma_scale"] and model.sigma_scale == 1.0
    assert report["fitted_on"] == {"windows": int(np.sum(kind > 0)), "trials": 12}
    assert report["before"]["coverage_1sigma"] == pytest.approx(0.383, abs=0.02)
    assert report["calibrated"]["coverage_1sigma"] == pytest.approx(0.683, abs=0.02)
    assert report["calibrated"]["coverage_2sigma"] == pytest.approx(0.954, abs=0.01)
    assert [row["fitted_on"] for row in report["cross_fit"]] == ["even trials", "odd trials"]
    for row in report["cross_fit"]:
        assert row["sigma_scale"] == pytest.approx(FACTOR, rel=0.05)
        assert row["judged_on_the_others"]["coverage_1sigma"] == pytest.approx(0.683, abs=0.03)
    calibration = calibrated.metadata["metrics"]["calibration"]
    assert calibration["overall"]["coverage_1sigma"] == \
        pytest.approx(report["calibrated"]["coverage_1sigma"])
    assert set(calibration["by_group"]) == {"box", "cylinder"}
    assert "calibration" not in model.metadata.get("metrics", {})


def test_calibrate_command_writes_the_model_and_figure(tmp_path, capsys):
    model = random_model(HeteroscedasticCLE, seed=2)
    save_cpm(model, tmp_path / "model")
    X, l, kind, trial = windows_with_errors(model, n=6000)
    metadata = {"format": "drake-push contact dataset v1",
                "sources": {"val": [{"object": "box"}] * 12}}
    np.savez(tmp_path / "windows.npz", metadata=json.dumps(metadata),
             **{f"lidar_descriptor/{name}_val": array
                for name, array in (("X", X), ("l", l), ("type", kind), ("trial", trial))})
    out = tmp_path / "calibrated"
    assert main(["calibrate", "--model", str(tmp_path / "model"), "--data",
                 str(tmp_path / "windows.npz"), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    scale = load_cpm(out).sigma_scale
    assert scale == pytest.approx(FACTOR, rel=0.05)
    assert f"σ_l scale {scale:.4f}" in printed and "judged on the others" in printed
    assert (out / FIGURE).read_bytes()[:4] == b"\x89PNG"
    assert load_cpm(tmp_path / "model").sigma_scale == 1.0  # the source is untouched
    assert main(["calibrate", "--model", str(tmp_path / "model"), "--data",
                 str(tmp_path / "windows.npz"), "--out", str(tmp_path / "typed"),
                 "--by-type"]) == 0
    typed = load_cpm(tmp_path / "typed").sigma_scale_by_type
    assert set(typed) <= {"point", "line"} and typed
    assert f"where the CTE reads a point: σ_l scale {typed['point']:.4f}" in \
        capsys.readouterr().out
    # a model without σ_l is refused, naming its folder
    save_cpm(random_model(), tmp_path / "plain")
    with pytest.raises(ValueError, match=r"the CPM in .*plain has no uncertainty"):
        calibrate_model_dir(tmp_path / "plain", tmp_path / "windows.npz", tmp_path / "x")
    with pytest.raises(ValueError, match="has no 'rgbd_descriptor' validation windows"):
        calibrate_model_dir(tmp_path / "model", tmp_path / "windows.npz", tmp_path / "x",
                            descriptor="rgbd")
    # the windows of another feature than the model's are refused, naming the right one
    with pytest.raises(ValueError, match="reads the feature 'norm', the 'lidar_end_x' windows "
                                         "hold 'end_x': pass --descriptor lidar_descriptor"):
        calibrate_model_dir(tmp_path / "model", tmp_path / "windows.npz", tmp_path / "x",
                            descriptor="lidar_end_x")


def test_a_factor_by_type_scales_only_the_windows_estimated_as_that_type(tmp_path):
    model = random_model(HeteroscedasticCLE, seed=1)
    X = located_windows(400, seed=4)[0]
    contact, _, l_raw, sigma = predict_with_uncertainty(model, X)
    point = contact[:, 0] == 1
    assert point.any() and (~point).any()  # the random CTE reads both point and line
    typed = with_scale(model, 0.5, by_type={"point": 3.0})
    t_contact, _, t_l_raw, t_sigma = predict_with_uncertainty(typed, X)
    np.testing.assert_allclose(t_sigma[point], 3.0 * sigma[point], rtol=1e-12)
    np.testing.assert_allclose(t_sigma[~point], 0.5 * sigma[~point], rtol=1e-12)
    np.testing.assert_array_equal(t_contact, contact)
    np.testing.assert_array_equal(t_l_raw, l_raw)
    assert factors_label(0.5, typed.sigma_scale_by_type) == "σ × 3.000 point, else 0.500"
    assert factors_label(0.5, {}) == "σ × 0.500"
    # saved and loaded; a folder without the field loads with none
    save_cpm(typed, tmp_path / "m")
    sidecar_path = tmp_path / "m" / "model.json"
    sidecar = json.loads(sidecar_path.read_text())
    assert sidecar["uncertainty"]["sigma_scale_by_type"] == {"point": 3.0}
    np.testing.assert_array_equal(predict_with_uncertainty(load_cpm(tmp_path / "m"), X)[3],
                                  t_sigma)
    del sidecar["uncertainty"]["sigma_scale_by_type"]
    sidecar_path.write_text(json.dumps(sidecar))
    assert load_cpm(tmp_path / "m").sigma_scale_by_type == {}
    for bad in ({"none": 2.0}, {"point": 0.0}, {"line": float("inf")}, [2.0]):
        sidecar["uncertainty"]["sigma_scale_by_type"] = bad
        sidecar_path.write_text(json.dumps(sidecar).replace("Infinity", "1e999"))
        with pytest.raises(CheckpointError, match="uncertainty.sigma_scale_by_type is"):
            load_cpm(tmp_path / "m")
    with pytest.raises(ValueError, match="sigma_scale_by_type has the type 'none', expected"):
        with_scale(model, 1.0, by_type={"none": 2.0})
    with pytest.raises(ValueError, match=r"sigma_scale_by_type\['line'\] must be a positive"):
        with_scale(model, 1.0, by_type={"line": -1.0})


def test_recalibrate_by_type_fits_each_types_own_factor():
    """Point estimates err 3 times their σ_net, line estimates half of it: one factor fits
    neither type; a factor by type fits each, and all the windows cover nominal."""
    model = random_model(HeteroscedasticCLE, seed=1)
    X, _, kind, _ = located_windows(20000, seed=7)
    contact, _, l_hat, sigma = predict_with_uncertainty(model, X)
    factor = np.where(contact[:, 0] == 1, 3.0, 0.5)
    rng = np.random.default_rng(7)
    l = np.where(kind > 0, l_hat - factor * sigma * rng.standard_normal(len(X)), 0.0)
    trial = np.arange(len(X)) % 12
    one = recalibrate(model, X, l, kind, trial)[1]
    assert one["sigma_scale_by_type"] == {}
    calibrated, report = recalibrate(model, X, l, kind, trial, by_type=True)
    typed = report["sigma_scale_by_type"]
    assert typed["point"] == pytest.approx(3.0, rel=0.03)
    assert typed["line"] == pytest.approx(0.5, rel=0.08)
    assert calibrated.sigma_scale_by_type == typed and model.sigma_scale_by_type == {}
    assert report["calibrated"]["coverage_1sigma"] == pytest.approx(0.683, abs=0.02)
    assert report["calibrated"]["coverage_2sigma"] == pytest.approx(0.954, abs=0.01)
    # one factor, fitted on the mixture, leaves the line windows far too wide; theirs fits them
    line, touching = contact[:, 0] == 2, kind > 0
    error = np.abs(l_hat - l)[line & touching]
    assert np.mean(error <= one["sigma_scale"] * sigma[line & touching]) > 0.95
    assert np.mean(error <= typed["line"] * sigma[line & touching]) == pytest.approx(0.683,
                                                                                    abs=0.04)
    for row in report["cross_fit"]:
        assert row["sigma_scale_by_type"]["point"] == pytest.approx(3.0, rel=0.05)
    # the model's own σ now carries the factors: the windows estimated as a line get 0.5
    np.testing.assert_allclose(predict_with_uncertainty(calibrated, X)[3][line],
                               typed["line"] * sigma[line], rtol=1e-9)
