"""The ContactPerceptionModule System on scripted descriptor streams, alone and wired to the RPS."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from drake_push.control.rps import ReactivePushingController, RpsMode
from drake_push.perception.checkpoint import save_cpm
from drake_push.perception.cpm_system import (
    ContactPerceptionModule,
    cpm_step,
    push_descriptor,
    warmup_window,
)
from drake_push.perception.models import (
    ContactLocationEstimator,
    ContactTypeEstimator,
    CpmModel,
    DescriptorMismatchError,
    DescriptorSpec,
    MinMaxScaler,
)
from drake_push.sensing.descriptor import DescriptorConfig

import torch  # noqa: E402  (conftest imports pydrake first)


def make_model(seed: int = 0) -> CpmModel:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    return CpmModel(ContactLocationEstimator(12), ContactTypeEstimator(12),
                    MinMaxScaler.fit(rng.uniform(0.0, 0.31, (10, 20, 12))),
                    MinMaxScaler.fit(rng.uniform(-0.3, 0.3, 10)),
                    DescriptorSpec.from_config(DescriptorConfig()))


def constant_model(kind: int, scaled_l: float) -> CpmModel:
    """A model that always says `kind`, with the CLE's scaled output `scaled_l`."""
    model = make_model()
    with torch.no_grad():
        for net, bias in ((model.cte, [0.0, 0.0, 0.0]), (model.cle, [scaled_l])):
            net.head.weight.zero_()
            net.head.bias.copy_(torch.tensor(bias))
        model.cte.head.bias[kind] = 8.0
    model.l_scaler = MinMaxScaler([-0.3], [0.3])
    return model


def stream(n: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.0, 0.31, (n, 12))


def direct(model: CpmModel, window: np.ndarray):
    """The networks called by hand on one (20, 12) window: contact [type, l] and softmax."""
    scaled = ((window.astype(np.float32) - model.input_scaler.data_min)
              / model.input_scaler.scale).astype(np.float32)
    with torch.no_grad():
        x = torch.from_numpy(scaled[None])
        logits = model.cte(x)[0].double()
        l_scaled = float(model.cle(x)[0, 0])
    kind = int(torch.argmax(logits))
    l = model.l_scaler.inverse_transform(l_scaled) if kind else 0.0
    return np.array([kind, l]), torch.softmax(logits, 0).numpy()


def assert_is_the_networks(contact, probabilities, expected):
    """The System's estimate is `direct`'s (torch) to float32 rounding: the same type, l within
    1e-6 m, the probabilities within 1e-6 (it runs the networks in numpy: WindowNetworks)."""
    expected_contact, expected_p = expected
    assert contact[0] == expected_contact[0]
    assert abs(contact[1] - expected_contact[1]) <= 1e-6
    assert np.allclose(probabilities, expected_p, rtol=0, atol=1e-6)


def step_through(cpm, descriptors):
    """Feeds `descriptors` one per periodic update; yields (k, context) after each."""
    context = cpm.CreateDefaultContext()
    for k, d in enumerate(descriptors):
        cpm.get_descriptor_input_port().FixValue(context, d)
        context.SetDiscreteState(cpm.EvalUniquePeriodicDiscreteUpdate(context))
        yield k, context


def test_outputs_are_the_networks_and_none_before_20():
    model = make_model()
    cpm = ContactPerceptionModule(model, DescriptorConfig())
    assert cpm.get_descriptor_input_port().size() == 12
    assert cpm.get_contact_output_port().size() == 2
    assert cpm.get_contact_probabilities_output_port().size() == 3
    assert cpm.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 0.1
    data = stream(30)
    for k, context in step_through(cpm, data):
        contact = cpm.get_contact_output_port().Eval(context)
        probabilities = cpm.get_contact_probabilities_output_port().Eval(context)
        window, count = cpm.get_window(context)
        assert count == min(k + 1, 20)
        assert np.array_equal(window[20 - count:], data[k + 1 - count:k + 1])
        if k < 19:
            assert contact.tolist() == [0.0, 0.0] and probabilities.tolist() == [1.0, 0.0, 0.0]
            continue
        assert_is_the_networks(contact, probabilities, direct(model, data[k - 19:k + 1]))
        assert np.array_equal(contact, cpm_step(model, window, count, "none", cpm.networks)[0])

    # type none: l is exactly 0 whatever the CLE says (here l̂ = +0.24 m)
    silent = ContactPerceptionModule(constant_model(kind=0, scaled_l=0.9))
    for k, context in step_through(silent, data[:20]):
        pass
    assert silent.get_contact_output_port().Eval(context).tolist() == [0.0, 0.0]
    assert silent.get_contact_probabilities_output_port().Eval(context)[0] > 0.99


