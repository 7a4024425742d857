# The loss ablation on a Slurm cluster (hydra-submitit-launcher): one Slurm job per variant (x seed).
#   python -m fingan.experiment --multirun --config-dir sweeps --config-name loss_ablation_slurm \
#       hydra.launcher.partition=<your partition> [hydra.launcher.account=<account>]
# The jobs are the same code as the local launchers (tests run submitit_local); logs and pickled
# jobs in <sweep dir>/.submitit/. Edit the resources to your cluster; the paper-sized training
# (train.epochs=800) needs a GPU: add train.device=cuda and gpus_per_node: 1.
defaults:
  - loss_ablation
  - override hydra/launcher: submitit_slurm
  - _self_

hydra:
  launcher:
    partition: null          # your partition (required by most clusters)
    timeout_min: 720         # per job
    cpus_per_task: 8
    gpus_per_node: 0
    tasks_per_node: 1
    mem_gb: 32
    nodes: 1
    array_parallelism: 5     # all five variants at once
    name: fingan-${hydra.job.name}
    setup:                   # shell lines run before each job (activate the environment)
      - source .venv/bin/activate
