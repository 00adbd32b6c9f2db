"""σ_l from the CPM (drake_push.perception.uncertainty, models.predict_with_uncertainty,
checkpoint): the mixture math by hand, an ensemble of identical members has no spread, the
heteroscedastic head learns a larger σ where the labels are noisier, old checkpoints load with
σ NaN, a missing member file is a CheckpointError naming it, a non-finite σ is reported."""

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

from drake_push.perception.calibration import calibration_summary
from drake_push.perception.checkpoint import CheckpointError, load_cpm, save_cpm
from drake_push.perception.models import (
    CpmModel,
    HeteroscedasticCLE,
    mixture_moments,
    predict_windows,
    predict_with_uncertainty,
    require_uncertainty,
)
from drake_push.perception.training import TrainingConfig, fit_network, train_cpm
from drake_push.perception.uncertainty import GaussianNLL, bootstrap_indices, combine_ensemble

import torch  # noqa: E402  (conftest imports pydrake first)
from cpm_helpers import SIGMA_NOISY, located_windows, random_model  # noqa: E402

SHIPPED = Path(__file__).resolve().parent.parent / "models" / "cpm"


def tiny_config(**kwargs):
    return TrainingConfig(**{"epochs": 40, "batch_size": 32, "progress": False, "lr": 3e-3,
                             "epoch_subsample": 1, "hidden_size": 16, "num_layers": 1,
                             "num_threads": 1, **kwargs})


@pytest.fixture(scope="module")
def data():
    return located_windows(600, seed=0), located_windows(600, seed=1)


@pytest.fixture(scope="module")
def base(data):
    """A plain CPM trained one epoch: its CTE is reused to keep the CLE tests fast."""
    train, val = data
    return train_cpm(*train[:3], *val[:3], tiny_config(epochs=1)).model


def test_mixture_moments_by_hand():
    mean, variance = mixture_moments([[0.0, 1.0], [2.0, 1.0]])
    np.testing.assert_array_equal(mean, [1.0, 1.0])
    np.testing.assert_array_equal(variance, [1.0, 0.0])  # population spread, ddof 0
    mean, variance = mixture_moments([[0.0], [2.0]], [[1.0], [3.0]])
    np.testing.assert_array_equal(mean, [1.0])
    np.testing.assert_array_equal(variance, [3.0])  # mean variance 2 + spread 1
    mean, variance = mixture_moments([[0.5]], [[0.25]])
    assert (mean[0], variance[0]) == (0.5, 0.25)


def test_identical_members_have_no_spread_and_the_floor_adds_in_quadrature():
    single = random_model()
    X = located_windows(50, seed=3)[0]
    ensemble = CpmModel(single.cle, single.cte, single.input_scaler, single.l_scaler,
                        single.descriptor, cle_members=(copy.deepcopy(single.cle),) * 4)
    assert ensemble.uncertainty == "ensemble" and len(ensemble.cles) == 5
    contact, probabilities, l_raw, sigma = predict_with_uncertainty(ensemble, X)
    np.testing.assert_array_equal(sigma, 0.0)
    expected = predict_windows(single, X)
    np.testing.assert_allclose(l_raw, expected[2], atol=1e-12)
    np.testing.assert_array_equal(contact[:, 0], expected[0][:, 0])
    floored = CpmModel(*(getattr(ensemble, f) for f in ("cle", "cte", "input_scaler", "l_scaler",
                                                         "descriptor")),
                       cle_members=ensemble.cle_members, sigma_floor=0.01)
    np.testing.assert_allclose(predict_with_uncertainty(floored, X)[3], 0.01, rtol=1e-12)


def test_ensemble_estimate_is_the_members_mean_and_sigma_their_spread():
    members = [random_model(seed=seed) for seed in range(3)]
    ensemble = random_model(members=2)
    ensemble.cle, ensemble.cle_members = members[0].cle, (members[1].cle, members[2].cle)
    ensemble.input_scaler = members[0].input_scaler = members[1].input_scaler = \
        members[2].input_scaler
    X = located_windows(40, seed=4)[0]
    each = np.stack([predict_windows(m, X)[2] for m in members])
    _, _, l_raw, sigma = predict_with_uncertainty(ensemble, X)
    np.testing.assert_allclose(l_raw, each.mean(axis=0), atol=1e-9)
    np.testing.assert_allclose(sigma, each.std(axis=0), rtol=1e-6)
    assert np.all(sigma > 0)
    # predict_windows is predict_with_uncertainty without σ; one window drops the leading axis
    for a, b in zip(predict_windows(ensemble, X), predict_with_uncertainty(ensemble, X)):
        np.testing.assert_array_equal(a, b)
    one = predict_with_uncertainty(ensemble, X[0])
    assert one[0].shape == (2,) and np.ndim(one[3]) == 0
    assert one[3] == pytest.approx(sigma[0], rel=1e-5)  # float32 batching


