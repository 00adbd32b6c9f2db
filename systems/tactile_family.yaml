# The tactile skin drives the RPS with three settings measured on the object family
# (docs/index.md, "Orbits on the family" and "Realigning near the target"): no lateral slide
# within 1 m of the target (rps.d_th, the paper's 0.5 m); while realigning, no turn toward a
# target on the other side of the heading from the contact (rps.realign_hold_opposed); and no
# realignment within 0.15 m of the target (rps.realign_min_distance). The slides and that turn
# drag objects whose bumper friction holds them round the target in a steady orbit; a
# realigning slide a few cm out drags a round object off the line to the target.
# Chosen on family-val: 42/48 delivered against the paper law's 33/48 (39/48 without the
# third setting). Held out: see docs/index.md.
description: "Tactile skin -> RPS without lateral slides inside 1 m, without the realigning turn toward a target on the far side, and without realignment inside 0.15 m"
rps:
  d_th: 1.0
  realign_hold_opposed: true
  realign_min_distance: 0.15
