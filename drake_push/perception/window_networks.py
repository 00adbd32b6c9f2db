"""The CPM's networks on one window at a time, in numpy: what the Drake System runs at every
update.

`ContactPerceptionModule` asks its networks for one (T, S) window every 0.1 s. Through torch
that is one `nn.LSTM` call per network (the CTE and every CLE), each paying torch's per-call
overhead, which inside a simulation (cold caches between updates) is several times what a loop
of calls shows: about 1.1-1.5 ms per update of the LiDAR loop, a fifth of its time
(benchmarks/bench_cpm_step.py). `WindowNetworks` computes the same networks in numpy:

- the networks side by side (`fused_layers`): one LSTM whose hidden state is the
  concatenation of theirs, its weights block-diagonal, so one matrix product per step serves
  them all;
- the layers side by side (a wavefront): at step k layer j takes its time k - j, so every
  layer advances in the same matrix product, T + L - 1 products for L layers instead of L · T.

It computes in float32, as torch does, with the sums in another order. On the shipped models,
for windows in the training range, it lies as far from the networks run in float64 as torch's
own float32 pass does (1.6e-6 to 1.7e-5 on a logit, within 2e-6 on the CLE's output) and within
5e-5 of that pass; beyond the range up to 1.7e-4 on a logit, where torch's pass is 6e-5 off
(tests/test_window_networks.py). Training, the validation metrics and offline prediction on
batches (`predict_with_uncertainty` without `networks`) stay on torch.

Gate layout (torch's): rows [i, f, g, o] of H each, c' = f c + i g, h' = o tanh(c'), with i, f, o
the sigmoids and g the tanh of W_ih x + b_ih + W_hh h + b_hh.
"""

import numpy as np

GATES = 4
"""torch's LSTM gates per hidden unit: input, forget, cell (g), output."""


def _array(tensor) -> np.ndarray:
    return tensor.detach().cpu().numpy().astype(np.float64)


def fused_layers(nets) -> tuple[list, np.ndarray, np.ndarray]:
    """([(W_ih, W_hh, b) per layer], W_head, b_head) of one LSTM + Linear that computes every
    network of `nets` (`LstmHead`s with one input size and one layer count) at once: hidden
    size the sum of theirs, weights block-diagonal (torch's gate layout, b = b_ih + b_hh), the
    head's outputs those of the nets in turn. float64 arrays; ValueError if the nets differ in
    input size or layer count."""
    nets = list(nets)
    sizes = {(n.lstm.input_size, n.lstm.num_layers) for n in nets}
    if len(sizes) != 1:
        raise ValueError(f"the networks must share one input size and layer count to run "
                         f"side by side, got (input size, layers) {sorted(sizes)}")
    (inputs, layers), = sizes
    hidden = [n.lstm.hidden_size for n in nets]
    H, start = sum(hidden), np.cumsum([0, *hidden])
    fused = []
    for k in range(layers):
        W_ih = np.zeros((GATES * H, inputs if k == 0 else H))
        W_hh = np.zeros((GATES * H, H))
        b = np.zeros(GATES * H)
        for net, h, s in zip(nets, hidden, start):
            lstm = net.lstm
            w_ih = _array(getattr(lstm, f"weight_ih_l{k}"))
            w_hh = _array(getattr(lstm, f"weight_hh_l{k}"))
            bias = _array(getattr(lstm, f"bias_ih_l{k}")) + _array(getattr(lstm, f"bias_hh_l{k}"))
            for gate in range(GATES):
                rows, own = slice(gate * H + s, gate * H + s + h), slice(gate * h, (gate + 1) * h)
                if k == 0:
                    W_ih[rows] = w_ih[own]
                else:
                    W_ih[rows, s:s + h] = w_ih[own]
                W_hh[rows, s:s + h] = w_hh[own]
                b[rows] = bias[own]
        fused.append((W_ih, W_hh, b))
    outputs = [n.head.out_features for n in nets]
    W_head, b_head = np.zeros((sum(outputs), H)), np.zeros(sum(outputs))
    row = 0
    for net, h, s, m in zip(nets, hidden, start, outputs):
        W_head[row:row + m, s:s + h] = _array(net.head.weight)
        b_head[row:row + m] = _array(net.head.bias)
        row += m
    return fused, W_head, b_head