def test_the_shipped_model_has_no_uncertainty_sigma_nan():
    model = load_cpm(SHIPPED)
    assert model.uncertainty == "none" and model.cle_members == ()
    X = np.full((3, model.descriptor.window, model.descriptor.S), 0.31)
    contact, probabilities, l_raw, sigma = predict_with_uncertainty(model, X)
    assert np.all(np.isnan(sigma))
    for a, b in zip(predict_windows(model, X), (contact, probabilities, l_raw)):
        np.testing.assert_array_equal(a, b)
    assert json.loads((SHIPPED / "model.json").read_text())["format"] == "drake-push cpm v1"
    # what needs σ_l refuses it with one error naming the model
    with pytest.raises(ValueError, match=r"models/cpm has no uncertainty of the contact "
                                         r"location \(σ_l\)"):
        require_uncertainty(model, str(SHIPPED))
    het = random_model(HeteroscedasticCLE)
    assert require_uncertainty(het) is het


def test_nonfinite_sigma_is_reported_as_such():
    model = random_model(HeteroscedasticCLE)
    assert model.uncertainty == "heteroscedastic"
    X = located_windows(6, seed=5)[0]
    with torch.no_grad():
        model.cle.head.bias[1] = 1e4  # log variance 1e4: exp overflows
    sigma = predict_with_uncertainty(model, X)[3]
    assert np.all(np.isposinf(sigma))
    with torch.no_grad():
        model.cle.head.bias[1] = float("nan")
    sigma = predict_with_uncertainty(model, X)[3]
    assert np.all(np.isnan(sigma))
    assert calibration_summary(np.zeros(6), sigma, np.zeros(6))["sigma_nonfinite"] == 6


def test_heteroscedastic_cle_learns_a_larger_sigma_where_labels_are_noisier(data, base):
    train, val = data
    result = train_cpm(*train[:3], *val[:3], tiny_config(uncertainty="heteroscedastic"),
                       cte_from=base)
    model = result.model
    assert model.uncertainty == "heteroscedastic" and isinstance(model.cle, HeteroscedasticCLE)
    X, label, kind, l_true = val
    _, _, l_raw, sigma = predict_with_uncertainty(model, X)
    touching = kind > 0
    quiet, noisy = touching & (l_true < -0.03), touching & (l_true > 0.03)
    assert np.all(np.isfinite(sigma)) and np.all(sigma > 0)
    assert np.median(sigma[noisy]) > 3 * np.median(sigma[quiet])
    # on the noisy half σ is near the label noise it saw (the quiet half's σ also holds the
    # CLE's own error of a few mm)
    assert 0.5 * SIGMA_NOISY < np.median(sigma[noisy]) < 2 * SIGMA_NOISY
    calibration = result.metrics["calibration"]
    assert calibration["method"] == "heteroscedastic"
    assert calibration["overall"]["windows"] == int(touching.sum())
    assert 0.55 < calibration["overall"]["coverage_1sigma"] < 0.85
    assert result.model.metadata["training"]["cle_loss"].startswith("Gaussian NLL")


