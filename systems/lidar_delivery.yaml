# The LiDAR robot that delivers the object. Its CPM is models/cpm_dagger, the paper's CPM trained
# again on the robot's own pushes (two DAgger rounds of `drake-push dagger`, models/README.md);
# the RPS stops on the estimate only when it is 2.5 cm inside the paper's 5 cm (rps.stop.margin)
# or, inside 5 cm, once the estimate has passed its closest approach (rps.stop.closest_approach);
# 1 cm inside while the CPM says the contact is a point (rps.stop.point_margin): in the loop it
# places the cylinder's contact to about 0.5 cm and the boxes' lines to 3.5-6.4 cm (l RMSE on
# paper-nt), so only a line needs 2.5 cm.
# On the paper objects that costs no delivery; on new shapes it does (family-test 14 against 17
# of 48), and `--override rps.stop.point_margin=null` gives one margin for every type.
# The heading error is measured to a point 10 cm beyond the target (rps.heading_lookahead): at a
# few cm out the paper's law turns the robot by atan(e/‖d‖) on an estimate error e, which pivoted
# the box off the bumper in the pushes that timed out 4.8-6.1 cm from their targets (0.1 m chosen
# on paper-val: 36/36 delivered, against 34/36 without it, 35/36 with 0.2 m, 28/36 with 0.4 m).
# Within 0.15 m of the target it does not realign (rps.realign_min_distance, as the skin's
# tactile_family): near it, the realigning slide drags a cylinder off the line to the target and
# the turn after it sweeps it back to the bumper's end, so the push circles until its time runs
# out. Chosen on paper-near-val (targets 1.25 m away; docs/index.md, "Realigning near the
# target"): by the paper's verdict 47/48 against 41/48 without it, by the true contact 35/48 both.
# A stop at exactly 5 cm by the estimate leaves the true contact point sqrt(5² + e²) cm away for a
# lateral error e of the estimate (docs/index.md, "Delivering the object").
description: "LiDAR -> descriptor -> CPM trained on its own pushes -> RPS heading 10 cm beyond the target, no realignment within 15 cm of it, stopping 2.5 cm (a point contact: 1 cm) inside it or at its closest approach"
contact_source: lidar
cpm:
  model_dir: cpm_dagger
rps:
  heading_lookahead: 0.1
  realign_min_distance: 0.15
  stop:
    margin: 0.025
    point_margin: 0.01
    closest_approach: true
