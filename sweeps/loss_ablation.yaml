# Table II: the loss ablation. Each job trains Multi-FinGAN with one loss variant and evaluates it.
#   python -m fingan.experiment --multirun --config-dir sweeps --config-name loss_ablation [profile=quick]
#   python -m fingan.report report.sweep_dir=multirun/loss_ablation report.out_dir=reports/ablation
# Optional second axis, seeds:   ... --config-name loss_ablation 'seed=0,1,2'
# (or uncomment `seed:` below). Local parallel jobs: add `hydra/launcher=joblib hydra.launcher.n_jobs=2`;
# a Slurm cluster: --config-name loss_ablation_slurm (same jobs, submitit_slurm launcher).
# `python -m fingan.train --multirun --config-dir sweeps --config-name loss_ablation` runs the same
# sweep training only (the trainer ignores the evaluation keys).
# The paper trains on YCB and evaluates the ablation on EGAD: add e.g.
#   dataset=ycb dataset.root=../shared/datasets/ycb
# (the evaluation runs on the training dataset's splits: eval.split=all).
# Re-running skips finished jobs (same config -> same folder and hash, fingan.jobs.run_job); a
# failing job is recorded in its job.json and the others go on.
defaults:
  - experiment
  - _self_

hydra:
  sweep:
    dir: multirun/loss_ablation
    subdir: ${hydra.job.override_dirname}
  sweeper:
    params:
      loss: default,no_int,no_cont,no_orient,no_disc   # default = the full model (variant "none")
      # seed: 0,1,2
