# Ablation: the paper's weights without L_disc (Table II).
defaults:
  - default
  - _self_

variant: no_disc
w_disc: 0.0
