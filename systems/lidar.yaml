# The substitute robot: the LiDAR's proximity descriptor -> CPM -> RPS. The tactile skin is still
# simulated and logged (not wired) so each trial records the truth beside the estimate.
description: "LiDAR -> descriptor -> CPM -> RPS (skin logged as truth)"
contact_source: lidar
cpm:
  model_dir: ""      # empty: the model shipped with drake-push (models/cpm)
  warmup: none
