"""CPM training on small synthetic, learnable windows: convergence, determinism, selection of
the best epoch, metrics, the training curves and the `train` command."""

import json

import numpy as np
import pytest
import torch  # noqa: E402  (conftest imports pydrake first)

from drake_push.cli import main
from drake_push.cli.train import DEFAULTS
from drake_push.cli.train import register as register_train_command
from drake_push.experiments.dataset import build_dataset
from drake_push.experiments.executors import error_result
from drake_push.experiments.spec import TrialSpec
from drake_push.experiments.store import TrialStore
from drake_push.experiments.summary import TrialResult
from drake_push.perception.background_fit import BackgroundFit
from drake_push.perception.models import ContactTypeEstimator, scale_windows
from drake_push.perception.cpm_metrics import (
    cle_errors_by_flicker,
    cle_errors_by_group,
    contact_metrics,
    label_flicker_mask,
)
from drake_push.perception.fitting import bfloat16_supported
from drake_push.perception.training import TrainingConfig, train_cpm, train_from_dataset
from drake_push.sensing.descriptor import DescriptorConfig


def synthetic_windows(n: int, seed: int, S: int = 12, T: int = 20):
    """Windows whose contact is readable from the descriptor: no contact = every column empty
    (≈ 0.31 m); a point = one near column, a line = 3–5 adjacent near columns; l = the mean y
    of the near columns' centres (a linear function of where the values are smallest)."""
    rng = np.random.default_rng(seed)
    cfg = DescriptorConfig()
    centres = cfg.column_centers_y()
    kind = rng.integers(0, 3, n)
    X = cfg.empty_descriptor()[0] + rng.normal(0.0, 0.002, (n, T, S))
    l = np.zeros(n)
    for i in np.flatnonzero(kind):
        width = 1 if kind[i] == 1 else int(rng.integers(3, 6))
        start = int(rng.integers(0, S - width + 1))
        X[i, :, start:start + width] = rng.uniform(0.0, 0.02) + rng.normal(0, 0.002, (T, width))
        l[i] = centres[start:start + width].mean()
    return X.astype(np.float32), l.astype(np.float32), kind


@pytest.fixture(scope="module")
def data():
    return synthetic_windows(400, seed=0) + synthetic_windows(200, seed=1)


def _config(**kwargs):
    return TrainingConfig(**{"epochs": 20, "batch_size": 16, "progress": False,
                             "epoch_subsample": 1, **kwargs})


class _RecordingNet(torch.nn.Module):
    """Predicts a learnable constant and records the first feature of every window it sees."""

    def __init__(self):
        super().__init__()
        self.bias = torch.nn.Parameter(torch.zeros(1))
        self.seen = []

    def forward(self, x):
        if self.training:
            self.seen.append(x[:, 0, 0].detach().numpy().astype(int).copy())
        return self.bias.expand(len(x), 1)


def test_epoch_subsample_rotates_through_every_window():
    from drake_push.perception.training import fit_network

    n, k = 10, 3
    X = torch.arange(n, dtype=torch.float32)[:, None, None].expand(n, 2, 1).contiguous()
    y = torch.zeros(n, 1)
    net = _RecordingNet()
    config = _config(epochs=k, epoch_subsample=k, batch_size=n)
    fit_network(net, torch.nn.MSELoss(), X, y, X, y, config, "test")
    assert [sorted(seen.tolist()) for seen in net.seen] == [[0, 3, 6, 9], [1, 4, 7], [2, 5, 8]]


