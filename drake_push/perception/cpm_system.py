"""The Contact Perception Module as a Drake System: descriptors in, a `contact` estimate out.

    cpm = builder.AddSystem(ContactPerceptionModule.from_directory("models/lidar",
                                                                   sensors_config.descriptor))
    builder.Connect(sensors.lidar_descriptor, cpm.get_descriptor_input_port())
    # instead of the TactileSkin's contact:
    builder.Connect(cpm.get_contact_output_port(), rps.get_contact_input_port())

The math lives in plain functions beside the System: `push_descriptor` (the window update),
`warmup_window` (what the networks see before the window is full) and `cpm_step` (scale, the
networks, argmax, unscale, σ_l: `drake_push.perception.models.predict_with_uncertainty`).

Timing: one periodic discrete update (`period`, `offset`) samples the `descriptor` input,
pushes it into the window and runs both networks (in numpy, `WindowNetworks`: ≈ 0.5 ms between
a simulation's steps, where torch took ≈ 1.2 ms; benchmarks/bench_cpm_step.py). Drake
evaluates simultaneous discrete updates from the state *before* the event, so give the CPM an
offset after the instant the descriptor System publishes its new descriptor and before the
controller's update (e.g. descriptor ready at 0.09 s + k·0.1 s, controller at k·0.1 s: offset
0.095 s), or it reads the previous descriptor / the controller reads the previous estimate.
"""

import math
from contextlib import contextmanager, nullcontext

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_push.perception.checkpoint import load_cpm
from drake_push.perception.models import (
    CpmModel,
    DescriptorMismatchError,
    descriptor_mismatch,
    predict_with_uncertainty,
)
from drake_push.perception.window import (  # noqa: F401  (the window math, re-exported)
    WARMUPS,
    no_contact_estimate,
    push_descriptor,
    warmup_window,
)
from drake_push.perception.window_networks import WindowNetworks
from drake_push.validation import check_choice


@contextmanager
def single_torch_thread():
    """Runs the body with one torch intra-op thread, then restores the count. One 20 x 12
    window gains nothing from a thread pool, and with the cores busy (a campaign's other
    workers, the renderer) idle pool threads spinning slow a trial down ~10x."""
    import torch

    threads = torch.get_num_threads()
    if threads != 1:
        torch.set_num_threads(1)
    try:
        yield
    finally:
        if threads != 1:
            torch.set_num_threads(threads)