class WindowNetworks:
    """The networks `nets` (see `fused_layers`) on one scaled window at a time.

    `outputs(window)`: (T, S) scaled descriptors, oldest first -> (sum of the nets' output
    sizes,) float32, each net's head output in turn (`net(window[None])[0]`).
    `network_outputs(scaled)` gives a CPM's (`cte`, then its `cles`) in the format of
    `drake_push.perception.models._network_outputs`.
    """

    @classmethod
    def of_model(cls, model) -> "WindowNetworks | None":
        """The `WindowNetworks` of a CpmModel's CTE and CLEs, or None where they cannot run
        side by side (another layer count), so that the caller keeps torch."""
        try:
            return cls([model.cte, *model.cles])
        except ValueError:
            return None

    def __init__(self, nets):
        nets = list(nets)
        layers, W_head, b_head = fused_layers(nets)
        self.output_sizes = [n.head.out_features for n in nets]
        self.H = H = layers[0][1].shape[1]
        self.L = L = len(layers)
        # The state is [h_0 ... h_{L-1}]; the gate columns are grouped by gate, then layer:
        # [i_0 .. i_{L-1}, f_0 .., o_0 .., g_0 ..], so the sigmoids and the tanh each act on one
        # contiguous run, and i, f, o line up with c and h.
        order = (0, 1, 3, 2)  # torch's i, f, g, o rows -> i, f, o, g columns
        W = np.zeros((L * H, GATES * L * H))
        bias = np.zeros(GATES * L * H)
        for j, (W_ih, W_hh, b) in enumerate(layers):
            for column_block, gate in enumerate(order):
                cols = slice((column_block * L + j) * H, (column_block * L + j + 1) * H)
                rows = slice(gate * H, (gate + 1) * H)
                W[j * H:(j + 1) * H, cols] = W_hh[rows].T
                if j > 0:
                    W[(j - 1) * H:j * H, cols] = W_ih[rows].T
                bias[cols] = b[rows]
        # the first layer's input weights, onto its own gate columns (self._first)
        self._first = np.concatenate([np.arange(block * L * H, (block * L + 1) * H)
                                      for block in range(GATES)])
        W_in = np.concatenate([layers[0][0][gate * H:(gate + 1) * H].T for gate in order],
                              axis=1)
        self._W = W.astype(np.float32)
        self._W_in = W_in.astype(np.float32)
        self._bias = bias.astype(np.float32)
        self._W_head = W_head.T.astype(np.float32).copy()
        self._b_head = b_head.astype(np.float32)

    def outputs(self, window: np.ndarray) -> np.ndarray:
        H, L = self.H, self.L
        window = np.asarray(window, dtype=np.float32)
        T = len(window)
        sig = 3 * L * H  # the sigmoid gates' columns, then the tanh gate's
        # added[k]: the first layer's input term at time k (none after the window) + the biases
        added = np.tile(self._bias, (T + L - 1, 1))
        added[:T, self._first] += window @ self._W_in
        h = np.zeros(L * H, dtype=np.float32)
        c = np.zeros(L * H, dtype=np.float32)
        with np.errstate(over="ignore"):  # exp(-z) = inf is a sigmoid of 0, as it should be
            for k in range(T + L - 1):  # layer j takes its time k - j
                z = h @ self._W
                z += added[k]
                s = z[:sig]
                np.negative(s, out=s)
                np.exp(s, out=s)
                s += 1.0
                np.reciprocal(s, out=s)
                g = np.tanh(z[sig:])
                c *= s[L * H:2 * L * H]
                g *= s[:L * H]
                c += g
                h = np.tanh(c)
                h *= s[2 * L * H:sig]
                if k < L - 1:  # the layers that have not started yet keep a zero state
                    c[(k + 1) * H:] = 0.0
                    h[(k + 1) * H:] = 0.0
        out = h[(L - 1) * H:] @ self._W_head
        out += self._b_head
        return out

    def network_outputs(self, scaled: np.ndarray):
        """CTE logits (N, 3), the CLEs' scaled means (K, N) and variances (K, N; None without
        a variance head) of scaled windows (N, T, S), for the nets (cte, *cles) of a CPM; one
        window at a time."""
        rows = np.stack([self.outputs(window) for window in scaled]) if len(scaled) else \
            np.zeros((0, sum(self.output_sizes)), np.float32)
        classes, per_cle = self.output_sizes[0], self.output_sizes[1]
        logits = rows[:, :classes]
        cles = [rows[:, classes + i * per_cle:classes + (i + 1) * per_cle]
                for i in range(len(self.output_sizes) - 1)]
        means = np.stack([out[:, 0] for out in cles])
        variances = None
        if per_cle > 1:
            with np.errstate(over="ignore"):  # an overflow is an inf σ, reported as such
                variances = np.exp(np.stack([out[:, 1] for out in cles]))
        return logits, means, variances
