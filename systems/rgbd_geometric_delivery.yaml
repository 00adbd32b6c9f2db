# The model-free robot with the RGB-D camera: the geometric estimator (no model; the same rule
# with its default parameters as in lidar_geometric_delivery.yaml) reads the RGB-D path's
# proximity-vector ends (the nearest edge point of the segmented object per 5 cm column), and
# the RPS stops 2.5 cm inside the target or, inside 5 cm, at the estimate's closest approach
# (docs/index.md, "The geometric estimator").
description: "RGB-D -> edge proximity ends -> geometric estimator (no model) -> RPS stopping 2.5 cm inside the target or at its closest approach"
contact_source: rgbd
cpm:
  estimator: geometric
rps:
  stop:
    margin: 0.025
    closest_approach: true
