# The annealing baseline (Table I's GraspIt! column) over the datasets.
#   python -m fingan.evaluate --multirun --config-dir sweeps --config-name baseline [profile=quick]
# Datasets: the shared YCB and EGAD copies under ${FINGAN_SHARED:-../shared}/datasets (roots below);
# other datasets on the command line, e.g. 'dataset=primitives,random_urdfs'.
# Optional second axis, the planner's budget (GraspIt steps; the paper: 75000):
#   ... --config-name baseline 'baseline.steps=45000,75000,105000'   (or uncomment below)
# reports/planner adds refine.palm=contact: every candidate's open hand moved along its approach to
# first contact before it is closed (GraspIt's approach to contact; retreat only backs out those inside).
# Local parallel jobs: hydra/launcher=joblib hydra.launcher.n_jobs=2; Slurm: see loss_ablation_slurm.yaml
# (the same `defaults: override hydra/launcher: submitit_slurm` + `hydra.launcher` block works here).
# Re-running skips finished jobs; a failing job is recorded (job.json) and the others go on.
defaults:
  - evaluate
  - override method: annealing
  - _self_

shared_root: ${oc.env:FINGAN_SHARED,../shared}   # paths resolve by fingan.paths.resolve (docs/conventions.md)
dataset_roots:
  ycb: ${shared_root}/datasets/ycb
  egad: ${shared_root}/datasets/egad
dataset:
  root: ${oc.select:'dataset_roots.${dataset.name}',null}   # null for the built-in datasets

hydra:
  sweep:
    dir: multirun/baseline
    subdir: ${hydra.job.override_dirname}
  sweeper:
    params:
      dataset: ycb,egad
      # baseline.steps: 45000,75000,105000
