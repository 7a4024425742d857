# A procedural set the project generates: boxes, cylinders, spheres, capsules of graspable sizes.
defaults:
  - /schema/dataset_primitives@_here_
  - _common
  - _self_

name: primitives
loader: primitives
counts: {box: 4, cylinder: 4, sphere: 4, capsule: 4}
size_range: [0.04, 0.12]   # metres: box sides, diameters, lengths
generator_seed: 0          # the set is a function of this seed (not the run's seed)
units: m
splits:
  train: ["*_0[0-2]"]
  unseen: ["*_03"]
