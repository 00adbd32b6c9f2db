"""`ContactDistanceMonitor`: the true contact point's distance to the target, sampled exactly
when the controller updates."""

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_push.control.rps import RpsParams, contact_distance


class ContactDistanceMonitor(LeafSystem):
    """The true contact point's distance to the target, evaluated at the controller's update
    instants from the same inputs, so a trial's verdict and the controller's stop agree.

    .. pydrake_system::

        name: ContactDistanceMonitor
        input_ports:
        - contact
        - base_pose
        - target
        output_ports:
        - distance

    Input ports: contact ([type, l]: the true contact from the skin, l in the base frame R, m),
    base_pose (world [x, y, θ], m, m, rad), target (world [x, y], m). Output port (state):
    distance (m; NaN while there is no contact).
    """

    def __init__(self, params: RpsParams):
        super().__init__()
        self._params = params
        self._contact_input_port = self.DeclareVectorInputPort("contact", 2)
        self._base_pose_input_port = self.DeclareVectorInputPort("base_pose", 3)
        self._target_input_port = self.DeclareVectorInputPort("target", 2)
        state = self.DeclareDiscreteState(np.array([np.nan]))
        self._distance_output_port = self.DeclareStateOutputPort("distance", state)
        self.DeclarePeriodicDiscreteUpdateEvent(params.control_period, 0.0, self._update)

    def get_contact_input_port(self):
        return self._contact_input_port

    def get_base_pose_input_port(self):
        return self._base_pose_input_port

    def get_target_input_port(self):
        return self._target_input_port

    def get_distance_output_port(self):
        return self._distance_output_port

    def _update(self, context, discrete_state):
        contact_type, l = self._contact_input_port.Eval(context)
        distance = np.nan
        if contact_type > 0:
            distance = contact_distance(self._base_pose_input_port.Eval(context), l,
                                        self._target_input_port.Eval(context), self._params)[1]
        discrete_state.set_value(0, [distance])
