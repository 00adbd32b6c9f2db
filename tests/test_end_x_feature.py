"""A CPM on the ends' x (`DescriptorSpec.feature = 'end_x'`) instead of the paper's norms: the
series keys, the dataset and training on `lidar_end_x`, the checkpoint, the System wired to the
sensors' `lidar_end_x` output in a station, and the frame-by-frame estimator."""

import json
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_push.cli import main
from drake_push.experiments.dataset import build_dataset
from drake_push.experiments.executors import error_result
from drake_push.experiments.spec import TrialSpec
from drake_push.experiments.store import TrialStore
from drake_push.experiments.summary import TrialResult
from drake_push.perception.checkpoint import load_cpm, save_cpm
from drake_push.perception.dataset import load_dataset, parse_series_key, series_key
from drake_push.perception.estimator import ContactEstimator
from drake_push.perception.models import (
    ContactLocationEstimator,
    ContactTypeEstimator,
    CpmModel,
    DescriptorSpec,
    MinMaxScaler,
)
from drake_push.sensing.descriptor import DescriptorConfig, descriptor_norms
from drake_push.station.builder import build_system
from drake_push.station.config import load_system_config
from drake_push.station.overrides import apply_overrides

import torch  # noqa: E402  (conftest imports pydrake first)

CFG = DescriptorConfig()
MODELS = Path(__file__).resolve().parents[1] / "models"


def test_series_keys_by_hand():
    assert series_key("lidar") == "lidar_descriptor"
    assert series_key("rgbd", "end_x") == "rgbd_end_x"
    assert parse_series_key("lidar_end_x") == ("lidar", "end_x")
    assert parse_series_key("rgbd") == ("rgbd", "norm")
    assert parse_series_key("rgbd_descriptor") == ("rgbd", "norm")
    with pytest.raises(ValueError, match="descriptor must be one of lidar, rgbd, "
                                         "lidar_descriptor, .* got 'sonar'"):
        parse_series_key("sonar")
    with pytest.raises(ValueError, match="descriptor feature must be one of .* got 'gap'"):
        series_key("lidar", "gap")
    with pytest.raises(ValueError, match="descriptor.feature must be one of .* got 'gap'"):
        DescriptorSpec.from_config(CFG, "lidar", 20, "gap")


def _end_x_trial(n: int, seed: int):
    """A trial series whose contact l is where the object's face comes nearest: its end x is
    0.30 m + a V around l (in front of P_start for the nearest columns, behind it elsewhere),
    its norms the same ends folded by the norm."""
    rng = np.random.default_rng(seed)
    centres = CFG.column_centers_y()
    l = rng.uniform(-0.2, 0.2, n)
    end_x = 0.302 + 0.1 * np.abs(centres[None] - l[:, None]) + rng.normal(0, 0.001, (n, 12))
    return {"time": 0.1 * np.arange(n), "contact": np.column_stack([np.ones(n), l]),
            "lidar_end_x": end_x, "lidar_descriptor": descriptor_norms(end_x, CFG)}


