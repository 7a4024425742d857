# The GraspIt!-style annealing planner: its settings are the `baseline` group (conf/baseline/annealing.yaml,
# the paper's 75000-step budget; e.g. baseline.steps=...), one run per object, every candidate closed
# and scored with `grasp`, the top eval.top_k (10) by epsilon summarised.
defaults:
  - /schema/method_annealing@_here_
  - _self_

name: annealing