def test_ensemble_trains_saves_and_loads(data, base, tmp_path):
    train, val = data
    config = tiny_config(uncertainty="ensemble", ensemble_size=3, epochs=6, bootstrap=True,
                         sigma_floor=0.001)
    result = train_cpm(*train[:3], *val[:3], config, cte_from=base)
    model = result.model
    assert model.uncertainty == "ensemble" and len(model.cle_members) == 2
    assert len(result.cle_member_histories) == 2
    assert len(model.metadata["training"]["history"]["cle_members"]) == 2
    _, _, _, sigma = predict_with_uncertainty(model, val[0])
    assert np.all(sigma > 0.001)  # different seeds (and resamples): a spread above the floor
    # members differ from each other: their first-layer weights are not equal
    w = [net.lstm.weight_ih_l0.detach().numpy() for net in model.cles]
    assert not np.allclose(w[0], w[1]) and not np.allclose(w[1], w[2])

    folder = tmp_path / "ens"
    save_cpm(model, folder)
    sidecar = json.loads((folder / "model.json").read_text())
    assert sidecar["format"] == "drake-push cpm v2"
    assert sidecar["uncertainty"] == {"method": "ensemble", "members": 3, "sigma_floor_m": 0.001,
                                         "sigma_scale": 1.0, "sigma_scale_by_type": {}}
    assert {entry["path"] for entry in sidecar["files"].values()} == \
        {"cle.pt", "cle_1.pt", "cle_2.pt", "cte.pt"}
    assert all(len(entry["sha256"]) == 64 for entry in sidecar["files"].values())
    loaded = load_cpm(folder)
    for a, b in zip(predict_with_uncertainty(model, val[0]),
                    predict_with_uncertainty(loaded, val[0])):
        np.testing.assert_array_equal(a, b)
    assert loaded.sigma_floor == 0.001

    (folder / "cle_2.pt").unlink()
    with pytest.raises(CheckpointError, match=r"ens/cle_2\.pt is missing"):
        load_cpm(folder)
    del sidecar["files"]["cle_2"]
    (folder / "model.json").write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match=r"missing field 'files\.cle_2'"):
        load_cpm(folder)
    sidecar["uncertainty"]["method"] = "dropout"
    (folder / "model.json").write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match=r"uncertainty\.method is 'dropout'"):
        load_cpm(folder)


def test_heteroscedastic_and_plain_checkpoints(tmp_path):
    model = random_model(HeteroscedasticCLE, sigma_floor=0.002)
    save_cpm(model, tmp_path / "het")
    sidecar = json.loads((tmp_path / "het" / "model.json").read_text())
    assert sidecar["architecture"]["cle_outputs"] == 2 and "cle_1" not in sidecar["files"]
    assert sidecar["uncertainty"]["method"] == "heteroscedastic"
    loaded = load_cpm(tmp_path / "het")
    X = located_windows(5, seed=6)[0]
    np.testing.assert_array_equal(predict_with_uncertainty(model, X)[3],
                                  predict_with_uncertainty(loaded, X)[3])
    # a model without uncertainty is written as before: v1, no uncertainty entry
    save_cpm(random_model(), tmp_path / "plain")
    plain = json.loads((tmp_path / "plain" / "model.json").read_text())
    assert plain["format"] == "drake-push cpm v1" and "uncertainty" not in plain
    assert set(plain["files"]) == {"cle", "cte"}
    assert np.all(np.isnan(predict_with_uncertainty(load_cpm(tmp_path / "plain"), X)[3]))
    # a v2 folder that lost its variance head
    sidecar["architecture"]["cle_outputs"] = 1
    (tmp_path / "het" / "model.json").write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match="heteroscedastic CLE has architecture.cle_outputs 2"):
        load_cpm(tmp_path / "het")


def test_gaussian_nll_is_torchs_and_beta_weights_by_variance():
    output = torch.tensor([[0.1, math.log(0.04)], [0.5, math.log(0.25)]])
    target = torch.tensor([[0.3], [0.5]])
    # ½ (log σ² + e² / σ²), averaged: (log 0.04 + 1) / 2 and (log 0.25) / 2
    expected = ((math.log(0.04) + 0.04 / 0.04) / 2 + math.log(0.25) / 2) / 2
    assert float(GaussianNLL()(output, target)) == pytest.approx(expected, rel=1e-6)
    weighted = ((math.log(0.04) + 1) / 2 * 0.04 ** 0.5 + math.log(0.25) / 2 * 0.25 ** 0.5) / 2
    assert float(GaussianNLL(0.5)(output, target)) == pytest.approx(weighted, rel=1e-6)
    with pytest.raises(ValueError, match="beta must be in"):
        GaussianNLL(2.0)


def test_bootstrap_indices_resample_with_replacement():
    index = bootstrap_indices(1000, seed=3)
    assert np.all(np.diff(index) >= 0) and index.min() >= 0 and index.max() < 1000
    # about 1 - 1/e = 63 % distinct windows
    assert 0.58 < len(np.unique(index)) / 1000 < 0.68
    np.testing.assert_array_equal(index, bootstrap_indices(1000, seed=3))
    assert not np.array_equal(index, bootstrap_indices(1000, seed=4))


