# @package _global_
# Seconds: the in-process tests.
profile_name: tiny

# --- planner / plan / generate (fingan.baseline, fingan.plan, fingan.generate) -----------------
baseline:
  steps: 30032          # k0 + 32 evaluations: 8 chains x 4
  n_chains: 8
  keep_best: 8
  collision:
    max_points: 512
render:
  n_views: 2
  width: 64
  height: 64
generate:
  splits: [train, unseen]
  max_objects: {train: 1, unseen: 1}
  classes: [large_wrap, power_sphere, precision_grasp]
  max_grasps_per_class: 10
  val_views: 1
  n_jobs: 1
  progress: false

# --- train (fingan.train; fingan.model.training): two steps --------------------------------
train:
  epochs: 2
  lr_decay_epochs: 1
  batch_size: 4
  n_critic: 1
  max_steps_per_epoch: 1
  checkpoint_every: 1
  threads: 1
refine:
  steps: 8
  bisect: 4
val:
  every: 2
  n_views: 1
  grasps_per_view: 3
  top_k: 2

# --- evaluate (fingan.evaluate, fingan.pipeline) -------------------------------------------
eval:
  max_objects: {train: 1, unseen: 1}
  n_views: 1
  grasps_per_view: 4
  top_k: 2
  threads: 1

# --- complete (fingan.complete; fingan.perception.cnn): a few views, two epochs -----------------
complete:
  views: 2
  epochs: 2
  batch_size: 2
  datasets: [random_urdfs]
train_data:
  random_urdfs:
    max_objects: 2

# --- pick (fingan.pick; fingan.evaluation.pick): a few grasps, one figure ----------------------
pick:
  grasps: 4
  figures: 1
