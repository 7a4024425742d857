# python -m fingan.train [profile=quick] [loss=no_int] [encoder=resnet50 encoder.weights=...] [data.root=...]
# Trains Multi-FinGAN (fingan.model.training) on a generated dataset (python -m fingan.generate):
# WGAN-GP with the refinement layer and the geometric losses; checkpoints in <run>/checkpoints/last.pt,
# per-epoch losses and validation metrics to MLflow (tracking=none: off) and run.json.
# Ablation sweep: python -m fingan.train -m 'loss=glob(*)' hydra.sweep.dir=outputs/ablation
defaults:
  - hand: bh280
  - dataset: random_urdfs
  - grasp: default
  - model: multifingan
  - encoder: small
  - loss: default
  - ranking: default       # the execution ranking's limits (validation, val.select=execution)
  - tracking: mlflow
  - /schema/train@train     # typed nodes of this file (fingan.schemas)
  - /schema/refine@refine
  - /schema/val@val
  - /schema/data@data
  - _self_
  - profile: default

seed: 0
resume: null         # null | true (<output dir>/checkpoints/last.pt) | path to a checkpoint or run folder
resume_force: false  # true: resume although the checkpoint was trained with another model/encoder/loss config
progress: true       # tqdm bar over epochs
output_dir: null     # run folder when called in process (fingan.runtime.output_dir)

hydra:
  sweep:
    # one folder per override set (not Hydra's job number), so two sweeps into one hydra.sweep.dir never
    # share a folder, and re-running a sweep with resume=true continues each job in its own folder
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:   # paths and switches that do not name a job are left out of its folder name
        exclude_keys: [data.root, dataset.root, progress, tracking, output_dir, resume, train.threads,
          train.epochs_per_run]

data:
  root: null         # generated dataset folder; null = newest data/cache/datasets/<dataset.name>-*
  config_hash: null  # with root null: pick the cache folder with this hash
  split: train       # the manifest split trained on (held-out views of it validate)
  val_views: null    # held-out views per object; null = the manifest's generation config (val_views)
  max_objects: null  # cap on the objects (smoke runs)

train:               # the paper's optimisation (Lundell et al. 2021; betas from the released code)
  epochs: 800
  lr_decay_epochs: 400   # linear decay to 0 over the last 400 epochs
  lr: 1.0e-4
  lr_critic: null        # null = lr
  betas: [0.5, 0.999]
  batch_size: 100
  n_critic: 5            # the generator is updated once every 5 critic steps
  max_steps_per_epoch: null  # cap on iterations per epoch (an epoch = one pass over the training grasps)
  epochs_per_run: null   # stop after this many epochs in this invocation (time-boxed jobs; resume=true goes on)
  checkpoint_every: 10   # epochs between checkpoints (always at the end)
  critic_real_q: refined # the critic's real joints: refined (re-closed by the refinement layer like the
                         # generated ones) | raw (the dataset's closed joints)
  t_init: approach       # generator's initial translation t_init: approach (palm centre at the object's max radius along r0's
                         # approach, facing the centre) | center (the paper: the object centre) | metres |
                         # first_contact (where the open hand first touches along r0's approach, the heuristic's search)
  uniform_r0_fraction: 0.0  # fraction of each batch given a uniform r0 (as at test time) that only the geometric
                         # losses see (not the critic, not L_disc); 0 = the paper (GT + noise everywhere)
  device: cpu
  threads: null          # torch threads; null = torch's default

refine:              # the finger refinement layer (fingan.model.refinement)
  offset: 0.005      # m: epsilon, a closing finger stops this far short of the surface
  t_d: 0.010         # m: contact threshold: a finger that touches ends with clearance in (offset, t_d]
  steps: 16          # candidate angles per joint sweep (fingan.grasp.close_fingers)
  bisect: 5          # bisection steps at the first touching candidate
  sample_spacing: 0.005
  start: open        # open: open the fingers, then close (real hand / autoGrasp); coarse: sweep from q_r (paper text)
  palm: keep         # keep (the paper) | retreat: at test time (sampling, validation, evaluation), a palm whose open hand
                     # is inside the object backs out along its approach to first contact before the fingers close |
                     # contact: every open hand moves along its approach to first contact, forward or back
  approach_travel: 0.1  # m: palm=contact moves a clear hand forward at most this far

val:                 # held-out views of the training objects
  every: 10          # epochs between validations (and at the end); 0 = never
  at_start: true     # also validate the untrained model (epoch 0 in the history)
  n_views: 8         # views that sample grasps (classification uses every held-out view)
  grasps_per_view: 20
  top_k: 10          # mean epsilon of the k best closed grasps per view
  select: last       # last (the paper) | execution: also keep checkpoints/best.pt, the validation with the best
                     # top-k epsilon under the execution ranking (penetration within ranking.max_penetration_mm)
