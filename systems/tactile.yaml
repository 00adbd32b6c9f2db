# The original robot: the tactile skin on the bumper drives the Reactive Pushing Strategy.
# Every key is a field of drake_push.experiments.system.SystemConfig; omitted keys keep their
# defaults, unknown keys are errors. Per-trial choices (object, friction, target) are set by the
# trial runner or the CLI on top of this file.
description: "Tactile skin -> RPS (the paper's contact-sensor baseline)"
contact_source: tactile
world:
  plant:
    time_step: 0.01
    discrete_contact_approximation: lagged
    contact_model: hydroelastic_with_fallback
  object: box
  friction: {object_ground: 0.30, object_robot: 0.35}
  placement: {gap: 0.01, lateral: 0.0, yaw_deg: 0.0}
  base_damping_linear: 2.0e+4
  base_damping_angular: 2.0e+3
omni_base:
  max_linear_speed: 0.05
  max_angular_speed: 0.15
tactile:
  period: 0.1
  point_width: 0.05
  taxel_size: 0.05
  taxel_threshold: 1.0
rps:
  k_v: 0.1
  eta: 10.0
  zeta: 0.0
  beta: 0.12
  k: 60.0
  k_h: 1.0
  curvature_length: 0.2
  d_th: 0.5
  l_cr: 0.24
  l_mr: 0.18
  a_r_max: 10.0
  d_succ: 0.05
  approach_speed: 0.01
  creep_speed: 0.01
  contact_x: 0.30
  realignment: true
  adaptive: true
  control_period: 0.1
trial:
  max_time: 300.0
  max_contact_lost: 150.0
  success_distance: 0.05
  record_period: 0.1
