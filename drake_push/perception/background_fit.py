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
import traceback

import numpy as np

# pydrake before torch in every process that uses both (the child unpickles models' classes)
import drake_push.perception.models  # noqa: F401
from drake_push.perception.fitting import NetworkHistory, TrainingConfig, enter_torch, exit_torch, fit_network

import torch  # noqa: E402  (after pydrake)


def _fit_in_child(send, net, loss_fn, arrays, config: TrainingConfig, name: str, val_loss_fn):
    """The child's work: fit `net` on the arrays (numpy: X_train, y_train, X_val, y_val) and
    send ("ok", (its state as numpy arrays, its history)) or ("error", the exception)."""
    try:
        tensors = [torch.from_numpy(a) for a in arrays]
        saved = enter_torch(config)
        try:
            history = fit_network(net, loss_fn, *tensors, config, name,
                                  val_loss_fn=val_loss_fn, bar_position=1)
        finally:
            exit_torch(saved)
        state = {k: v.detach().cpu().numpy() for k, v in net.state_dict().items()}
        send.send(("ok", (state, history)))
    except BaseException as error:  # everything goes back to the parent, which raises it
        try:
            send.send(("error", error))
        except Exception:  # an exception that does not pickle: its text
            send.send(("error", RuntimeError(traceback.format_exc())))
    finally:
        send.close()


class BackgroundFit:
    """`fit_network(net, loss_fn, X_train, y_train, X_val, y_val, config, name, val_loss_fn)`
    run in a spawned process; `result()` waits for it, loads the kept weights into `net` (in
    eval mode) and returns the NetworkHistory. An exception in the child is raised again by
    `result()`; a child that dies without a word is a RuntimeError naming the network."""

    def __init__(self, net: torch.nn.Module, loss_fn, X_train: torch.Tensor,
                 y_train: torch.Tensor, X_val: torch.Tensor, y_val: torch.Tensor,
                 config: TrainingConfig, name: str, val_loss_fn=None):
        self.net, self.name = net, name
        arrays = [np.ascontiguousarray(t.numpy()) for t in (X_train, y_train, X_val, y_val)]
        context = multiprocessing.get_context("spawn")
        self._receive, send = context.Pipe(duplex=False)
        self._process = context.Process(
            target=_fit_in_child, args=(send, net, loss_fn, arrays, config, name, val_loss_fn),
            name=f"fit {name}", daemon=True)  # daemon: it ends with this process
        self._process.start()
        send.close()

    def result(self) -> NetworkHistory:
        try:
            kind, payload = self._receive.recv()
        except EOFError:
            self._process.join()
            raise RuntimeError(f"training {self.name}: its process ended without a result "
                               f"(exit code {self._process.exitcode})") from None
        finally:
            self._receive.close()
        self._process.join()
        if kind == "error":
            raise payload
        state, history = payload
        self.net.load_state_dict({k: torch.from_numpy(v) for k, v in state.items()})
        self.net.eval()
        return history

    def cancel(self) -> None:
        """Ends the child without waiting for its result (after an error in this process)."""
        if self._process.is_alive():
            self._process.terminate()
        self._process.join()
        self._receive.close()
