# DexGraspBench / D(R,O)-style test: gravity off; after the BH8-280 close command, push the held
# object with force_scale x its weight along +x, -x, +y, -y, +z, -z of the object frame, each for
# `duration` s from the same closed state. A direction is resisted when the object's pose in the palm
# frame stays within max_translation / max_rotation; the grasp succeeds when all six are resisted
# (sim_n_resisted counts them, sim_resist_px ... sim_resist_nz record each). Other keys as lift_rotate.
defaults:
  - lift_rotate
  - _self_

name: disturbance
protocol: disturbance
disturbance:
  force_scale: 1.0           # x object weight (m g)
  duration: 0.5              # s per direction
  max_translation: 0.02      # m
  max_rotation: 0.35         # rad (20 deg)
