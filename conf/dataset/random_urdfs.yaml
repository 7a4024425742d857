# pybullet_data's random_urdfs/NNN/NNN.urdf (1000 procedural objects shipped with the pybullet
# wheel; the URDF's mesh scale 0.015 is applied -> ~6-15 cm). The default dataset: needs no download.
name: random_urdfs
loader: random_urdfs
root: null                 # null = the copy inside the installed pybullet_data package
units: m                   # metres after the URDF scale
scale: 1.0                 # extra factor on top of the URDF's mesh scale
min_extent: 0.005          # m: an object whose max extent (after units and scale) is outside
max_extent: 1.0            # [min_extent, max_extent] is refused (wrong units?)
select: null
max_objects: 24            # kept small so the quick pipeline stays fast; null = the whole split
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
# 000-899 train, 900-999 unseen (each capped by max_objects). 168 has NaN vertices: skipped.
splits:
  train: ["[0-8]??"]
  unseen: ["9??"]
