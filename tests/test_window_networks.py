"""The CPM's networks in numpy (`drake_push.perception.window_networks`): a hand-computed LSTM,
agreement with torch on the shipped models and on other sizes, and what cannot be fused."""

import copy
import math

import numpy as np
import pytest

from drake_push.perception.checkpoint import load_cpm
from drake_push.perception.models import (
    ContactLocationEstimator,
    ContactTypeEstimator,
    HeteroscedasticCLE,
    _network_outputs,
    scale_windows,
)
from drake_push.perception.window_networks import WindowNetworks, fused_layers
from drake_push.resources import data_dir

import torch  # noqa: E402  (conftest imports pydrake first)


def sigmoid(x):
    return 1.0 / (1.0 + math.exp(-x))


def test_a_one_unit_lstm_by_hand():
    """One layer, one hidden unit, input weights 0: every step sees the same gates, i = σ(b_i),
    f = σ(b_f), g = tanh(b_g), o = σ(b_o), so c_T = i g (1 + f + … + f^(T-1)) and the output
    is w · o tanh(c_T) + b."""
    torch.manual_seed(0)
    net = ContactLocationEstimator(input_size=2, hidden_size=1, num_layers=1)
    b_i, b_f, b_g, b_o, w, b = 0.3, 1.2, -0.7, 0.5, 1.5, -0.2
    with torch.no_grad():
        net.lstm.weight_ih_l0.zero_()
        net.lstm.weight_hh_l0.zero_()
        net.lstm.bias_ih_l0.copy_(torch.tensor([b_i, b_f, b_g, b_o]))
        net.lstm.bias_hh_l0.zero_()
        net.head.weight.fill_(w)
        net.head.bias.fill_(b)
    i, f, g, o = sigmoid(b_i), sigmoid(b_f), math.tanh(b_g), sigmoid(b_o)
    T = 5
    c = i * g * sum(f ** k for k in range(T))
    expected = w * o * math.tanh(c) + b
    out = WindowNetworks([net]).outputs(np.random.default_rng(0).uniform(0, 1, (T, 2)))
    assert out.shape == (1,) and out.dtype == np.float32
    assert out[0] == pytest.approx(expected, abs=1e-6)


@pytest.mark.parametrize("name", ["cpm", "cpm_dagger", "cpm_dagger_sigma"])
def test_the_shipped_models_agree_with_torch(name):
    """On 300 scaled windows in the training range ([0, 1]) the logits, the CLE's mean and (for
    the heteroscedastic model) its variance lie as close to the torch networks run in float64
    as torch's own float32 pass does (logits within 3e-5, the CLE within 2e-6), and within 5e-5
    of that float32 pass; beyond the range (descriptors of 0-0.4 m) within 5e-4. The same
    argmax: the same contact types."""
    model = load_cpm(data_dir("models") / name)
    T, S = model.descriptor.window, model.descriptor.S
    rng = np.random.default_rng(1)
    nets = [copy.deepcopy(net).double() for net in (model.cte, *model.cles)]
    networks = WindowNetworks.of_model(model)
    inside = rng.uniform(0.0, 1.0, (300, T, S)).astype(np.float32)
    beyond = scale_windows(rng.uniform(0.0, 0.4, (300, T, S)), model.input_scaler)
    for scaled, tolerance in ((inside, 5e-5), (beyond, 5e-4)):
        float32 = _network_outputs(model, scaled, 4096)
        got = networks.network_outputs(scaled)
        assert (got[2] is None) == (float32[2] is None) == (name != "cpm_dagger_sigma")
        for ours, theirs in zip(got, float32):
            if theirs is not None:
                assert ours.shape == theirs.shape and ours.dtype == np.float32
                np.testing.assert_allclose(ours, theirs, rtol=tolerance, atol=tolerance)
        assert np.array_equal(np.argmax(got[0], axis=1), np.argmax(float32[0], axis=1))
    with torch.no_grad():
        float64 = [net(torch.from_numpy(inside.astype(np.float64))).numpy() for net in nets]
    got = networks.network_outputs(inside)
    np.testing.assert_allclose(got[0], float64[0], rtol=0, atol=3e-5)
    np.testing.assert_allclose(got[1][0], float64[1][:, 0], rtol=0, atol=2e-6)
    if got[2] is not None:
        np.testing.assert_allclose(got[2][0], np.exp(float64[1][:, 1]), rtol=1e-5)


@pytest.mark.parametrize("layers", [1, 3])
def test_other_sizes_and_an_ensemble_agree_with_torch(layers):
    """Networks of different hidden sizes side by side, three CLEs with variance heads, one and
    three layers: each net's outputs in turn, as torch gives them."""
    torch.manual_seed(layers)
    nets = [ContactTypeEstimator(12, 16, layers), HeteroscedasticCLE(12, 24, layers),
            HeteroscedasticCLE(12, 24, layers), HeteroscedasticCLE(12, 24, layers)]
    windows = np.random.default_rng(2).uniform(0, 1, (30, 20, 12)).astype(np.float32)
    with torch.no_grad():
        expected = np.concatenate([n(torch.from_numpy(windows)).numpy() for n in nets], axis=1)
    fused = WindowNetworks(nets)
    got = np.stack([fused.outputs(window) for window in windows])
    assert got.shape == (30, 3 + 3 * 2)
    np.testing.assert_allclose(got, expected, rtol=0, atol=2e-6)


def test_fused_layers_are_block_diagonal():
    torch.manual_seed(0)
    cte, cle = ContactTypeEstimator(12, 8, 2), ContactLocationEstimator(12, 4, 2)
    layers, W_head, _ = fused_layers([cte, cle])
    W_ih, W_hh, b = layers[1]
    assert W_ih.shape == W_hh.shape == (4 * 12, 12) and b.shape == (48,)
    # the cell gate (rows 24..35) of the CLE's units (the last 4) reads only the CLE's hidden units
    assert not W_hh[24 + 8:36, :8].any() and W_hh[24 + 8:36, 8:].any()
    assert W_head.shape == (4, 12) and not W_head[:3, 8:].any() and not W_head[3, :8].any()


def test_networks_of_other_layer_counts_stay_on_torch():
    with pytest.raises(ValueError, match=r"one input size and layer count.*\(12, 1\), \(12, 2\)"):
        fused_layers([ContactTypeEstimator(12, 8, 2), ContactLocationEstimator(12, 8, 1)])

    class Model:  # what of_model reads of a CpmModel
        cte = ContactTypeEstimator(12, 8, 2)
        cles = (ContactLocationEstimator(12, 8, 1),)

    assert WindowNetworks.of_model(Model()) is None
