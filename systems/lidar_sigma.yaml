# The LiDAR robot that knows how sure it is. Its CPM is models/cpm_dagger_sigma: cpm_dagger's
# training data (the skin's pushes and the robot's own, DAgger) and its CTE, with a
# heteroscedastic CLE whose variance head gives σ_l, the standard deviation (m) of the contact
# location (models/README.md, "In the loop"). The RPS stops when the estimated distance plus
# k_sigma·σ_l is under the paper's 5 cm (rps.uncertainty), inside 5 cm at the estimate's
# closest approach, or after stall_time s inside 5 cm without progress (rps.stop); it slows
# above slow_sigma and holds above hold_sigma or on a non-finite σ_l. The model's σ_l is
# calibrated by contact type on this system's own validation pushes (`drake-push calibrate
# --by-type` on paper-val + paper-near-val, models/README.md: uncertainty.sigma_scale_by_type
# 0.6027 where the CTE reads a line, 0.8924 where it reads a point). The σ settings are the
# measured rule's k 1.0, 0.05 m and 0.15 m on the uncalibrated σ, carried over by each type's
# factor (k / f, thresholds × f; a point's under rps.uncertainty.point), so the stop margin in
# metres and the pushes are those of the rule as measured.
# Measured on paper-nt: 90.3 % delivered by the true contact point, 100 % by the paper's
# verdict, push time 1.08 times the skin's, σ_l in the loop 72.2 / 89.9 % within 1σ / 2σ; on
# paper-tt 86.1 % and 95.8 %, 1.15 times, 71.5 / 90.9 % (docs/index.md, "Delivering the
# object"). lidar_delivery delivers more (98.6 / 91.0 %) in about the same time (1.11 / 1.12).
description: "LiDAR -> descriptor -> CPM with sigma_l trained on its own pushes -> RPS stopping on distance + sigma, at the closest approach or on a stall"
contact_source: lidar
cpm:
  model_dir: cpm_dagger_sigma
rps:
  stop:
    closest_approach: true
    stall_time: 10.0
  uncertainty:
    enabled: true
    k_sigma: 1.6591058
    slow_sigma: 0.0301367
    hold_sigma: 0.0904102
    point:
      k_sigma: 1.1205704
      slow_sigma: 0.0446201
      hold_sigma: 0.1338604