def test_cosine_schedule_runs_from_lr_to_its_final_fraction(monkeypatch):
    from drake_push.perception.fitting import fit_network, learning_rate

    config = _config(epochs=5, lr=1e-3, lr_schedule="cosine", lr_final_fraction=0.01)
    # by hand: lr·(f + (1 − f)(1 + cos(π e / 4)) / 2)
    expected = [1e-3, 1e-3 * (0.01 + 0.99 * (1 + 0.5 ** 0.5) / 2), 1e-3 * (0.01 + 0.99 / 2),
                1e-3 * (0.01 + 0.99 * (1 - 0.5 ** 0.5) / 2), 1e-5]
    assert [learning_rate(config, e) for e in range(5)] == pytest.approx(expected, rel=1e-12)
    assert [learning_rate(_config(epochs=5, lr=2e-3), e) for e in range(5)] == [2e-3] * 5
    # the optimizer steps at the epoch's rate: one batch per epoch, lr read at each step
    seen = []

    class Recording(torch.optim.Adam):
        def step(self, closure=None):
            seen.append(self.param_groups[0]["lr"])
            return super().step(closure)

    X, y = torch.zeros(4, 2, 1), torch.zeros(4, 1)
    monkeypatch.setattr(torch.optim, "Adam", Recording)
    fit_network(_RecordingNet(), torch.nn.MSELoss(), X, y, X, y,
                _config(epochs=5, lr=1e-3, lr_schedule="cosine", batch_size=4), "test")
    assert seen == pytest.approx(expected, rel=1e-12)


def test_training_converges_on_a_learnable_dataset(data):
    result = train_cpm(*data, _config())
    m = result.metrics
    spread = float(np.std(data[4][data[5] > 0]))  # RMSE of always predicting the mean l
    assert spread > 0.1
    assert m["cle_rmse_m"] < 0.03, m
    assert m["cte_accuracy"] > 0.95 and m["presence_accuracy"] > 0.95, m
    assert m["windows"] == 200 and m["contact_windows"] == int(np.sum(data[5] > 0))
    assert np.sum(m["confusion"]) == 200
    assert result.model.metadata["training"]["torch_version"] == torch.__version__
    assert result.model.metadata["data"]["counts"]["train"]["windows"] == 400


def test_training_is_bit_for_bit_deterministic_and_restores_torch(data):
    threads, deterministic = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    fill = torch.utils.deterministic.fill_uninitialized_memory
    runs = [train_cpm(*data, _config(epochs=3, seed=seed)) for seed in (7, 7, 8)]
    assert torch.get_num_threads() == threads
    assert torch.are_deterministic_algorithms_enabled() == deterministic
    assert torch.utils.deterministic.fill_uninitialized_memory == fill
    a, b, c = (r.model for r in runs)
    for net in ("cle", "cte"):
        sa, sb, sc = (getattr(m, net).state_dict() for m in (a, b, c))
        assert all(torch.equal(sa[k], sb[k]) for k in sa)
        assert not all(torch.equal(sa[k], sc[k]) for k in sa)
    assert runs[0].cle_history.val_loss == runs[1].cle_history.val_loss
    assert runs[0].cte_history.train_loss == runs[1].cte_history.train_loss
    assert runs[0].metrics == runs[1].metrics


def test_training_without_the_nan_fill_fits_the_networks_fitted_with_it(data, monkeypatch):
    """enter_torch turns off deterministic mode's NaN fill of new tensors (a tenth of an
    epoch's time with one thread): were any kernel to read memory it had not written, the NaN
    would reach the weights; the networks are bit for bit those of a run with the fill on."""
    from drake_push.perception import training

    seen = []
    enter = training.enter_torch

    def enter_and_record(config, fill):
        saved = enter(config)
        seen.append(torch.utils.deterministic.fill_uninitialized_memory)
        torch.utils.deterministic.fill_uninitialized_memory = fill
        return saved

    results = []
    for fill in (True, False):
        monkeypatch.setattr(training, "enter_torch",
                            lambda config, fill=fill: enter_and_record(config, fill))
        results.append(train_cpm(*data, _config(epochs=3, num_threads=1)))
    assert seen == [False, False]  # enter_torch's own setting
    with_fill, without = (r.model for r in results)
    for net in ("cle", "cte"):
        a, b = getattr(with_fill, net).state_dict(), getattr(without, net).state_dict()
        assert all(torch.isfinite(a[k]).all() and torch.equal(a[k], b[k]) for k in a)
    assert results[0].cle_history.val_loss == results[1].cle_history.val_loss


needs_bfloat16 = pytest.mark.skipif(not bfloat16_supported(),
                                    reason="this CPU has no AVX-512 BF16")


