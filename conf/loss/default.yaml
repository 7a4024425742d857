# Multi-FinGAN's loss weights (the paper: 1, 1, 10, 100, 100, 1); fingan.model.losses.
# The ablation axis is `loss=glob(*)`: no_int, no_cont, no_orient, no_disc each zero one weight.
defaults:
  - /schema/loss@_here_
  - _self_

variant: none
w_class: 1.0       # L_class: BCE of the grasp-type classifier
w_disc: 1.0        # L_disc: -E[D(fake)], the generator's adversarial term
w_gp: 10.0         # L_gp: WGAN-GP gradient penalty (critic step)
w_cont: 100.0      # L_cont: mean |SDF| (m) of the contact-prone hand samples V_cont
w_int: 100.0       # L_int: area-weighted depth (m) of hand samples inside the object / the V_cont area
w_orient: 1.0      # L_orient: 1 - a.o (palm normal vs direction to the object centre)
contact_threshold: 0.005   # m: a hand sample "touches" a training grasp's object within this (V_cont)
contact_fraction: 0.08     # V_cont = samples touching in at least this fraction of the training grasps
