# The baseline without learning: the LiDAR's proximity-vector ends (the descriptor before its
# norm) read by the geometric estimator, the columns nearest the bumper face with the paper's
# 5 cm rule (drake_push.perception.geometric), drive the RPS with the paper's stop; the skin is
# logged as the truth. lidar_geometric_delivery.yaml adds the delivery stop.
description: "LiDAR -> proximity-vector ends -> geometric estimator (no model) -> RPS (skin logged as truth)"
contact_source: lidar
cpm:
  estimator: geometric