@needs_bfloat16
def test_bfloat16_training_converges_to_float32_networks_and_is_deterministic(data):
    """precision='bfloat16' computes the training forward passes in bfloat16 (autocast): the
    kept networks are float32, reach the float32 run's figures on a learnable dataset, are not
    the float32 run's networks, and come out bit for bit the same in a second process."""
    fp32 = train_cpm(*data, _config(num_threads=1))
    runs = [train_cpm(*data, _config(num_threads=threads, network_processes=processes,
                                     precision="bfloat16"))
            for threads, processes in ((1, 1), (2, 2))]
    m = runs[0].metrics
    assert m["cle_rmse_m"] < 0.03 and m["cte_accuracy"] > 0.95, m
    assert m["cle_rmse_m"] < 1.5 * fp32.metrics["cle_rmse_m"] + 0.005, (m, fp32.metrics)
    assert runs[0].model.metadata["training"]["precision"] == "bfloat16"
    for net in ("cle", "cte"):
        bf, f32, beside = (getattr(r.model, net).state_dict() for r in (runs[0], fp32, runs[1]))
        assert all(v.dtype == torch.float32 for v in bf.values())
        assert not all(torch.equal(bf[k], f32[k]) for k in bf)
        assert all(torch.equal(bf[k], beside[k]) for k in bf)
    assert runs[0].cle_history.to_dict() == runs[1].cle_history.to_dict()
    assert not torch.is_autocast_enabled("cpu")


def test_bfloat16_needs_the_cpu_for_it(monkeypatch):
    from drake_push.perception import fitting

    with pytest.raises(ValueError, match="precision must be one of .* got 'float16'"):
        TrainingConfig(precision="float16").validate()
    monkeypatch.setattr(fitting, "bfloat16_supported", lambda: False)
    with pytest.raises(ValueError, match="precision 'bfloat16' needs a CPU with AVX-512 BF16"):
        TrainingConfig(precision="bfloat16").validate()
    TrainingConfig(precision="float32").validate()


def test_the_cte_fitted_in_a_second_process_is_the_one_fitted_here(data):
    """network_processes=2 with 2 threads fits each network with 1 thread, the CTE in a spawned
    process: the weights and losses are bit for bit those of one process with 1 thread."""
    here = train_cpm(*data, _config(epochs=3, num_threads=1))
    beside = train_cpm(*data, _config(epochs=3, num_threads=2, network_processes=2))
    assert here.model.metadata["training"]["network_processes"] == 1
    assert beside.model.metadata["training"]["network_processes"] == 2
    for net in ("cle", "cte"):
        sa, sb = (getattr(r.model, net).state_dict() for r in (here, beside))
        assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert here.cte_history.to_dict() == beside.cte_history.to_dict()
    assert here.cle_history.to_dict() == beside.cle_history.to_dict()
    assert not beside.model.cte.training  # loaded back in eval mode


def test_an_error_in_the_second_process_is_raised_here(data):
    X = torch.from_numpy(data[0])
    bad_types = torch.full((len(X),), 7)  # 3 classes: out of range in the child's loss
    background = BackgroundFit(ContactTypeEstimator(12, 8, 1), torch.nn.CrossEntropyLoss(),
                               X, bad_types, X, bad_types, _config(epochs=1), "CTE")
    with pytest.raises(Exception, match="Target 7 is out of bounds"):
        background.result()


def test_a_cancelled_second_process_ends(data):
    X, kind = torch.from_numpy(data[0]), torch.from_numpy(data[2])
    background = BackgroundFit(ContactTypeEstimator(12, 8, 1), torch.nn.CrossEntropyLoss(),
                               X, kind, X, kind, _config(epochs=10_000), "CTE")
    background.cancel()  # as train_cpm does when the CLE's training raises
    assert background._process.poll() is not None and background._process.returncode != 0


