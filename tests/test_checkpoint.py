"""The CPM folder: round trip, the model.json sidecar, descriptor checks and broken files."""

import dataclasses
import json

import numpy as np
import pytest

from drake_push.perception.checkpoint import (
    CheckpointError,
    load_cpm,
    save_cpm,
    sha256_file,
)
from drake_push.perception.models import (
    ContactLocationEstimator,
    ContactTypeEstimator,
    CpmModel,
    DescriptorMismatchError,
    DescriptorSpec,
    MinMaxScaler,
    predict_windows,
)
from drake_push.sensing.descriptor import DescriptorConfig

import torch  # noqa: E402  (conftest imports pydrake first)


def make_model(seed: int = 0, config: DescriptorConfig | None = None, kind: str = "lidar"):
    config = config or DescriptorConfig()
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    S = config.S
    return CpmModel(ContactLocationEstimator(S), ContactTypeEstimator(S),
                    MinMaxScaler.fit(rng.uniform(0.0, 0.31, (10, 20, S))),
                    MinMaxScaler.fit(rng.uniform(-0.3, 0.3, 10)),
                    DescriptorSpec.from_config(config, kind),
                    metadata={"data": {"file": "/data/contact.npz", "sha256": "ab" * 32},
                              "training": {"epochs": 3, "seed": seed},
                              "metrics": {"cle_rmse_m": 0.01, "cte_accuracy": float("nan")}})


@pytest.fixture
def saved(tmp_path):
    model = make_model()
    save_cpm(model, tmp_path / "cpm")
    return model, tmp_path / "cpm"


def test_round_trip_gives_identical_outputs(saved):
    model, folder = saved
    assert sorted(p.name for p in folder.iterdir()) == ["cle.pt", "cte.pt", "model.json"]
    loaded = load_cpm(folder, DescriptorConfig(), "lidar", 20)
    windows = np.random.default_rng(5).uniform(0.0, 0.31, (9, 20, 12))
    for a, b in zip(predict_windows(model, windows), predict_windows(loaded, windows)):
        assert np.array_equal(a, b)
    for net in ("cle", "cte"):
        sa, sb = getattr(model, net).state_dict(), getattr(loaded, net).state_dict()
        assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)
    assert loaded.input_scaler == model.input_scaler and loaded.l_scaler == model.l_scaler
    assert loaded.descriptor == model.descriptor
    assert loaded.metadata["training"] == {"epochs": 3, "seed": 0}
    assert not loaded.cle.training and not loaded.cte.training


def test_sidecar_records_everything(saved):
    model, folder = saved
    text = (folder / "model.json").read_text()
    sidecar = json.loads(text)  # strict JSON: NaN metrics are written as null
    assert "NaN" not in text and sidecar["metrics"]["cte_accuracy"] is None
    assert sidecar["format"] == "drake-push cpm v1"
    assert sidecar["class_names"] == ["none", "point", "line"]
    assert sidecar["descriptor"] == {"config": dataclasses.asdict(DescriptorConfig()), "S": 12,
                                     "window": 20, "kind": "lidar"}
    assert sidecar["scalers"]["input"] == model.input_scaler.to_dict()
    assert sidecar["scalers"]["l"] == model.l_scaler.to_dict()
    assert sidecar["architecture"]["hidden_size"] == 32
    assert sidecar["architecture"]["num_layers"] == 2
    for net in ("cle", "cte"):
        entry = sidecar["files"][net]
        assert entry["sha256"] == sha256_file(folder / entry["path"])
    assert sidecar["data"]["sha256"] == "ab" * 32
    assert not list(folder.glob(".*"))  # atomic writes leave no temporaries


def test_descriptor_mismatch_is_refused_naming_the_field(saved):
    _, folder = saved
    with pytest.raises(DescriptorMismatchError,
                       match=r"descriptor.g_y differs: 0.05 in the model, 0.1 in the system"):
        load_cpm(folder, dataclasses.replace(DescriptorConfig(), g_y=0.1))
    with pytest.raises(ValueError, match=r"descriptor.z_min differs: -0.4 in the model, "
                                         r"-0.3 in the system"):
        load_cpm(folder, dataclasses.replace(DescriptorConfig(), z_min=-0.3))
    with pytest.raises(ValueError, match="window differs: 20 in the model, 10 in the system"):
        load_cpm(folder, window=10)
    with pytest.raises(ValueError, match="descriptor kind differs: 'lidar' in the model, "
                                         "'rgbd' in the system"):
        load_cpm(folder, DescriptorConfig(), "rgbd")
    load_cpm(folder, DescriptorConfig())  # the kind is not checked unless given (paper: RGB-D
    # runs the LiDAR-trained CPM without retraining)


