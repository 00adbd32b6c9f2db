# The tactile skin drives the RPS with two settings measured on the object family
# (docs/index.md, "Orbits on the family"): no lateral slide within 1 m of the target
# (rps.d_th, the paper's 0.5 m), and while realigning no turn toward a target on the other side
# of the heading from the contact (rps.realign_hold_opposed). The slides and that turn drag
# objects whose bumper friction holds them, round the target in a steady orbit. Chosen on
# family-val: 39/48 delivered against the paper law's 33/48; held out, family-test 34/48
# against 32/48, family-novel 40/48 against 40/48, and the paper's TT grid 140/144 against
# 139/144.
description: "Tactile skin -> RPS without lateral slides inside 1 m and without the realigning turn toward a target on the far side"
rps:
  d_th: 1.0
  realign_hold_opposed: true
