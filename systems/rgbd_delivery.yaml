# The RGB-D robot that delivers the object: the paper's RGB-D substitute (the LiDAR-trained
# models/cpm behind the camera's edge descriptor, no retraining) with lidar_delivery's stop but
# one margin for every contact type (the point margin is not measured behind this descriptor):
# 2.5 cm inside the paper's 5 cm (rps.stop.margin) or, inside 5 cm, once the estimate has
# passed its closest approach (rps.stop.closest_approach). Measured on paper-nt: 88.9 %
# delivered by the true contact point, 100 % by the paper's verdict (docs/index.md,
# "Delivering the object"). cpm_dagger stays out: it is worse behind this descriptor.
description: "RGB-D -> edge descriptor -> CPM (LiDAR-trained) -> RPS stopping 2.5 cm inside the target or at its closest approach"
contact_source: rgbd
rps:
  stop:
    margin: 0.025
    closest_approach: true
