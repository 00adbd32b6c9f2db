# The model-free robot that delivers: the geometric estimator (no model, no training shapes;
# drake_push.perception.geometric) reads the LiDAR's proximity-vector ends, the columns within
# 2 cm of the bumper face and 5 mm of the nearest (the estimator's defaults), with the paper's
# 5 cm rule; the RPS stops 2.5 cm inside the target or, inside 5 cm, at the estimate's
# closest approach (lidar_delivery.yaml's stop without its point margin). On objects nobody
# trained on it delivers more than the shipped CPMs
# (docs/index.md, "The geometric estimator").
description: "LiDAR -> proximity-vector ends -> geometric estimator (no model) -> RPS stopping 2.5 cm inside the target or at its closest approach"
contact_source: lidar
cpm:
  estimator: geometric
rps:
  stop:
    margin: 0.025
    closest_approach: true
