# A procedural set the project generates: boxes, cylinders, spheres, capsules of graspable sizes.
name: primitives
loader: primitives
counts: {box: 4, cylinder: 4, sphere: 4, capsule: 4}
size_range: [0.04, 0.12]   # metres: box sides, diameters, lengths
generator_seed: 0          # the set is a function of this seed (not the run's seed)
units: m
scale: 1.0
min_extent: 0.005          # m: an object whose max extent (after units and scale) is outside
max_extent: 1.0            # [min_extent, max_extent] is refused (wrong units?)
select: null
max_objects: null
n_jobs: 1
surface_samples: 2048
sample_seed: 0
remesh_pitch: 0.002
allow_remesh: true
cache: true
cache_dir: null
sdf:
  pitch: 0.002
  resolution: null
  margin: 0.04
  max_nodes: 4000000
  band: 1.5
  smooth_gradient: 0.0
splits:
  train: ["*_0[0-2]"]
  unseen: ["*_03"]
