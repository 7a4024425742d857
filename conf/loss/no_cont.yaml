# Ablation: the paper's weights without L_cont (Table II).
defaults:
  - default
  - _self_

variant: no_cont
w_cont: 0.0
