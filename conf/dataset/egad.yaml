# EGAD! evaluation objects: <root>/egad_eval_set/*.obj, in millimetres (max extent ~100 mm).
# python -m fingan.objects dataset=egad dataset.root=../shared/datasets/egad
name: egad
loader: egad
root: null                 # required: the EGAD folder (holding egad_eval_set/)
units: mm                  # declared: EGAD meshes are millimetres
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
# The paper evaluates (the ablation, Table II) on EGAD objects the model never trained on.
splits:
  unseen: ["*"]
  train: []
