"""The learned CPM checked against the geometric estimator: a model-free guard on the contact
location for shapes the CPM was never trained on.

On the objects it was trained on the CPM places the contact finer than the geometric estimator,
whose l is quantised to the 5 cm descriptor columns. On a new shape it can be wrong by 10 cm or
more while the geometric estimator, which knows no shapes, still reads the columns at the bumper
face (docs/index.md, "The CPM cross-checked"). The rule (`cross_checked_contact`):

- the geometric estimator decides whether there is contact (a column within its
  `contact_distance` of the bumper face);
- with contact, the CPM's estimate is used where the CPM also sees contact and its l lies
  within `max_disagreement` of the geometric estimator's l; elsewhere the geometric estimate is
  used.

So the CPM refines the location inside the geometric estimator's tolerance and never moves it
further than `max_disagreement`.
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from drake_push.sensing.tactile import ContactType
from drake_push.validation import check_positive


def cross_checked_contact(learned_contact, learned_probabilities, learned_sigma: float,
                          geometric_contact, geometric_probabilities,
                          max_disagreement: float) -> tuple[np.ndarray, np.ndarray, float, bool]:
    """(contact [type, l], probabilities (3,), σ_l (m), whether the CPM's estimate was used) from
    the CPM's and the geometric estimator's [type, l] (m in the base frame) and probabilities.

    No contact by the geometric estimator: its estimate ([NONE, 0]). Contact by both with
    |l_CPM − l_geometric| <= `max_disagreement` (m): the CPM's contact, probabilities and σ_l.
    Otherwise the geometric estimate, its one-hot probabilities and σ_l NaN."""
    check_positive("cpm.max_disagreement", max_disagreement)
    learned = np.asarray(learned_contact, dtype=float)
    geometric = np.asarray(geometric_contact, dtype=float)
    for name, value in (("learned_contact", learned), ("geometric_contact", geometric)):
        if value.shape != (2,) or not np.all(np.isfinite(value)):
            raise ValueError(f"{name} must be two finite numbers [type, l], got {value.tolist()}")
    geometric_touches = int(geometric[0]) != ContactType.NONE
    learned_touches = int(learned[0]) != ContactType.NONE
    if geometric_touches and learned_touches and \
            abs(learned[1] - geometric[1]) <= max_disagreement:
        return learned.copy(), np.asarray(learned_probabilities, dtype=float).copy(), \
            float(learned_sigma), True
    return geometric.copy(), np.asarray(geometric_probabilities, dtype=float).copy(), \
        math.nan, False


class CrossCheckedContact(LeafSystem):
    """Chooses, at every evaluation, between the CPM's and the geometric estimator's contact
    (`cross_checked_contact`). It holds no state: its outputs are computed from the two
    estimators' state outputs, so it adds no delay.

    .. pydrake_system::

        name: CrossCheckedContact
        input_ports:
        - learned_contact
        - learned_probabilities
        - learned_sigma
        - geometric_contact
        - geometric_probabilities
        output_ports:
        - contact
        - contact_probabilities
        - contact_sigma
        - learned_used

    Input ports: the ContactPerceptionModule's `contact` ([type, l], l in the base frame R, m),
    `contact_probabilities` (none, point, line) and `contact_sigma` ([σ_l], m; NaN for a model
    without uncertainty); the GeometricContactEstimator's `contact` and `contact_probabilities`.
    Output ports: the chosen `contact`, `contact_probabilities` and `contact_sigma` (NaN where
    the geometric estimate is used), and `learned_used` ([1] where the CPM's estimate is used,
    else [0]).
    """

    def __init__(self, max_disagreement: float):
        LeafSystem.__init__(self)
        check_positive("cpm.max_disagreement", max_disagreement)
        self._max_disagreement = float(max_disagreement)
        self._learned = self.DeclareVectorInputPort("learned_contact", 2)
        self._learned_probabilities = self.DeclareVectorInputPort("learned_probabilities", 3)
        self._learned_sigma = self.DeclareVectorInputPort("learned_sigma", 1)
        self._geometric = self.DeclareVectorInputPort("geometric_contact", 2)
        self._geometric_probabilities = self.DeclareVectorInputPort("geometric_probabilities", 3)
        # the choice [type, l, 3 probabilities, σ_l, learned used], computed once per change of
        # the inputs and read by the four outputs
        self._choice = self.DeclareCacheEntry(
            "choice", ValueProducer(allocate=lambda: AbstractValue.Make(np.zeros(7)),
                                    calc=lambda context, value: value.set_value(
                                        self._choose(context))),
            {self.all_input_ports_ticket()})
        for name, size, part in (("contact", 2, slice(0, 2)),
                                 ("contact_probabilities", 3, slice(2, 5)),
                                 ("contact_sigma", 1, slice(5, 6)),
                                 ("learned_used", 1, slice(6, 7))):
            setattr(self, f"_{name}", self.DeclareVectorOutputPort(
                name, size, lambda context, out, part=part:
                out.SetFromVector(self._choice.Eval(context)[part]),
                {self._choice.ticket()}))

    def _choose(self, context) -> np.ndarray:
        contact, probabilities, sigma, used = cross_checked_contact(
            self._learned.Eval(context), self._learned_probabilities.Eval(context),
            self._learned_sigma.Eval(context)[0], self._geometric.Eval(context),
            self._geometric_probabilities.Eval(context), self._max_disagreement)
        return np.concatenate([contact, probabilities, [sigma, float(used)]])

    def get_contact_output_port(self):
        return self._contact

    def get_contact_probabilities_output_port(self):
        return self._contact_probabilities

    def get_contact_sigma_output_port(self):
        return self._contact_sigma

    def get_learned_used_output_port(self):
        return self._learned_used

    has_uncertainty = False
    """No σ_l where the geometric estimate is used, so no uncertainty-aware RPS."""