def test_patience_stops_when_the_validation_loss_stalls():
    torch.manual_seed(0)
    net = torch.nn.Linear(1, 1)
    X, y = torch.zeros(8, 1), torch.ones(8, 1)
    history = fit_network(net, torch.nn.MSELoss(), X, y, X, y,
                          tiny_config(epochs=50, lr=1e-12, patience=3), "stalled")
    # the loss never improves after epoch 0 (by more than rounding): epochs 0..3 run
    assert history.best_epoch == 0 and len(history.val_loss) == 4


def test_bad_settings_name_the_field(data):
    for kwargs, match in (({"uncertainty": "dropout"}, "TrainingConfig.uncertainty must be"),
                          ({"ensemble_size": 1}, "TrainingConfig.ensemble_size must be"),
                          ({"sigma_floor": -0.01}, "TrainingConfig.sigma_floor must be"),
                          ({"nll_beta": 1.5}, "TrainingConfig.nll_beta must be"),
                          ({"patience": -1}, "TrainingConfig.patience must be"),
                          ({"bootstrap": "yes"}, "TrainingConfig.bootstrap must be"),
                          ({"ensemble_member": "x"}, "TrainingConfig.ensemble_member must be")):
        with pytest.raises(ValueError, match=match):
            tiny_config(**kwargs).validate()
    with pytest.raises(ValueError, match="sigma_floor must be a finite number"):
        random_model(sigma_floor=math.nan)
    with pytest.raises(ValueError, match="ensemble member 1 is a HeteroscedasticCLE"):
        single = random_model()
        CpmModel(single.cle, single.cte, single.input_scaler, single.l_scaler,
                 single.descriptor, cle_members=(HeteroscedasticCLE(12, 8, 1),))


def test_cte_reuse_needs_the_same_training_windows(data, base):
    train, val = data
    second = train_cpm(*train[:3], *val[:3], tiny_config(epochs=1, uncertainty="heteroscedastic"),
                       cte_from=base)
    first = base
    assert second.model.cte is first.cte
    assert second.cte_history.to_dict() == first.metadata["training"]["history"]["cte"]
    assert second.model.metadata["training"]["cte_reused"] is True
    other = located_windows(300, seed=9)
    with pytest.raises(ValueError, match="cte_from: that model's input scaler differs"):
        train_cpm(*other[:3], *val[:3], tiny_config(epochs=1), cte_from=first)


def test_ensemble_of_heteroscedastic_members_is_their_mixture(data, base, tmp_path):
    train, val = data
    config = tiny_config(uncertainty="ensemble", ensemble_size=2, ensemble_member="heteroscedastic",
                         epochs=3)
    result = train_cpm(*train[:3], *val[:3], config, cte_from=base)
    model = result.model
    assert model.uncertainty == "ensemble" and all(isinstance(net, HeteroscedasticCLE)
                                                   for net in model.cles)
    assert result.model.metadata["training"]["ensemble_member"] == "heteroscedastic"
    # the same members trained one by one (seeds 0 and 1) and combined give the same model
    one = [train_cpm(*train[:3], *val[:3], tiny_config(uncertainty="heteroscedastic", epochs=3,
                                                       seed=seed), cte_from=base).model
           for seed in (0, 1)]
    combined = combine_ensemble(one)
    X = val[0][:50]
    for a, b in zip(predict_with_uncertainty(model, X), predict_with_uncertainty(combined, X)):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)
    # σ² = mean of the members' variances + their spread, by hand
    outputs = [predict_with_uncertainty(m, X) for m in one]
    means = np.stack([o[2] for o in outputs])
    variances = np.stack([o[3] ** 2 for o in outputs])
    expected = np.sqrt(variances.mean(axis=0) + means.var(axis=0))
    np.testing.assert_allclose(predict_with_uncertainty(combined, X)[3], expected, rtol=1e-5)
    save_cpm(combined, tmp_path / "mix")
    assert load_cpm(tmp_path / "mix").uncertainty == "ensemble"
    with pytest.raises(ValueError, match="model 1 has another input_scaler"):
        other = random_model(HeteroscedasticCLE)
        combine_ensemble([one[0], other])
