# The tactile skin and the paper's RPS on a cheaper plant: a 20 ms step and a rigid bumper
# (docs/index.md, "Models and settings"). Together they take the plant 0.45-0.52x and the loop
# 0.38-0.62x the CPU time of the same rigid bumper at 10 ms; with tcmalloc the loop ran at
# real-time factors 46 / 27 / 52 by CPU time (box / cylinder / non-uniform box) on an idle
# machine. The skin delivers paper-tt as at the defaults (140 against 139 of 144). A CPM trained
# on the default plant has not been tried on it: for the LiDAR and the RGB-D camera the
# defaults stay.
description: "Tactile skin -> RPS on a 20 ms plant with a rigid bumper (the fast plant)"
world:
  bumper_compliance: rigid
  plant:
    time_step: 0.02
