# Ablation: the paper's weights without L_int (Table II).
defaults:
  - default
  - _self_

variant: no_int
w_int: 0.0