def _assert_one_clear_error(folder, match):
    with pytest.raises(CheckpointError, match=match) as info:
        load_cpm(folder)
    # no chained torch / json traceback behind it
    assert info.value.__cause__ is None
    assert info.value.__context__ is None or info.value.__suppress_context__
    return str(info.value)


def test_missing_files(tmp_path, saved):
    _, folder = saved
    _assert_one_clear_error(tmp_path / "nothing", "CPM model folder .*nothing' does not exist")
    (folder / "cte.pt").unlink()
    _assert_one_clear_error(folder, r"cpm/cte.pt is missing")
    (folder / "model.json").unlink()
    _assert_one_clear_error(folder, r"cpm/model.json is missing: .* not a CPM model folder")


def test_truncated_and_corrupt_files(saved):
    _, folder = saved
    json_text = (folder / "model.json").read_text()
    pt = (folder / "cle.pt").read_bytes()
    (folder / "cle.pt").write_bytes(pt[: len(pt) // 2])
    _assert_one_clear_error(folder, r"cpm/cle.pt is corrupt, truncated or from another model")
    # a corrupt file whose sha256 was (wrongly) recorded: torch.load fails, still one error
    (folder / "cle.pt").write_bytes(b"not a zip file at all")
    sidecar = json.loads(json_text)
    sidecar["files"]["cle"]["sha256"] = sha256_file(folder / "cle.pt")
    (folder / "model.json").write_text(json.dumps(sidecar))
    message = _assert_one_clear_error(folder, r"cpm/cle.pt cannot be read as a torch state_dict: "
                                              r"it is not a torch checkpoint")
    assert "Traceback" not in message and "\n" not in message
    (folder / "model.json").write_text(json_text[: len(json_text) // 2])
    _assert_one_clear_error(folder, r"cpm/model.json is corrupt or truncated: not valid JSON")
    del sidecar["scalers"]
    (folder / "model.json").write_text(json.dumps(sidecar))
    _assert_one_clear_error(folder, r"cpm/model.json: missing field 'scalers'")
    (folder / "model.json").write_text(json.dumps({"format": "something else"}))
    _assert_one_clear_error(folder, r"format is 'something else', expected 'drake-push cpm v1'")


class Payload:
    """Not a tensor: weights_only=True must refuse to unpickle it."""


def test_loading_is_weights_only_and_checks_the_architecture(saved):
    _, folder = saved
    sidecar = json.loads((folder / "model.json").read_text())
    torch.save({"lstm.weight_ih_l0": Payload()}, folder / "cle.pt")
    sidecar["files"]["cle"]["sha256"] = sha256_file(folder / "cle.pt")
    (folder / "model.json").write_text(json.dumps(sidecar))
    _assert_one_clear_error(folder, r"cle.pt cannot be read as a torch state_dict: it holds "
                                    r"objects other than tensors, .*weights_only=True")
    # a state_dict of other shapes: a clear error naming the file, not a size-mismatch dump
    torch.save(ContactLocationEstimator(12, hidden_size=16).state_dict(), folder / "cle.pt")
    sidecar["files"]["cle"]["sha256"] = sha256_file(folder / "cle.pt")
    (folder / "model.json").write_text(json.dumps(sidecar))
    _assert_one_clear_error(folder, r"cle.pt does not fit the architecture in model.json")


def test_a_non_default_descriptor_round_trips(tmp_path):
    config = DescriptorConfig(y_min=-0.25, y_max=0.25)  # S = 10
    model = make_model(1, config, "rgbd")
    save_cpm(model, tmp_path / "m")
    loaded = load_cpm(tmp_path / "m", config, "rgbd")
    assert loaded.descriptor.S == 10 and loaded.cle.lstm.input_size == 10
    with pytest.raises(ValueError, match="descriptor.S differs: 10 in the model, 12 in the system"
                                         "|descriptor.y_max differs"):
        load_cpm(tmp_path / "m", DescriptorConfig())
