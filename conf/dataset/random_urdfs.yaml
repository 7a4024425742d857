# pybullet_data's random_urdfs/NNN/NNN.urdf (1000 procedural objects shipped with the pybullet
# wheel; the URDF's mesh scale 0.015 is applied -> ~6-15 cm). The default dataset: needs no download.
defaults:
  - /schema/dataset@_here_
  - _common
  - _self_

name: random_urdfs
loader: random_urdfs
root: null                 # null = the copy inside the installed pybullet_data package
units: m                   # metres after the URDF scale
max_objects: 24            # kept small so the quick pipeline stays fast; null = the whole split
# 000-899 train, 900-999 unseen (each capped by max_objects). 168 has NaN vertices: skipped.
splits:
  train: ["[0-8]??"]
  unseen: ["9??"]
