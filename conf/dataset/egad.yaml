# EGAD! evaluation objects: <root>/egad_eval_set/*.obj, in millimetres (max extent ~100 mm).
# python -m fingan.objects dataset=egad dataset.root=../shared/datasets/egad
defaults:
  - /schema/dataset@_here_
  - _common
  - _self_

name: egad
loader: egad
root: null                 # required: the EGAD folder (holding egad_eval_set/)
units: mm                  # declared: EGAD meshes are millimetres
# The paper evaluates (the ablation, Table II) on EGAD objects the model never trained on.
splits:
  unseen: ["*"]
  train: []