def test_the_kept_weights_are_those_of_the_lowest_validation_loss(data):
    result = train_cpm(*data, _config(epochs=6, batch_size=64, lr=3e-2))
    model = result.model
    x_val = torch.from_numpy(scale_windows(data[3], model.input_scaler))
    with torch.no_grad():
        ce = float(torch.nn.functional.cross_entropy(model.cte(x_val),
                                                     torch.from_numpy(data[5])))
        touching = data[5] > 0
        l_scaled = model.l_scaler.transform(data[4][touching])
        mse = float(torch.mean((model.cle(x_val[torch.from_numpy(touching)])[:, 0]
                                - torch.from_numpy(l_scaled).float()) ** 2))
    for history, loss in ((result.cte_history, ce), (result.cle_history, mse)):
        assert len(history.val_loss) == 6
        assert history.best_epoch == int(np.argmin(history.val_loss))
        assert loss == pytest.approx(min(history.val_loss), rel=1e-4)
    # with lr 3e-2 the CTE's validation loss is not monotone: the kept epoch is not the last
    assert result.cte_history.best_epoch < 5
    assert min(result.cte_history.val_loss) < result.cte_history.val_loss[-1]
    assert result.metrics["cle_best_epoch"] == result.cle_history.best_epoch


def test_contact_metrics_by_hand():
    contact = np.array([[0, 0.0], [1, 0.1], [2, -0.1], [1, 0.2]])
    l_raw = np.array([0.05, 0.1, -0.1, 0.2])
    m = contact_metrics(contact, l_raw, l_true=[0.0, 0.1, -0.2, 0.0], type_true=[0, 1, 2, 0])
    assert m["cte_accuracy"] == 0.75 and m["presence_accuracy"] == 0.75
    assert m["cle_rmse_m"] == pytest.approx(np.sqrt(0.01 / 2))  # windows with true contact
    assert m["contact_l_rmse_m"] == pytest.approx(np.sqrt((0.01 + 0.04) / 4))
    assert m["confusion"] == [[1, 1, 0], [0, 1, 0], [0, 0, 1]]


def test_cle_errors_by_group_by_hand():
    # box: points with errors 0.03, -0.04 (RMSE sqrt(0.00125), median 0.035); a line 0.01;
    # cylinder: one point 0.02; windows without contact are left out.
    l_true = np.array([0.1, 0.2, 0.0, -0.1, 0.0, 0.05])
    l_raw = l_true + np.array([0.03, -0.04, 0.5, 0.01, 0.02, 0.0])
    kind = np.array([1, 1, 0, 2, 1, 0])
    groups = ["box", "box", "box", "box", "cylinder", "cylinder"]
    table = cle_errors_by_group(l_raw, l_true, kind, groups)
    assert set(table) == {"box", "cylinder"} and set(table["box"]) == {"point", "line"}
    assert table["box"]["point"]["windows"] == 2
    assert table["box"]["point"]["cle_rmse_m"] == pytest.approx(np.sqrt((0.03**2 + 0.04**2) / 2))
    assert table["box"]["point"]["median_abs_error_m"] == pytest.approx(0.035)
    assert table["box"]["line"]["cle_rmse_m"] == pytest.approx(0.01)
    assert table["cylinder"] == {"point": {"windows": 1, "cle_rmse_m": pytest.approx(0.02),
                                           "median_abs_error_m": pytest.approx(0.02)}}


def test_label_flicker_mask_by_hand():
    # Trial 0: l steady at 0.0, one jump of 0.10 m between windows 5 and 6, steady again.
    # Trial 1: a 0.04 m step (under 5 cm) and a jump across a window without contact, which
    # does not count. radius 2 marks windows 3..8 of trial 0 and nothing of trial 1.
    l_true = np.r_[np.zeros(6), np.full(6, 0.1), 0.0, 0.0, 0.04, 0.04, 0.0, 0.3, 0.3]
    kind = np.r_[np.full(12, 2), 1, 1, 1, 1, 0, 1, 1]
    trial = np.r_[np.zeros(12, int), np.ones(7, int)]
    mask = label_flicker_mask(l_true, kind, trial, jump=0.05, radius=2)
    np.testing.assert_array_equal(np.flatnonzero(mask), np.arange(3, 9))
    # A jump between the last window of trial 0 and the first of trial 1 is not a jump.
    assert not label_flicker_mask(np.r_[0.0, 0.0, 0.5, 0.5], np.ones(4), [0, 0, 1, 1]).any()
    # Errors: 0.02 on the six flickering windows, 0.01 on the other twelve with contact.
    error = np.where(mask, 0.02, 0.01)
    split = cle_errors_by_flicker(l_true + error, l_true, kind, trial, jump=0.05, radius=2)
    assert split["windows_fraction"] == pytest.approx(6 / 18)
    assert split["cle_rmse_flicker_m"] == pytest.approx(0.02)
    assert split["cle_rmse_steady_m"] == pytest.approx(0.01)
    assert split["squared_error_share"] == pytest.approx(6 * 4 / (6 * 4 + 12 * 1))


