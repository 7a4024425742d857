# Ablation: the paper's weights without L_orient (Table II).
defaults:
  - default
  - _self_

variant: no_orient
w_orient: 0.0
