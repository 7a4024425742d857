# python -m fingan.evaluate method=multifingan checkpoint=outputs/<train run> [dataset=ycb dataset.root=../shared/datasets/ycb]
# python -m fingan.evaluate method=annealing [dataset=egad dataset.root=../shared/datasets/egad] [eval.split=unseen]
# python -m fingan.evaluate method=heuristic|untrained [...]   # the non-learned baselines (conf/method/)
# The paper's protocol (fingan.evaluation.protocol): per object 5 freshly rendered viewpoints x 110
# Multi-FinGAN grasps (sample, refine, close, score), or one annealing-planner run (75000 steps) with
# every candidate closed and scored; ranked by epsilon per (object, view); summary = per object the
# means of its 10 best grasps across views. Writes to the run folder:
#   grasps.parquet  one row per evaluated grasp: method, variant, dataset, split, object, view, rank
#                   (0 = best in its view), epsilon, volume (NaN unless grasp.volume_for), legacy_epsilon, interpenetration_cm3,
#                   n_contacts, class, pose_t, pose_r, q (closed), time_s, friction
#   summary.csv     per object: top-k means of epsilon, legacy_epsilon, interpenetration_cm3,
#                   n_contacts, time_s (mean per view), force_closure_rate
#   run.json        config, git revision, metrics (per-split means, failed/skipped objects, timings)
# and logs them to MLflow (tracking=none: off). time_s = wall time of producing one view's grasps
# (Multi-FinGAN) / all candidates (planner) from a loaded object, closing and scoring included.
defaults:
  - hand: bh280            # the planner's hand (Multi-FinGAN uses the checkpoint's)
  - dataset: random_urdfs
  - baseline: annealing    # the planner's settings (method=annealing)
  - grasp: default         # closing + scores: the same for both methods
  - render: default        # fallback when the checkpoint's training data is gone (method.render_from)
  - method: multifingan
  - eval: default
  - tracking: mlflow
  - /schema/refine_overrides@refine   # typed: the keys of conf/train.yaml's refine
  - ranking: default       # rank_by=execution's limits (conf/ranking/default.yaml)
  - _self_
  - profile: default

seed: 0
checkpoint: null     # method=multifingan: a training run folder or a .pt file (python -m fingan.train)
refine: {}           # method=multifingan: overrides of the checkpoint's refinement settings (e.g. refine.steps=32;
                     # null = the checkpoint's), the same key as in conf/train.yaml and conf/sample.yaml; the
                     # heuristic and untrained samplers take them over the defaults, the planner only refine.palm and
                     # refine.approach_travel
output_dir: null     # run folder when called in process (fingan.runtime.output_dir)

hydra:
  sweep:
    # one folder per override set, so re-running a sweep with a fixed hydra.sweep.dir skips the
    # jobs that finished with the same config (fingan.jobs.run_job)
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:   # paths and switches that do not name a job are left out of its folder name
        exclude_keys: [data.root, dataset.root, checkpoint, progress, tracking, output_dir]