def test_pad_warmup_runs_the_networks_on_the_padded_window():
    model = make_model(2)
    cpm = ContactPerceptionModule(model, warmup="pad")
    data = stream(21, seed=4)
    for k, context in step_through(cpm, data):
        padded = np.vstack([np.repeat(data[:1], 19 - min(k, 19), axis=0),
                            data[max(0, k - 19):k + 1]])
        assert padded.shape == (20, 12)
        assert_is_the_networks(cpm.get_contact_output_port().Eval(context),
                               cpm.get_contact_probabilities_output_port().Eval(context),
                               direct(model, padded))


def test_window_math():
    window = np.zeros((20, 3))
    window, count = push_descriptor(window, 0, [1.0, 2.0, 3.0])
    window, count = push_descriptor(window, count, [4.0, 5.0, 6.0])
    assert count == 2 and window[-1].tolist() == [4.0, 5.0, 6.0] and window[-2, 0] == 1.0
    padded = warmup_window(window, count)
    assert np.all(padded[:18] == [1.0, 2.0, 3.0]) and np.array_equal(padded[18:], window[18:])
    for _ in range(30):
        window, count = push_descriptor(window, count, np.full(3, 9.0))
    assert count == 20 and np.all(window == 9.0)
    with pytest.raises(ValueError, match=r"descriptor must have shape \(3,\), got \(4,\)"):
        push_descriptor(window, count, np.zeros(4))


def scripted_source(builder, data, period=0.1):
    """A zero-order hold playing data[k] over [k·period, (k+1)·period)."""
    breaks = period * np.arange(len(data) + 1)
    samples = np.vstack([data, data[-1:]]).T
    return builder.AddSystem(TrajectorySource(PiecewisePolynomial.ZeroOrderHold(breaks, samples)))


