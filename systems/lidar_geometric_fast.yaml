# lidar_geometric_delivery.yaml (the model-free LiDAR robot) on the fast plant of
# tactile_fast.yaml (a 20 ms step and a rigid bumper) with the LiDAR's beams cast in closed form
# instead of rendered (sensors.lidar.backend; docs/index.md, "The LiDAR by ray casting"). Its
# loop ran at real-time factors 22 / 24 / 32 by CPU time (box / cylinder / non-uniform box,
# tcmalloc, idle machine) and it delivered paper-tt's 125 of 144 (the shipped file: 121) in
# 0.43x the trials' summed wall time. On the object family it delivers less: family-val 18 of
# 48 within 5 cm against lidar_geometric_delivery's 26 (docs/results/README.md).
description: "LiDAR (cast beams) -> proximity-vector ends -> geometric estimator (no model) -> RPS stopping 2.5 cm inside the target or at its closest approach, on a 20 ms plant with a rigid bumper"
contact_source: lidar
cpm:
  estimator: geometric
rps:
  stop:
    margin: 0.025
    closest_approach: true
sensors:
  lidar:
    backend: raycast
world:
  bumper_compliance: rigid
  plant:
    time_step: 0.02
