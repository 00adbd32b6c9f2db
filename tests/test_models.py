"""CPM networks, the min-max scaler and the prediction math, without training."""

import dataclasses
import json

import numpy as np
import pytest

from drake_push.perception.models import (
    CLASS_NAMES,
    ContactLocationEstimator,
    ContactTypeEstimator,
    CpmModel,
    DescriptorSpec,
    MinMaxScaler,
    contact_from_outputs,
    descriptor_mismatch,
    predict_windows,
    scale_windows,
)
from drake_push.sensing.descriptor import DescriptorConfig
from drake_push.sensing.tactile import ContactType

import torch  # noqa: E402  (conftest imports pydrake first)


def test_networks_have_the_papers_shapes():
    torch.manual_seed(0)
    cle, cte = ContactLocationEstimator(12), ContactTypeEstimator(12)
    x = torch.randn(5, 20, 12)
    assert cle(x).shape == (5, 1)
    assert cte(x).shape == (5, 3)
    for net in (cle, cte):
        assert isinstance(net.lstm, torch.nn.LSTM)
        assert (net.lstm.input_size, net.lstm.hidden_size, net.lstm.num_layers) == (12, 32, 2)
        assert net.lstm.batch_first
    assert cle.head.out_features == 1 and cte.head.out_features == 3
    assert CLASS_NAMES == ("none", "point", "line")
    assert [CLASS_NAMES.index(t.name.lower()) for t in ContactType] == [0, 1, 2]
    # the readout is the last step: changing only the first step changes the output, and the
    # output equals the Linear head on the LSTM's last hidden output
    y = x.clone()
    y[:, 0] += 1.0
    with torch.no_grad():
        assert not torch.allclose(cte(x), cte(y))
        out, _ = cte.lstm(x)
        assert torch.equal(cte.head(out[:, -1]), cte(x))
    with pytest.raises(ValueError, match="input_size must be a positive integer, got 0"):
        ContactLocationEstimator(0)


def test_scaler_round_trip_per_feature():
    rng = np.random.default_rng(3)
    X = rng.uniform(0.0, 0.31, (40, 20, 12))
    X[..., 5] = 0.31  # a constant column
    scaler = MinMaxScaler.fit(X)
    assert scaler.num_features == 12
    flat = X.reshape(-1, 12)
    assert np.array_equal(scaler.data_min, flat.min(axis=0))
    assert np.array_equal(scaler.data_max, flat.max(axis=0))
    Y = scaler.transform(X)
    assert Y.shape == X.shape
    assert np.allclose(Y.reshape(-1, 12)[:, [0, 1, 11]].min(axis=0), 0.0)
    assert np.allclose(Y.reshape(-1, 12)[:, [0, 1, 11]].max(axis=0), 1.0)
    assert np.all(Y[..., 5] == 0.0)
    assert np.allclose(scaler.inverse_transform(Y), X, atol=1e-15)
    # JSON round trip is exact
    again = MinMaxScaler.from_dict(json.loads(json.dumps(scaler.to_dict())))
    assert again == scaler
    assert np.array_equal(again.transform(X), Y)


def test_scaler_for_l_is_one_feature():
    l = np.array([-0.2, 0.0, 0.1, 0.25])
    scaler = MinMaxScaler.fit(l)
    assert scaler.num_features == 1
    assert np.allclose(scaler.transform(l), [0.0, 0.2 / 0.45, 0.3 / 0.45, 1.0])
    assert np.allclose(scaler.inverse_transform(scaler.transform(l)), l)
    assert scaler.inverse_transform(0.5) == pytest.approx(0.025)
    assert scaler.transform(0.7) > 1.0  # outside the fitted range: no clipping


def test_scaler_errors():
    with pytest.raises(ValueError, match="no data"):
        MinMaxScaler.fit(np.zeros((0, 12)))
    with pytest.raises(ValueError, match="NaN or inf"):
        MinMaxScaler.fit([0.0, np.nan])
    with pytest.raises(ValueError, match="feature 1 has data_max 0.0 < data_min 1.0"):
        MinMaxScaler([0.0, 1.0], [1.0, 0.0])
    with pytest.raises(ValueError, match="expected data with 12 features"):
        MinMaxScaler.fit(np.zeros((3, 12))).transform(np.zeros((3, 11)))
    with pytest.raises(ValueError, match="keys data_min and data_max"):
        MinMaxScaler.from_dict({"min": [0.0]})


