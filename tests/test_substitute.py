"""Substitute systems: a CPM on the LiDAR or RGB-D descriptor drives the RPS while the skin is
logged as truth."""

import math
from pathlib import Path

import numpy as np
import pytest

from drake_push.experiments.metrics import estimate_metrics
from drake_push.station.builder import build_system
from drake_push.station.config import load_system_config
from drake_push.experiments.trial import configure, run_trial


def test_estimate_metrics_by_hand():
    truth = [[0, 0.0], [1, 0.10], [2, -0.05], [1, 0.20]]
    estimate = [[0, 0.0], [1, 0.13], [1, -0.01], [0, 0.0]]
    metrics = estimate_metrics(truth, estimate)
    # l over the two samples both see contact: errors 0.03 and 0.04 → RMSE sqrt(0.00125).
    assert metrics["l_rmse"] == pytest.approx(math.sqrt((0.03 ** 2 + 0.04 ** 2) / 2))
    assert metrics["presence_accuracy"] == pytest.approx(3 / 4)  # the last one missed contact
    assert metrics["type_accuracy"] == pytest.approx(2 / 4)


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    """A CPM trained for two epochs on random windows: wiring, not skill."""
    from drake_push.perception.checkpoint import save_cpm
    from drake_push.perception.training import TrainingConfig, train_cpm

    rng = np.random.default_rng(0)
    X = rng.uniform(0.0, 0.31, (64, 20, 12)).astype(np.float32)
    kinds = rng.integers(0, 3, 64)
    l = np.where(kinds > 0, rng.uniform(-0.2, 0.2, 64), 0.0).astype(np.float32)
    result = train_cpm(X[:48], l[:48], kinds[:48], X[48:], l[48:], kinds[48:],
                       TrainingConfig(epochs=2, progress=False))
    directory = tmp_path_factory.mktemp("cpm")
    save_cpm(result.model, directory)
    return directory


@pytest.mark.parametrize("name", ["lidar", "rgbd"])
def test_substitute_system_wires_the_cpm_and_logs_the_truth(name, tiny_model):
    config = configure(load_system_config(name), "box", "mu1")
    config.cpm.model_dir = str(tiny_model)
    config.trial.max_time = 3.0
    system = build_system(config, [2.0, 2.0])
    names = {s.get_name() for s in system.diagram.GetSystems()}
    assert {"cpm", "tactile_skin", f"{name}_descriptor"} <= names
    assert ("lidar_descriptor" in names) == (name == "lidar")  # only the driving sensor
    result = run_trial(config, [2.0, 2.0])
    series, summary = result.series, result.summary
    n = len(series["time"])
    assert series["estimated_contact"].shape == (n, 2)
    np.testing.assert_allclose(series["contact_probabilities"].sum(axis=1), 1.0, atol=1e-5)
    # Before 20 descriptors (2 s) the CPM says "no contact" and the robot approaches.
    assert np.all(series["estimated_contact"][:19, 0] == 0)
    assert series[f"{name}_descriptor"].shape == (n, 12)
    assert 0.0 <= summary.presence_accuracy <= 1.0 and 0.0 <= summary.type_accuracy <= 1.0


def test_missing_model_is_a_clear_error(tmp_path):
    config = load_system_config("lidar")
    config.cpm.model_dir = str(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="no trained CPM in cpm.model_dir"):
        build_system(config, [2.0, 2.0])


def test_a_shipped_model_is_found_by_its_name(tmp_path, monkeypatch):
    """cpm.model_dir names a folder, or else a model shipped in models/; a folder of that name
    in the working directory wins."""
    from drake_push.resources import data_dir
    from drake_push.station.config import CpmConfig

    monkeypatch.chdir(tmp_path)
    assert CpmConfig(model_dir="cpm").resolved_model_dir() == data_dir("models") / "cpm"
    assert CpmConfig().resolved_model_dir() == data_dir("models") / "cpm"
    (tmp_path / "cpm").mkdir()
    (tmp_path / "cpm" / "model.json").write_text("{}")
    assert CpmConfig(model_dir="cpm").resolved_model_dir() == Path("cpm")
    with pytest.raises(ValueError, match="no trained CPM in cpm.model_dir 'no_such_model'"):
        CpmConfig(model_dir="no_such_model").resolved_model_dir()


def test_shipped_model_is_the_default_and_matches_the_lidar_descriptor():
    from drake_push.perception.checkpoint import load_cpm, read_sidecar

    config = load_system_config("lidar")
    model_dir = config.cpm.resolved_model_dir()
    model = load_cpm(model_dir, config.sensors.descriptor, "lidar")
    assert model.descriptor.S == 12 and model.descriptor.window == 20
    metrics = read_sidecar(model_dir)["metrics"]
    # the validation metrics of both descriptors are recorded (the RGB-D ones without retraining)
    assert set(metrics["by_descriptor"]) == {"lidar", "rgbd"}
    assert metrics["by_descriptor"]["lidar"]["cte_accuracy"] > 0.9
    assert metrics["by_descriptor"]["lidar"]["presence_accuracy"] > 0.95
    # and the CLE's error per object and true type
    assert set(metrics["by_object"]) == {"box", "cylinder", "nonuniform_box"}
    assert metrics["by_object"]["cylinder"]["point"]["cle_rmse_m"] < 0.02
    # and split by label flicker: most of the squared error lies within 1 s of a label jump
    flicker = metrics["label_flicker"]
    assert flicker["squared_error_share"] > 0.5 > flicker["windows_fraction"]
    assert flicker["cle_rmse_steady_m"] < 0.5 * metrics["cle_rmse_m"]


def test_lidar_cpm_with_the_shipped_model_pushes_the_box_to_a_near_target():
    """The paper's verdict: the robot stops with its estimated contact point within d_succ of
    the target; the true contact point is then within d_succ + 2.5 cm of it (in the
    reproduction 89.6 % of the LiDAR TT pushes stopped with it within 7.5 cm; this one stops at
    7.3 cm). A CPM trial runs on past the true contact reaching the target, until the
    controller stops."""
    config = configure(load_system_config("lidar"), "box", "mu1")
    config.trial.max_time = 80.0
    result = run_trial(config, [1.5, 0.5], system_name="lidar")
    summary = result.summary
    assert summary.end_reason == "stopped", summary.one_line()
    assert summary.success_estimated
    assert summary.min_estimated_distance < config.trial.success_distance
    assert summary.min_distance < config.trial.success_distance + 0.025
    assert summary.success == (summary.min_distance < config.trial.success_distance)
    assert summary.presence_accuracy > 0.9
