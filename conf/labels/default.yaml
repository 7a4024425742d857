# Grasp-type rules (fingan.data.class_rules). A closed grasp gets class c when it satisfies every
# condition of c's rule; the planner is seeded from c's preshape when labelling.
# Spread bands (rad): parallel ~0 (fingers 1, 2 beside each other, opposing finger 3),
# sphere ~pi/3 (three fingers 120 deg apart), pinch ~pi (fingers 1 and 2 opposing).
defaults:
  - /schema/labels@_here_
  - _self_

spread_bands:
  parallel: [0.0, 0.45]
  sphere: [0.7, 1.45]
  pinch: [2.6, 3.1416]
# Width of the grasped part across the fingers (m): separates small / medium / large wraps.
wrap_width: [0.045, 0.085]
min_fingers_wrap: 2
rules:
  small_wrap:       {spread: parallel, palm: true,  fingertips_only: false, width: small}
  medium_wrap:      {spread: parallel, palm: true,  fingertips_only: false, width: medium}
  large_wrap:       {spread: parallel, palm: true,  fingertips_only: false, width: large}
  power_sphere:     {spread: sphere,   palm: true,  fingertips_only: false, fingers: [0, 1, 2]}
  precision_sphere: {spread: sphere,   palm: false, fingertips_only: true,  fingers: [0, 1, 2]}
  precision_grasp:  {spread: parallel, palm: false, fingertips_only: true,  fingers: [2]}
  pinch_grasp:      {spread: pinch,    palm: false, fingertips_only: true,  fingers: [0, 1]}
# Preshapes the planner is seeded from: spread (rad), finger flexion (rad, proximal joints),
# and palm standoff from the object's surface (m).
preshapes:
  small_wrap:       {spread: 0.0,  flexion: 0.6, standoff: 0.005}
  medium_wrap:      {spread: 0.0,  flexion: 0.4, standoff: 0.005}
  large_wrap:       {spread: 0.0,  flexion: 0.2, standoff: 0.005}
  power_sphere:     {spread: 1.05, flexion: 0.4, standoff: 0.005}
  precision_sphere: {spread: 1.05, flexion: 0.5, standoff: 0.04}
  precision_grasp:  {spread: 0.0,  flexion: 0.5, standoff: 0.04}
  pinch_grasp:      {spread: 3.1,  flexion: 0.6, standoff: 0.04}