def test_contact_from_outputs_argmax_unscale_and_zero_for_none():
    l_scaler = MinMaxScaler([-0.3], [0.3])
    logits = np.array([[5.0, 1.0, 0.0], [0.0, 2.0, 1.0], [0.0, 1.0, 3.0]])
    contact, probabilities = contact_from_outputs(logits, [0.9, 0.75, 0.25], l_scaler)
    assert contact[:, 0].tolist() == [0.0, 1.0, 2.0]
    assert contact[0, 1] == 0.0  # none -> l = 0 exactly, whatever the CLE says
    assert contact[1:, 1] == pytest.approx([0.15, -0.15])
    assert np.allclose(probabilities.sum(axis=1), 1.0)
    e = np.exp(logits[1] - logits[1].max())
    assert probabilities[1] == pytest.approx(e / e.sum())


def _model(seed=0, S=12):
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    X = rng.uniform(0.0, 0.31, (10, 20, S))
    return CpmModel(ContactLocationEstimator(S), ContactTypeEstimator(S), MinMaxScaler.fit(X),
                    MinMaxScaler.fit(rng.uniform(-0.3, 0.3, 10)),
                    DescriptorSpec.from_config(DescriptorConfig()))


def test_predict_windows_matches_the_networks():
    model = _model()
    windows = np.random.default_rng(1).uniform(0.0, 0.31, (7, 20, 12))
    contact, probabilities, l_raw = predict_windows(model, windows)
    scaled = (windows.astype(np.float32) - model.input_scaler.data_min) / model.input_scaler.scale
    with torch.no_grad():
        x = torch.from_numpy(scaled.astype(np.float32))
        logits = model.cte(x).numpy()
        l_scaled = model.cle(x)[:, 0].numpy().astype(np.float64)
    assert np.array_equal(scale_windows(windows, model.input_scaler), scaled.astype(np.float32))
    assert np.array_equal(contact[:, 0], np.argmax(logits, axis=1))
    assert np.array_equal(l_raw, model.l_scaler.inverse_transform(l_scaled))
    assert np.array_equal(contact[:, 1], np.where(contact[:, 0] == 0, 0.0, l_raw))
    assert probabilities == pytest.approx(torch.softmax(torch.from_numpy(logits).double(),
                                                        1).numpy())
    one, p_one, l_one = predict_windows(model, windows[3])
    assert one.shape == (2,) and p_one.shape == (3,)
    # a batch of one takes other BLAS paths than a batch of 7: equal to float32 rounding
    assert one == pytest.approx(contact[3], abs=1e-6) and l_one == pytest.approx(l_raw[3], abs=1e-6)
    with pytest.raises(ValueError, match=r"windows must have shape \(N, T, 12\)"):
        predict_windows(model, windows[..., :11])


def test_descriptor_mismatch_names_the_field_and_both_values():
    spec = DescriptorSpec.from_config(DescriptorConfig(), "lidar")
    assert spec.S == 12 and spec.window == 20
    assert descriptor_mismatch(spec, DescriptorConfig(), "lidar", 20) is None
    assert descriptor_mismatch(spec) is None
    message = descriptor_mismatch(spec, dataclasses.replace(DescriptorConfig(), g_x=0.03))
    assert message == "descriptor.g_x differs: 0.02 in the model, 0.03 in the system"
    assert "descriptor.y_max differs: 0.3 in the model, 0.4 in the system" == descriptor_mismatch(
        spec, dataclasses.replace(DescriptorConfig(), y_max=0.4))
    assert descriptor_mismatch(spec, window=10) == \
        "window differs: 20 in the model, 10 in the system"
    assert "descriptor kind differs: 'lidar' in the model, 'rgbd'" in descriptor_mismatch(
        spec, kind="rgbd")
    with pytest.raises(ValueError, match="kind must be one of"):
        DescriptorSpec.from_config(DescriptorConfig(), "sonar")
