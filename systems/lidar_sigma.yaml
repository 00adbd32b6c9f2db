# The LiDAR robot that knows how sure it is. Its CPM is models/cpm_dagger_sigma: cpm_dagger's
# training data (the skin's pushes and the robot's own, DAgger) and its CTE, with a
# heteroscedastic CLE whose variance head gives σ_l, the standard deviation (m) of the contact
# location (models/README.md, "In the loop"). The RPS stops when the estimated distance plus
# k_sigma·σ_l is under the paper's 5 cm (rps.uncertainty), inside 5 cm at the estimate's
# closest approach, or after stall_time s inside 5 cm without progress (rps.stop); it slows
# above slow_sigma and holds above hold_sigma or on a non-finite σ_l. The model's σ_l is
# calibrated (uncertainty.sigma_scale 0.7501, `drake-push calibrate` on paper-val); the three
# σ settings are the measured rule's 1.0, 0.05 m and 0.15 m on the uncalibrated σ, carried over
# (k / 0.7501, thresholds × 0.7501), so the stop margin in metres is the one measured.
# Measured on paper-nt: 90.3 % delivered by the true contact point, 100 % by the paper's
# verdict, push time 1.08 times the skin's; on paper-tt 86.1 % and 95.8 % (docs/index.md,
# "Delivering the object"). lidar_delivery delivers more (94.4 / 93.1 %) in more time.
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
    k_sigma: 1.3332110
    slow_sigma: 0.0375034
    hold_sigma: 0.1125103
