# @package _global_
# A real training scale on a 2-core CPU (issue 16): with dataset=ycb_random_urdfs (300 random_urdfs + the
# 30 shared YCB training objects), generation in <= 1 h on 2 cores (shardable: generate.shard=i/n) and
# training in <= 1 h (resumable in time boxes: train.epochs_per_run). Between quick (minutes) and the
# paper's budgets (profile=default, a cluster).
#   python -m fingan.generate dataset=ycb_random_urdfs dataset.parts.ycb.root=../shared/datasets/ycb profile=standard
#   python -m fingan.train dataset=ycb_random_urdfs profile=standard
profile_name: standard

# --- generate: class-seeded planner runs at 15x the quick budget, 16 views per object ----------------
# Measured with dataset=ycb_random_urdfs, n_jobs=2, an empty cache (SDFs built too), the 2-core machine
# shared with 1-2 other jobs most of the time: 330 objects (5 unusable, skipped) in 3015 s, 5781 grasps
# (large_wrap 2183, power_sphere 2316, precision_grasp 607, precision_sphere 498, medium_wrap 133,
# pinch 39, small_wrap 5), the same dataset to the grasp as an earlier n_jobs=1 run. small_wrap stays
# nearly empty on these objects at any budget tried.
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
# kept is the best validation top-10 eps under the execution ranking, sampled as the reports evaluate:
# every open hand moved to first contact (refine.palm=contact), 64 held-out views (one per object) x 55
# grasps every 10 epochs (8 x 40 with refine.palm=retreat swung by up to 0.04 eps between validations).
# Measured (issue 16; generation 2512 s for 320 objects + 10 reused, the 5781 grasps of the table above):
# training 3365 s alone with train.threads=2 (21-23 s per epoch, 21-37 s per validation); it selected
# epoch 20; validation top-10 eps 0.137 at epoch 0 and 0.136-0.145 at every later one. Unseen objects,
# execution ranking, top-10 eps (reports/shared): EGAD 0.278 (heuristic 0.266, untrained 0.268,
# planner 0.238; above the heuristic on 11 of 14, p = 1.5e-03), random_urdfs 0.227 (heuristic 0.218,
# untrained 0.221, planner 0.158; 18 of 23, p = 6.4e-04). Earlier trainings (validation 8 x 40 with
# retreat): EGAD 0.281, 0.277, 0.286, 0.279, 0.285; random_urdfs 0.225, 0.226, 0.234, 0.224, 0.227.
# The margin over the heuristic is 0.01-0.02 eps: p <= 0.001 on EGAD in 3 of 6 trainings, on
# random_urdfs in 2 of 6.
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
  palm: contact         # every open hand moved along its approach to first contact (validation, evaluate)
model:
  critic:
    condition_on_image: true
val:
  every: 10
  n_views: 64
  grasps_per_view: 55
  top_k: 10
  select: execution

# --- evaluate: the paper's views and grasps on the unseen objects -----------------------------------
eval:
  n_views: 5
  grasps_per_view: 110
  threads: 1
