"""Fitting one network in a second process while this process fits another.

The CPM's CLE and CTE share nothing but their input windows, so on two cores they can train
side by side, one thread each, instead of one after the other with two threads each
(`TrainingConfig.network_processes`). `benchmarks/bench_training.py` measured 0.72 times the
time on an idle machine, and on a busy one a 2-thread torch process slows down several-fold
while two 1-thread processes do not (models/README.md, "Training cost"):

    background = BackgroundFit(cte, nn.CrossEntropyLoss(), X, kind, X_val, kind_val, config,
                               "CTE")          # a child Python process fits a copy of cte
    ...                                         # fit the CLE here meanwhile
    cte_history = background.result()          # waits; loads the fitted weights into cte

The child runs the same `fit_network` on the same tensors with `config.num_threads` threads and
`torch.use_deterministic_algorithms(True)`, so a network fitted there is bit-for-bit the one this
process would fit with that thread count (tests/test_training.py). Its progress bar is the
second line (tqdm position 1). The child is a fresh interpreter
(`python -m drake_push.perception.background_fit IN OUT`), not a fork (torch's thread pools do
not survive one) nor multiprocessing's spawn, which would run again the top level of a user's
script that has no `if __name__ == "__main__"` guard. The job and its result go through two
pickle files in a temporary folder.
"""

import os
import pickle
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np

# pydrake before torch in every process that uses both (the child unpickles models' classes)
import drake_push.perception.models  # noqa: F401
from drake_push.perception.fitting import NetworkHistory, TrainingConfig, enter_torch, exit_torch, fit_network

import torch  # noqa: E402  (after pydrake)


def fit_job(job_path: str, result_path: str) -> None:
    """The child's work: fit the network of the pickled job (net, loss_fn, numpy arrays
    X_train, y_train, X_val, y_val, config, name, val_loss_fn) and pickle ("ok", (its state as
    numpy arrays, its history)) or ("error", the exception) to `result_path`."""
    try:
        with open(job_path, "rb") as f:
            net, loss_fn, arrays, config, name, val_loss_fn = pickle.load(f)
        tensors = [torch.from_numpy(a) for a in arrays]
        saved = enter_torch(config)
        try:
            history = fit_network(net, loss_fn, *tensors, config, name,
                                  val_loss_fn=val_loss_fn, bar_position=1)
        finally:
            exit_torch(saved)
        state = {k: v.detach().cpu().numpy() for k, v in net.state_dict().items()}
        result = ("ok", (state, history))
    except BaseException as error:  # everything goes back to the parent, which raises it
        result = ("error", error)
    with open(result_path, "wb") as f:
        try:
            pickle.dump(result, f)
        except Exception:  # an exception that does not pickle: its text
            f.seek(0)
            f.truncate()
            pickle.dump(("error", RuntimeError(traceback.format_exc())), f)


class BackgroundFit:
    """`fit_network(net, loss_fn, X_train, y_train, X_val, y_val, config, name, val_loss_fn)`
    run in a child interpreter; `result()` waits for it, loads the kept weights into `net` (in
    eval mode) and returns the NetworkHistory. An exception in the child is raised again by
    `result()`; a child that dies without a result is a RuntimeError naming the network."""

    def __init__(self, net: torch.nn.Module, loss_fn, X_train: torch.Tensor,
                 y_train: torch.Tensor, X_val: torch.Tensor, y_val: torch.Tensor,
                 config: TrainingConfig, name: str, val_loss_fn=None):
        self.net, self.name = net, name
        self._folder = tempfile.TemporaryDirectory(prefix="drake_push_fit_")
        job, self._result_path = (str(Path(self._folder.name) / n) for n in ("job", "result"))
        arrays = [np.ascontiguousarray(t.numpy()) for t in (X_train, y_train, X_val, y_val)]
        with open(job, "wb") as f:
            pickle.dump((net, loss_fn, arrays, config, name, val_loss_fn), f,
                        protocol=pickle.HIGHEST_PROTOCOL)
        package_root = str(Path(__file__).resolve().parents[2])  # this very drake_push
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(
            [package_root, *filter(None, [os.environ.get("PYTHONPATH")])])}
        self._process = subprocess.Popen(
            [sys.executable, "-m", "drake_push.perception.background_fit", job,
             self._result_path], env=env, stdin=subprocess.DEVNULL)

    def result(self) -> NetworkHistory:
        try:
            code = self._process.wait()
            try:
                with open(self._result_path, "rb") as f:
                    kind, payload = pickle.load(f)
            except (OSError, EOFError, pickle.UnpicklingError):
                raise RuntimeError(f"training {self.name}: its process ended without a result "
                                   f"(exit code {code})") from None
        finally:
            self._folder.cleanup()
        if kind == "error":
            raise payload
        state, history = payload
        self.net.load_state_dict({k: torch.from_numpy(v) for k, v in state.items()})
        self.net.eval()
        return history

    def cancel(self) -> None:
        """Ends the child without waiting for its result (after an error in this process)."""
        if self._process.poll() is None:
            self._process.terminate()
        self._process.wait()
        self._folder.cleanup()


if __name__ == "__main__":
    fit_job(sys.argv[1], sys.argv[2])
