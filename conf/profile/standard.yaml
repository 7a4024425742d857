# @package _global_
# A real training scale on a 2-core CPU (issue 16): with dataset=ycb_random_urdfs (300 random_urdfs + the
# 30 shared YCB training objects), generation in <= 1 h on 2 cores (shardable: generate.shard=i/n) and
# training in <= 1 h (resumable in time boxes: train.epochs_per_run). Between quick (minutes) and the
# paper's budgets (profile=default, a cluster).
#   python -m fingan.generate dataset=ycb_random_urdfs dataset.parts.ycb.root=../shared/datasets/ycb profile=standard
#   python -m fingan.train dataset=ycb_random_urdfs profile=standard
profile_name: standard

# --- generate: class-seeded planner runs at 15x the quick budget, 16 views per object ----------------
# Measured on 11 objects (4 random_urdfs, 7 YCB), one process on a loaded 2-core machine: 10.3 s per
# object, 23 grasps per object (large_wrap 89, power_sphere 95, precision_grasp 40, precision_sphere 28,
# medium_wrap 4, pinch 1, small_wrap 0): 330 objects ~ 30 min with n_jobs=2. A third of this budget
# (2400 evaluations) gave 12 grasps per object at 3.5 s; neither fills small_wrap on these objects.
baseline:
  steps: 42000          # k0 + 12000 evaluations per class run: 48 chains x 250 steps (paper: 45000)
  n_chains: 48
  keep_best: 48
  collision:
    max_points: 512
render:
  n_views: 16           # paper: 100
  width: 128
  height: 128
generate:
  splits: [train]       # the unseen objects are evaluated on fresh renders, never trained on
  max_grasps_per_class: 30
  val_views: 2
  n_jobs: 2

# --- train: ~1 h on 2 cores ---------------------------------------------------------------------------
# With issue 16's levers against penetration, measured together (not one by one): the hand starts at
# the first contact along r0, L_int is a barrier on the depth, L_cont a per-class per-finger soft-min,
# a quarter of each batch has a test-time (uniform) r0, the critic sees the image, and the checkpoint
# kept is the best validation top-10 eps under the execution ranking. Trained on ycb_random_urdfs:
# 10 epochs in 3 min on one thread alone (~40 min for 120); the selected epoch was 40. Unseen, execution
# ranking, top-10 eps: EGAD 0.286 (heuristic 0.266, planner 0.101; 13 of 14 objects above the heuristic),
# random_urdfs 0.226 (heuristic 0.220, planner 0.036); reports/shared.
train:
  epochs: 120
  lr_decay_epochs: 60
  lr: 5.0e-4
  batch_size: 64
  n_critic: 2
  max_steps_per_epoch: 40
  checkpoint_every: 10
  t_init: first_contact
  uniform_r0_fraction: 0.25
loss:
  int_form: barrier
  cont_form: softmin
refine:
  palm: retreat         # a palm inside the object backs out to first contact (test time: validation, evaluate)
model:
  critic:
    condition_on_image: true
val:
  every: 20
  n_views: 8
  grasps_per_view: 40
  top_k: 10
  select: execution

# --- evaluate: the paper's views and grasps on the unseen objects -----------------------------------
eval:
  n_views: 5
  grasps_per_view: 110
  threads: 1
