"""The omnidirectional base: a base-frame twist becomes velocity commands for the in-plant
PD actuators of the x, y and yaw joints."""


import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem


@dataclass
class OmniBaseConfig:
    """Velocity limits of the base (the RPS paper's: 0.05 m/s, 0.15 rad/s).

    Convention: the linear limit bounds the norm ‖(v_x, v_y)‖; when either limit is exceeded the
    whole twist is scaled by one factor, so the direction of travel and the path's curvature
    ω/‖v‖ are those the controller asked for.
    """

    max_linear_speed: float = 0.05
    max_angular_speed: float = 0.15

    def validate(self) -> None:
        for name in ("max_linear_speed", "max_angular_speed"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"omni_base.{name} must be a positive number, got {value!r}")


def limit_twist(twist: np.ndarray, config: OmniBaseConfig) -> np.ndarray:
    """`twist` [v_x, v_y, ω] scaled uniformly into the limits of `config`."""
    twist = np.asarray(twist, dtype=float)
    linear = math.hypot(twist[0], twist[1])
    scale = 1.0
    if linear > config.max_linear_speed:
        scale = config.max_linear_speed / linear
    if abs(twist[2]) * scale > config.max_angular_speed:
        scale = config.max_angular_speed / abs(twist[2])
    return twist * scale


def joint_velocities(twist_R: np.ndarray, theta: float) -> np.ndarray:
    """Joint velocities [ẋ, ẏ, θ̇] of the base for a base-frame twist at yaw `theta`."""
    c, s = math.cos(theta), math.sin(theta)
    v_x, v_y, omega = twist_R
    return np.array([c * v_x - s * v_y, s * v_x + c * v_y, omega])


class OmniBase(LeafSystem):
    """Turns the commanded twist into the desired state of the base's PD actuators.

    Input ports:
      twist: base-frame [v_x, v_y, ω] (m/s, m/s, rad/s).
      base_pose: [x, y, θ] of the base in the world (m, m, rad).
    Output ports:
      desired_state: [x, y, θ, ẋ, ẏ, θ̇] for `plant.get_desired_state_input_port(base)`; the
        position part is unused (the actuators have kp = 0) and set to the current pose.
      limited_twist: the twist after the velocity limits (base frame).
    """

    def __init__(self, config: OmniBaseConfig = OmniBaseConfig()):
        super().__init__()
        config.validate()
        self._config = config
        self.twist_input_port = self.DeclareVectorInputPort("twist", 3)
        self.base_pose_input_port = self.DeclareVectorInputPort("base_pose", 3)
        self.desired_state_output_port = self.DeclareVectorOutputPort(
            "desired_state", 6, self._calc_desired_state)
        self.limited_twist_output_port = self.DeclareVectorOutputPort(
            "limited_twist", 3, self._calc_limited_twist,
            prerequisites_of_calc={self.twist_input_port.ticket()})

    def _calc_limited_twist(self, context, output):
        output.SetFromVector(limit_twist(self.twist_input_port.Eval(context), self._config))

    def _calc_desired_state(self, context, output):
        pose = self.base_pose_input_port.Eval(context)
        twist = limit_twist(self.twist_input_port.Eval(context), self._config)
        output.SetFromVector(np.concatenate([pose, joint_velocities(twist, pose[2])]))
