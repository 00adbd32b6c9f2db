"""benchmarks/bench_training_floor.py's count of an LSTM's matrix products, against the count
torch's FlopCounterMode makes of the same LSTM written step by step."""

import pytest

import pydrake  # noqa: F401  (before torch)
import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from script_helpers import load_script


@pytest.fixture(scope="module")
def bench():
    return load_script("benchmarks/bench_training_floor.py")


def _stepwise_lstm(lstm: nn.LSTM, x: torch.Tensor) -> torch.Tensor:
    """The last step's hidden state of `lstm` over the (B, T, I) batch `x`, computed one step
    at a time with torch's gate layout; the input projections over the whole window at once."""
    batch, steps, _ = x.shape
    hidden, inputs = lstm.hidden_size, x
    for layer in range(lstm.num_layers):
        w_ih, w_hh = getattr(lstm, f"weight_ih_l{layer}"), getattr(lstm, f"weight_hh_l{layer}")
        bias = getattr(lstm, f"bias_ih_l{layer}") + getattr(lstm, f"bias_hh_l{layer}")
        projected = inputs @ w_ih.t() + bias
        h, c, outputs = x.new_zeros(batch, hidden), x.new_zeros(batch, hidden), []
        for t in range(steps):
            i, f, g, o = (projected[:, t] + h @ w_hh.t()).chunk(4, 1)
            c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
            h = torch.sigmoid(o) * torch.tanh(c)
            outputs.append(h)
        inputs = torch.stack(outputs, 1)
    return h


@pytest.mark.parametrize("input_size, hidden, layers, window",
                         [(12, 32, 2, 20), (5, 8, 1, 7), (3, 4, 3, 2)])
def test_the_count_is_the_products_torch_runs(bench, input_size, hidden, layers, window):
    torch.manual_seed(0)
    lstm = nn.LSTM(input_size, hidden, num_layers=layers, batch_first=True)
    batch = 3
    x = torch.randn(batch, window, input_size)
    macs = bench.training_macs(input_size, hidden, layers, window)
    with FlopCounterMode(display=False) as training:
        _stepwise_lstm(lstm, x).sum().backward()
    with FlopCounterMode(display=False) as forward, torch.no_grad():
        _stepwise_lstm(lstm, x)
    # FlopCounterMode counts 2 FLOPs per multiply-add.
    assert training.get_total_flops() == 2 * batch * (macs["recurrent"] + macs["batched"])
    assert forward.get_total_flops() == 2 * batch * (macs["forward_recurrent"]
                                                     + macs["forward_batched"])


def test_the_cpm_network_count_by_hand(bench):
    # 12 inputs, 2 layers of 32, 20 steps: per step W_ih x and W_hh h in each layer forward,
    # 128 x (12 + 32) + 128 x (32 + 32) = 13,824; the recurrent ones 2 x 128 x 32 = 8,192.
    macs = bench.training_macs()
    assert macs["forward_recurrent"] + macs["forward_batched"] == 20 * 13_824
    assert macs["forward_recurrent"] == 20 * 8_192
    # Backward: W_hhᵀ dz at 19 steps per layer, dW_hh and dW_ih per step and layer, and the
    # second layer's input gradient: 19 x 8,192 + 20 x (2 x 4,096 + 1,536 + 2 x 4,096).
    assert macs["recurrent"] == 20 * 8_192 + 19 * 8_192
    assert macs["recurrent"] + macs["batched"] == (20 * 13_824 + 19 * 8_192
                                                   + 20 * (2 * 4_096 + 1_536 + 2 * 4_096))