def test_periodic_update_in_a_simulated_diagram_samples_at_its_offset():
    model = make_model(3)
    data = stream(40, seed=5)
    builder = DiagramBuilder()
    source = scripted_source(builder, data)
    cpm = builder.AddSystem(ContactPerceptionModule(model, DescriptorConfig(), offset=0.05))
    builder.Connect(source.get_output_port(), cpm.get_descriptor_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(2.58)  # updates at 0.05, 0.15, ..., 2.55 read data[0..25]
    context = cpm.GetMyContextFromRoot(simulator.get_context())
    window, count = cpm.get_window(context)
    assert count == 20 and np.array_equal(window, data[6:26])
    assert_is_the_networks(cpm.get_contact_output_port().Eval(context),
                           cpm.get_contact_probabilities_output_port().Eval(context),
                           direct(model, data[6:26]))


def test_contact_port_drives_the_rps_controller():
    l_true = 0.06
    model = constant_model(kind=1, scaled_l=(l_true + 0.3) / 0.6)
    builder = DiagramBuilder()
    source = scripted_source(builder, stream(40))
    cpm = builder.AddSystem(ContactPerceptionModule(model, DescriptorConfig(), offset=0.05))
    rps = builder.AddSystem(ReactivePushingController())
    pose = builder.AddSystem(ConstantVectorSource(np.zeros(3)))
    target = builder.AddSystem(ConstantVectorSource(np.array([2.0, 0.0])))
    builder.Connect(source.get_output_port(), cpm.get_descriptor_input_port())
    builder.Connect(cpm.get_contact_output_port(), rps.get_contact_input_port())
    builder.Connect(pose.get_output_port(), rps.get_base_pose_input_port())
    builder.Connect(target.get_output_port(), rps.get_target_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    rps_context = rps.GetMyContextFromRoot(simulator.get_mutable_context())
    cpm_context = cpm.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(1.92)  # the CPM's window fills at its 20th update, t = 1.95 s
    assert rps.get_mode_output_port().Eval(rps_context)[0] == RpsMode.APPROACH
    assert cpm.get_contact_output_port().Eval(cpm_context).tolist() == [0.0, 0.0]
    simulator.AdvanceTo(2.02)  # the RPS update at 2.0 s sees the point contact
    contact = cpm.get_contact_output_port().Eval(cpm_context)
    assert contact[0] == 1.0 and contact[1] == pytest.approx(l_true, abs=1e-6)
    assert rps.get_contact_input_port().Eval(rps_context).tolist() == contact.tolist()
    assert rps.get_mode_output_port().Eval(rps_context)[0] == RpsMode.NORMAL
    assert cpm.get_contact_probabilities_output_port().Eval(cpm_context)[1] > 0.99


def test_descriptor_mismatch_and_bad_parameters_are_refused(tmp_path):
    model = make_model()
    with pytest.raises(DescriptorMismatchError,
                       match="descriptor.g_x differs: 0.02 in the model, 0.04 in the system"):
        ContactPerceptionModule(model, dataclasses.replace(DescriptorConfig(), g_x=0.04))
    with pytest.raises(ValueError, match="descriptor kind differs: 'lidar' in the model, 'rgbd'"):
        ContactPerceptionModule(model, DescriptorConfig(), "rgbd")
    with pytest.raises(ValueError, match="period must be a positive number of seconds, got 0"):
        ContactPerceptionModule(model, period=0.0)
    with pytest.raises(ValueError, match="offset must be a non-negative number of seconds"):
        ContactPerceptionModule(model, offset=-0.1)
    with pytest.raises(ValueError, match=r"warmup must be one of \('none', 'pad'\), got 'zero'"):
        ContactPerceptionModule(model, warmup="zero")
    save_cpm(model, tmp_path / "m")
    with pytest.raises(DescriptorMismatchError, match="descriptor.x_max differs: 0.62 in the "
                                                      "model, 0.7 in the system"):
        ContactPerceptionModule.from_directory(tmp_path / "m",
                                               dataclasses.replace(DescriptorConfig(), x_max=0.7))
    cpm = ContactPerceptionModule.from_directory(tmp_path / "m", DescriptorConfig(), period=0.2)
    assert cpm.GetUniquePeriodicDiscreteUpdateAttribute().period_sec() == 0.2
    data = stream(20)
    for _, context in step_through(cpm, data):
        pass
    assert_is_the_networks(cpm.get_contact_output_port().Eval(context),
                           cpm.get_contact_probabilities_output_port().Eval(context),
                           direct(model, data))


def test_the_update_runs_the_networks_in_numpy_without_torch(monkeypatch):
    """The System's networks are its WindowNetworks: with every torch network refusing to
    run, the updates still give the networks' estimates."""
    model = make_model(2)
    expected = direct(model, stream(20, seed=7))
    cpm = ContactPerceptionModule(model)
    assert cpm.networks is not None

    def refuse(*args, **kwargs):
        raise AssertionError("the System called a torch network")

    for net in (model.cte, model.cle):
        monkeypatch.setattr(net, "forward", refuse)
    for _, context in step_through(cpm, stream(20, seed=7)):
        pass
    assert_is_the_networks(cpm.get_contact_output_port().Eval(context),
                           cpm.get_contact_probabilities_output_port().Eval(context), expected)


def test_torch_inference_runs_on_one_torch_thread_and_restores_the_count(monkeypatch):
    """Where the networks cannot run in numpy (`networks` None), each update runs them in torch
    on one thread and restores the count."""
    import drake_push.perception.cpm_system as cpm_module

    seen = []
    original = cpm_module.cpm_step

    def recording_step(*args, **kwargs):
        seen.append(torch.get_num_threads())
        return original(*args, **kwargs)

    monkeypatch.setattr(cpm_module, "cpm_step", recording_step)
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        cpm = ContactPerceptionModule(make_model())
        cpm.networks = None
        list(step_through(cpm, stream(3)))
        assert seen == [1, 1, 1]
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(threads)