def cpm_step(model: CpmModel, window: np.ndarray, count: int, warmup: str = "none",
             networks: WindowNetworks | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """contact [type, l] (type as a float, l in m, 0 for none), the CTE's softmax
    probabilities (3,) and σ_l (m; NaN for a model without uncertainty) for a (T, S) window
    holding `count` real descriptors (newest last); the networks in torch, or in numpy with
    `networks` (the model's `WindowNetworks`, as the System runs them).

    Before the window is full: warmup 'none' gives `no_contact_estimate()` and σ_l NaN (no
    estimate was made); 'pad' runs the networks on `warmup_window` (needs count >= 1).
    """
    T = model.descriptor.window
    if count >= T or (warmup == "pad" and count >= 1):
        window = window if count >= T else warmup_window(window, count)
        contact, probabilities, _, sigma = predict_with_uncertainty(model, window,
                                                                    networks=networks)
        return contact, probabilities, float(sigma)
    return (*no_contact_estimate(), math.nan)


class ContactPerceptionModule(LeafSystem):
    """The CPM: a window of the last `window` (20) descriptors -> contact [type, l].

    .. pydrake_system::

        name: ContactPerceptionModule
        input_ports:
        - descriptor
        output_ports:
        - contact
        - contact_probabilities
        - contact_sigma

    Input port:
        descriptor: the S (12) values of the newest sensor frame the model was trained on
            (`model.descriptor.feature`): the proximity-vector norms (m; the sensors'
            `*_descriptor` output), or for a model on the ends (feature 'end_x') the x of each
            proximity vector's end in the base frame R (m; `*_end_x`). `SENSOR_OUTPUT` names
            which; the station connects it. Drake
            itself refuses a source of another size (a RuntimeError from
            `DiagramBuilder.Connect` or `FixValue` naming both sizes); a NaN or inf descriptor
            is a ValueError at the update (the descriptor functions never produce one).
    Output ports (discrete state, change only at the periodic update):
        contact: [type, l], the TactileSkin's convention: type 0 none / 1 point / 2 line from the
            argmax of the CTE; l the lateral contact position on the bumper in the base frame
            (m) from the CLE, exactly 0 when type is none.
        contact_probabilities: softmax of the CTE's logits over (none, point, line).
        contact_sigma: [σ_l], the standard deviation (m) of l's estimate (an ensemble's spread
            or a variance head, `predict_with_uncertainty`); NaN for a model trained without
            uncertainty (`has_uncertainty` False) and before the first estimate. A non-finite
            σ_l from the networks is passed on as it is, never replaced.
    State: the window (T x S, oldest row first, flattened) and the number of descriptors seen.

    Before `window` descriptors have been seen (the first 2 s at 10 Hz), `warmup='none'`
    (default) outputs contact [0, 0] and probabilities [1, 0, 0]: no contact claimed from a
    partial history. The networks never saw a shorter or padded window in training, so any
    output from one is an extrapolation; "none" is what the controller handles safely — it
    approaches at its creep speed, exactly what it does before any first contact. `warmup='pad'`
    instead runs the networks from the first descriptor on, the missing history filled with
    the oldest descriptor (a still scene); use it when the robot may start already in contact.
    """

    def __init__(self, model: CpmModel, descriptor_config=None, descriptor_kind: str | None = None,
                 period: float = 0.1, offset: float = 0.0, warmup: str = "none"):
        """`model` (see `load_cpm`); `descriptor_config` / `descriptor_kind`: the system's
        descriptor, refused (DescriptorMismatchError naming the field) when it differs from the
        model's (None: not checked); `period`, `offset` (s) of the update; `warmup` 'none' or
        'pad' (see the class docstring)."""
        LeafSystem.__init__(self)
        for name, value, low in (("period", period, 0.0), ("offset", offset, 0.0)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < low or (name == "period" and value == 0):
                raise ValueError(f"ContactPerceptionModule.{name} must be a "
                                 f"{'positive' if name == 'period' else 'non-negative'} number "
                                 f"of seconds, got {value!r}")
        check_choice("ContactPerceptionModule.warmup", warmup, WARMUPS)
        problem = descriptor_mismatch(model.descriptor, descriptor_config, descriptor_kind)
        if problem is not None:
            raise DescriptorMismatchError(f"the CPM model does not fit this system: {problem}")
        self.model = model
        self.networks = WindowNetworks.of_model(model)
        """The networks in numpy (`WindowNetworks`; None: torch) that each update runs, copied
        from the model's weights here: a model changed afterwards needs a new System."""
        self.SENSOR_OUTPUT = "end_x" if model.descriptor.feature == "end_x" else "descriptor"
        self.period = float(period)
        self.offset = float(offset)
        self.warmup = warmup
        S, T = model.descriptor.S, model.descriptor.window
        self.S, self.window = S, T

        self._descriptor_input = self.DeclareVectorInputPort("descriptor", S)
        self._window_state = self.DeclareDiscreteState(np.zeros(T * S))
        self._count_state = self.DeclareDiscreteState(np.zeros(1))
        contact, probabilities = no_contact_estimate()
        self._contact_state = self.DeclareDiscreteState(contact)
        self._probabilities_state = self.DeclareDiscreteState(probabilities)
        self._sigma_state = self.DeclareDiscreteState(np.array([math.nan]))
        self._contact_output = self.DeclareStateOutputPort("contact", self._contact_state)
        self._contact_probabilities_output = self.DeclareStateOutputPort(
            "contact_probabilities", self._probabilities_state)
        self._contact_sigma_output = self.DeclareStateOutputPort("contact_sigma",
                                                                 self._sigma_state)
        self.DeclarePeriodicDiscreteUpdateEvent(self.period, self.offset, self._update)

    SENSOR_OUTPUT = "descriptor"
    """The VisualSensors output its one input reads: `<sensor>_descriptor` (the norms), or
    `<sensor>_end_x` for a model on the ends (set per instance from the model's feature)."""

    def get_descriptor_input_port(self):
        return self._descriptor_input

    def get_contact_output_port(self):
        return self._contact_output

    def get_contact_probabilities_output_port(self):
        return self._contact_probabilities_output

    def get_contact_sigma_output_port(self):
        return self._contact_sigma_output

    @property
    def has_uncertainty(self) -> bool:
        """The model estimates σ_l (an ensemble or a variance head)."""
        return self.model.uncertainty != "none"

    @classmethod
    def from_directory(cls, model_dir, descriptor_config=None, descriptor_kind: str | None = None,
                       **kwargs) -> "ContactPerceptionModule":
        """Loads the model of `model_dir` (refusing a descriptor mismatch) and wraps it."""
        model = load_cpm(model_dir, descriptor_config, descriptor_kind)
        return cls(model, descriptor_config, descriptor_kind, **kwargs)

    def get_window(self, context) -> tuple[np.ndarray, int]:
        """(T, S) window (oldest row first) and descriptor count held in this System's context."""
        window = context.get_discrete_state(self._window_state).get_value()
        count = int(context.get_discrete_state(self._count_state).get_value()[0])
        return window.reshape(self.window, self.S).copy(), count

    def _update(self, context, discrete_state):
        window, count = self.get_window(context)
        window, count = push_descriptor(window, count, self._descriptor_input.Eval(context))
        with single_torch_thread() if self.networks is None else nullcontext():
            contact, probabilities, sigma = cpm_step(self.model, window, count, self.warmup,
                                                     self.networks)
        discrete_state.get_mutable_vector(self._window_state).SetFromVector(window.ravel())
        discrete_state.get_mutable_vector(self._count_state).SetFromVector([float(count)])
        discrete_state.get_mutable_vector(self._contact_state).SetFromVector(contact)
        discrete_state.get_mutable_vector(self._probabilities_state).SetFromVector(probabilities)
        discrete_state.get_mutable_vector(self._sigma_state).SetFromVector([sigma])