def test_bad_inputs_are_named(data):
    X, l, kind, Xv, lv, kv = data
    with pytest.raises(ValueError, match="validation split: no windows"):
        train_cpm(X, l, kind, Xv[:0], lv[:0], kv[:0], _config(epochs=1))
    with pytest.raises(ValueError,
                       match=r"training split: contact types must be 0, 1 or 2 .* \[5\]"):
        train_cpm(X, l, np.where(kind == 2, 5, kind), Xv, lv, kv, _config(epochs=1))
    with pytest.raises(ValueError, match="validation split: windows have 11 descriptor columns"):
        train_cpm(X, l, kind, Xv[..., :11], lv, kv, _config(epochs=1))
    with pytest.raises(ValueError, match="training split has no windows with contact"):
        train_cpm(X, l, np.zeros_like(kind), Xv, lv, kv, _config(epochs=1))
    with pytest.raises(ValueError, match="TrainingConfig.epochs must be a positive integer"):
        train_cpm(X, l, kind, Xv, lv, kv, _config(epochs=0))
    with pytest.raises(ValueError, match="lr_schedule must be one of .* got 'step'"):
        TrainingConfig(lr_schedule="step").validate()
    with pytest.raises(ValueError, match=r"lr_final_fraction must be a number in \(0, 1\], got 0"):
        TrainingConfig(lr_schedule="cosine", lr_final_fraction=0).validate()
    with pytest.raises(ValueError, match="cle_windows must be one of"):
        train_cpm(X, l, kind, Xv, lv, kv, _config(cle_windows="some"))
    with pytest.raises(ValueError, match="network_processes must be 1 or 2, got 3"):
        train_cpm(X, l, kind, Xv, lv, kv, _config(network_processes=3))


def _series(windows, labels, kinds):
    """A trial series that replays each window's last descriptor row, with its contact."""
    return {"time": 0.1 * np.arange(len(windows)), "contact": np.column_stack([kinds, labels]),
            "lidar_descriptor": windows[:, -1].astype(float),
            "rgbd_descriptor": windows[:, -1].astype(float)}


def _dataset(folder):
    for split, seed in (("train", 2), ("val", 3)):
        store = TrialStore(folder / split)
        X, l, kind = synthetic_windows(60, seed)
        spec = TrialSpec("tactile_record", "box", "mu1", (1.0, float(seed)))
        result = error_result(spec, "")
        result.summary.end_reason = "timeout"
        store.add(spec, TrialResult(summary=result.summary, series=_series(X, l, kind)))
    out = folder / "data" / "contact.npz"
    build_dataset([folder / "train"], [folder / "val"], out)
    return out


def test_train_command_writes_the_model_folder(tmp_path, capfd):
    data_file = _dataset(tmp_path)
    out = tmp_path / "model"
    # a folder holding exactly one .npz is accepted for --data
    code = main(["train", "--data", str(data_file.parent), "--out", str(out), "--epochs", "2",
                 "--seed", "3", "--batch-size", "8"])
    assert code == 0
    captured = capfd.readouterr()  # the CTE's bar is written by its own process, to fd 2
    assert "CLE RMSE" in captured.out and "CTE accuracy" in captured.out
    assert "training CLE" in captured.err and "training CTE" in captured.err  # tqdm bars
    assert sorted(p.name for p in out.iterdir()) == ["cle.pt", "cte.pt", "model.json",
                                                     "training_curves.png"]
    assert (out / "training_curves.png").read_bytes()[:4] == b"\x89PNG"
    sidecar = json.loads((out / "model.json").read_text())
    assert sidecar["data"]["file"] == str(data_file.resolve())
    assert len(sidecar["data"]["sha256"]) == 64 and sidecar["data"]["key"] == "lidar_descriptor"
    assert sidecar["data"]["counts"]["train"]["windows"] == 60 - 19
    assert sidecar["training"]["epochs"] == 2 and sidecar["training"]["seed"] == 3
    assert sidecar["training"]["batch_size"] == 8 and sidecar["training"]["lr"] == 1e-3
    assert len(sidecar["training"]["history"]["cte"]["val_loss"]) == 2
    assert sidecar["descriptor"]["kind"] == "lidar" and sidecar["descriptor"]["window"] == 20
    assert set(sidecar["metrics"]) >= {"cle_rmse_m", "cte_accuracy", "presence_accuracy"}
    flicker = sidecar["metrics"]["label_flicker"]
    assert 0 <= flicker["windows_fraction"] <= 1 and flicker["jump_m"] == 0.05
    assert "of a label jump > 5 cm" in captured.out