def test_a_dataset_of_the_ends_trains_a_cpm_that_reads_them(tmp_path, capsys):
    for split, seed in (("train", 0), ("val", 1)):
        spec = TrialSpec("tactile_record", "box", "mu1", (1.0, float(seed)))
        result = error_result(spec, "")
        result.summary.end_reason = "timeout"
        TrialStore(tmp_path / split).add(spec, TrialResult(summary=result.summary,
                                                           series=_end_x_trial(80, seed)))
    data = tmp_path / "ends.npz"
    assert main(["dataset", "--train", str(tmp_path / "train"), "--val", str(tmp_path / "val"),
                 "--out", str(data), "--feature", "end_x", "--sensors", "lidar"]) == 0
    arrays, metadata = load_dataset(data)
    assert metadata["descriptor_keys"] == ["lidar_end_x"]
    series = _end_x_trial(80, 0)
    # the first window's newest row is the trial's 20th end x row, not its norms
    np.testing.assert_allclose(arrays["lidar_end_x/X_train"][0, -1], series["lidar_end_x"][19],
                               rtol=1e-6)
    assert "lidar_descriptor/X_train" not in arrays
    out = tmp_path / "model"
    assert main(["train", "--data", str(data), "--out", str(out), "--descriptor", "lidar_end_x",
                 "--epochs", "1", "--batch-size", "16", "--no-progress"]) == 0
    sidecar = json.loads((out / "model.json").read_text())
    assert sidecar["descriptor"]["feature"] == "end_x"
    assert sidecar["data"]["key"] == "lidar_end_x"
    model = load_cpm(out)
    assert model.descriptor.feature == "end_x"
    assert series_key(model.descriptor.kind, model.descriptor.feature) == "lidar_end_x"
    # the input scaler was fitted on the ends (> 0.30 m everywhere), not on the norms (≥ 0)
    assert np.all(model.input_scaler.data_min > 0.30)
    capsys.readouterr()
    with pytest.raises(SystemExit):
        main(["train", "--data", str(data), "--out", str(tmp_path / "m2"),
              "--descriptor", "lidar_ends"])
    assert "descriptor must be one of lidar, rgbd, lidar_descriptor, lidar_end_x" in \
        capsys.readouterr().err
    assert not (tmp_path / "m2").exists()


def test_a_model_json_without_a_feature_reads_the_norms():
    shipped = load_cpm(MODELS / "cpm")
    assert "feature" not in json.loads((MODELS / "cpm" / "model.json").read_text())["descriptor"]
    assert shipped.descriptor.feature == "norm"
    assert series_key(shipped.descriptor.kind, shipped.descriptor.feature) == "lidar_descriptor"


def _model(feature: str = "end_x", T: int = 5) -> CpmModel:
    torch.manual_seed(0)
    return CpmModel(ContactLocationEstimator(12, 8, 1), ContactTypeEstimator(12, 8, 1),
                    MinMaxScaler([0.30] * 12, [0.60] * 12), MinMaxScaler([-0.3], [0.3]),
                    DescriptorSpec.from_config(CFG, "lidar", T, feature))


def test_the_station_feeds_a_model_of_the_ends_the_lidar_end_x_output(tmp_path):
    save_cpm(_model(), tmp_path / "ends")
    config = apply_overrides(load_system_config("lidar"),
                             [("cpm.model_dir", str(tmp_path / "ends"))])
    system = build_system(config, [2.0, 2.0])
    cpm = system.diagram.GetSubsystemByName("cpm")
    assert cpm.SENSOR_OUTPUT == "end_x"
    simulator = Simulator(system.diagram)
    simulator.AdvanceTo(0.45)
    root = simulator.get_context()
    window, count = cpm.get_window(cpm.GetMyContextFromRoot(root))
    end_x = system.diagram.GetOutputPort("lidar_end_x").Eval(root)
    assert count >= 3
    norms = system.diagram.GetOutputPort("lidar_descriptor").Eval(root)
    # the newest row is the LiDAR's end x (≈ 0.31 m where the box stands 1 cm in front of the
    # bumper, x_max = 0.62 m in the empty columns), not its norms (|end x − P_start's x|)
    np.testing.assert_array_equal(window[-1], end_x)
    assert np.all(end_x > 0.30) and np.max(np.abs(end_x - norms)) > 0.25


def test_the_frame_estimator_computes_the_ends_for_a_model_of_the_ends():
    # a flat face 1.2 cm in front of the bumper across all columns: each end x is 0.312 m
    ys = np.linspace(CFG.y_min + 0.001, CFG.y_max - 0.001, 600)
    points = np.column_stack([np.full(600, 0.312), ys, np.full(600, 0.5 * (CFG.z_min + CFG.z_max))])
    ends = ContactEstimator(_model("end_x"), "lidar").descriptor(points)
    np.testing.assert_allclose(ends, np.full(12, 0.312))
    norms = ContactEstimator(_model("norm"), "lidar").descriptor(points)
    np.testing.assert_allclose(norms, np.full(12, abs(0.312 - CFG.start_x)))
