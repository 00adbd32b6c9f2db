"""Fitting one network in a second process while this process fits another.

The CPM's CLE and CTE share nothing but their input windows, and a 2-layer LSTM of 32 units
gains little from a second torch thread. So on two cores they train side by side, one thread
each, instead of one after the other with two threads each
(`TrainingConfig.network_processes`; `benchmarks/bench_training.py` measures the gain):

    background = BackgroundFit(cte, nn.CrossEntropyLoss(), X, kind, X_val, kind_val, config,
                               "CTE")          # starts a spawned process fitting a copy of cte
    ...                                         # fit the CLE here meanwhile
    cte_history = background.result()          # waits; loads the fitted weights into cte

The child runs the same `fit_network` on the same tensors with `config.num_threads` threads and
`torch.use_deterministic_algorithms(True)`, so a network fitted there is bit-for-bit the one this
process would fit with that thread count (tests/test_training.py). Its progress bar is the
second line (tqdm position 1). The child is spawned, not forked: torch's thread pools do not
survive a fork.
"""

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np

# pydrake before torch in every process that uses both (the child unpickles models' classes)
import drake_push.perception.models  # noqa: F401
from drake_push.perception.fitting import NetworkHistory, TrainingConfig, enter_torch, exit_torch, fit_network

import torch  # noqa: E402  (after pydrake)


def _fit_in_child(net, loss_fn, arrays, config: TrainingConfig, name: str, val_loss_fn):
    """The child's work: fit `net` on the arrays (numpy: X_train, y_train, X_val, y_val) and
    return (its state as numpy arrays, its history)."""
    tensors = [torch.from_numpy(a) for a in arrays]
    saved = enter_torch(config)
    try:
        history = fit_network(net, loss_fn, *tensors, config, name, val_loss_fn=val_loss_fn,
                              bar_position=1)
    finally:
        exit_torch(saved)
    return {k: v.detach().cpu().numpy() for k, v in net.state_dict().items()}, history


class BackgroundFit:
    """`fit_network(net, loss_fn, X_train, y_train, X_val, y_val, config, name, val_loss_fn)`
    run in a spawned process; `result()` waits for it, loads the kept weights into `net` (in
    eval mode) and returns the NetworkHistory. An error in the child is raised by `result()`."""

    def __init__(self, net: torch.nn.Module, loss_fn, X_train: torch.Tensor,
                 y_train: torch.Tensor, X_val: torch.Tensor, y_val: torch.Tensor,
                 config: TrainingConfig, name: str, val_loss_fn=None):
        self.net = net
        arrays = [np.ascontiguousarray(t.numpy()) for t in (X_train, y_train, X_val, y_val)]
        self._pool = ProcessPoolExecutor(max_workers=1,
                                         mp_context=multiprocessing.get_context("spawn"))
        self._future = self._pool.submit(_fit_in_child, net, loss_fn, arrays, config, name,
                                         val_loss_fn)

    def result(self) -> NetworkHistory:
        try:
            state, history = self._future.result()
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)
        self.net.load_state_dict({k: torch.from_numpy(v) for k, v in state.items()})
        self.net.eval()
        return history

    def cancel(self) -> None:
        """Ends the child without waiting for its result (after an error in this process)."""
        for process in list(getattr(self._pool, "_processes", {}).values()):
            process.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)