def test_train_from_dataset_errors(tmp_path):
    data_file = _dataset(tmp_path)
    with pytest.raises(ValueError, match="descriptor must be one of lidar, .* got 'sonar'"):
        train_from_dataset(data_file, tmp_path / "m", "sonar", _config(epochs=1))
    with pytest.raises(ValueError, match="has no 'lidar_end_x' windows .* its descriptor keys: "
                                         "lidar_descriptor, rgbd_descriptor"):
        train_from_dataset(data_file, tmp_path / "m", "lidar_end_x", _config(epochs=1))
    with pytest.raises(ValueError, match="must hold exactly one .npz file, found 0"):
        train_from_dataset(tmp_path / "train", tmp_path / "m", "lidar", _config(epochs=1))
    with pytest.raises(ValueError, match="does not exist"):
        train_from_dataset(tmp_path / "nope.npz", tmp_path / "m", "lidar", _config(epochs=1))
    with pytest.raises(ValueError, match="S = 12 columns, the descriptor configuration gives "
                                         "S = 10"):
        train_from_dataset(data_file, tmp_path / "m", "lidar", _config(epochs=1),
                           DescriptorConfig(y_min=-0.25, y_max=0.25))
    assert not (tmp_path / "m").exists()


def test_train_command_arguments():
    import argparse
    import subprocess
    import sys

    config = TrainingConfig()
    assert DEFAULTS == {name: getattr(config, name) for name in DEFAULTS}
    # building the train command's parser does not import torch (the CLI starts fast for the
    # other commands; tests/test_cli.py checks every command)
    code = ("import argparse, sys; from drake_push.cli.train import register;"
            "register(argparse.ArgumentParser().add_subparsers());"
            "print('torch' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True).stdout.strip() == "False"
    parser = argparse.ArgumentParser(prog="drake-push")
    train_parser = register_train_command(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["train", "--data", "d.npz", "--out", "m"])
    assert (args.descriptor, args.epochs, args.seed, args.batch_size) == ("lidar", 200, 0, 256)
    with pytest.raises(SystemExit):
        parser.parse_args(["train", "--data", "d.npz", "--out", "m", "--epochs", "0"])
    with pytest.raises(SystemExit):
        parser.parse_args(["train", "--out", "m"])
    from drake_push.cli.train import training_config

    config = training_config(parser.parse_args(["train", "--data", "d.npz", "--out", "m",
                                                "--lr-schedule", "cosine",
                                                "--lr-final-fraction", "0.05"]))
    assert (config.lr_schedule, config.lr_final_fraction) == ("cosine", 0.05)
    assert training_config(parser.parse_args(["train", "--data", "d.npz", "--out", "m",
                                              "--precision", "bfloat16"])).precision == "bfloat16"
    with pytest.raises(SystemExit):
        parser.parse_args(["train", "--data", "d.npz", "--out", "m", "--lr-schedule", "step"])
    # the parser repeats the choices (it must not import torch); they must be the config's
    from drake_push.perception.fitting import CLE_WINDOWS, LR_SCHEDULES, PRECISIONS
    from drake_push.perception.models import UNCERTAINTY_METHODS

    choices = {action.dest: tuple(action.choices)
               for action in train_parser._actions if action.choices is not None}
    assert choices["lr_schedule"] == LR_SCHEDULES
    assert choices["cle_windows"] == CLE_WINDOWS
    assert choices["precision"] == PRECISIONS
    assert choices["uncertainty"] == tuple(UNCERTAINTY_METHODS)
