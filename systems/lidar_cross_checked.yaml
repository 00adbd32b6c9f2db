# The LiDAR CPM cross-checked by the model-free geometric estimator (drake_push.perception.
# cross_check): the geometric estimator decides whether there is contact; the CPM
# (models/cpm_dagger, as lidar_delivery.yaml) places it where its l lies within
# cpm.max_disagreement (its default, 5 cm) of the geometric estimator's, elsewhere the geometric
# estimate drives. The RPS stops 2.5 cm inside the target or, inside 5 cm, at the estimate's
# closest approach: lidar_delivery.yaml's stop without its point margin (docs/index.md, "The CPM
# cross-checked").
description: "LiDAR -> CPM (cpm_dagger) cross-checked by the geometric estimator -> RPS stopping 2.5 cm inside the target or at its closest approach"
contact_source: lidar
cpm:
  model_dir: cpm_dagger
  estimator: cross_checked
rps:
  stop:
    margin: 0.025
    closest_approach: true
