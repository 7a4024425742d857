# python -m fingan.sample checkpoint=outputs/<train run> object=<name> [views=val|train|all|[0,3]] [n=110]
# python -m fingan.sample checkpoint=... image=view.npz mesh=object.obj   (npz: rgb, depth, mask, K, T_world_camera)
# Samples n grasps per view with a trained Multi-FinGAN (fingan.model.sampling): encode, classify,
# generate, refine, close and score (fingan.grasp.evaluate_grasps), ranked by epsilon per view.
# Writes grasps.parquet (docs/conventions.md columns, method=multifingan), best_grasps.png, run.json.
defaults:
  - /schema/sample@_here_   # typed, the whole file: fingan.schemas.SampleConfig (refine: the keys of conf/train.yaml's refine)
  - grasp: default
  - ranking: default       # rank_by=execution's limits (conf/ranking/default.yaml)
  - _self_
  - profile: default

seed: 0
checkpoint: null     # training run folder or .pt file (required); the hand and refinement come from it
object: null         # an object of the checkpoint's dataset ...
views: val           # ... its views: val (held out) | train | all | a list of view indices
max_views: 5         # the paper: 5 viewpoints per object
data:
  root: null         # null = the dataset folder the checkpoint was trained on
image: null          # ... or an RGB-D view .npz (rgb, depth, mask, K, T_world_camera; world = mesh frame)
mesh: null           #     with the object's mesh file
mesh_units: auto
n: 110               # grasps per view (the paper: 110)
class_choice: null   # null = the model's (random among valid classes) | random | most_likely
refine: {}           # overrides of the checkpoint's refinement settings (e.g. refine.steps=32; null = the checkpoint's)
rank_by: epsilon     # epsilon | execution (only grasps within ranking.max_penetration_mm get a rank) | legacy_epsilon
picture_top_k: 4     # grasps drawn in best_grasps.png
threads: 1           # torch threads (1: fastest on 2 cores, the epsilon hull worker takes the other; null = torch's default)
output_dir: null     # run folder when called in process (fingan.runtime.output_dir)
