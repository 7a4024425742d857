# python -m fingan.experiment [loss=no_int] [seed=1] [profile=quick] [data.root=<generated dataset>]
# One job = train Multi-FinGAN (conf/train.yaml, everything the trainer reads) into <run>/train, then
# evaluate that checkpoint (method, eval: conf/evaluate.yaml's protocol) into <run>/evaluate.
# Each stage is a fingan.jobs.run_job: a re-run skips finished stages, resumes an interrupted training
# (resume from <run>/train/checkpoints/last.pt) and reuses finished evaluation objects.
# The loss ablation runs it as a sweep: python -m fingan.experiment --multirun --config-dir sweeps --config-name loss_ablation
# (`python -m fingan.train` with the same sweep file trains only: the evaluation keys are ignored there.)
defaults:
  - method: multifingan     # before `train`, so the profile (inside train's defaults) overrides eval keys
  - eval: default
  - baseline: annealing
  - render: default
  - train
  - _self_

checkpoint: null           # set by the job to <run>/train
experiment:
  evaluate: true           # false: train only

hydra:
  sweep:
    subdir: ${hydra.job.override_dirname}
  job:
    config:
      override_dirname:   # paths and switches that do not name a job are left out of its folder name
        exclude_keys: [data.root, dataset.root, checkpoint, progress, tracking, output_dir]
