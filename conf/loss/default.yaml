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
int_form: area             # L_int: area (the paper: area-weighted depth, a constant push) | barrier (squared
                           # hinge on the depth, its gradient grows with the depth) | both
int_barrier_depth: 0.002   # m: the barrier's d0: D^2 / d0, D the soft-max penetration depth of a grasp
cont_form: mean            # L_cont: mean (the paper: mean |SDF| over V_cont) | softmin (per class and per group,
                           # palm and each finger: a soft-min of the distance outside the contact band)
cont_tau: 0.002            # m: softmin temperature (-> the nearest sample of each group as it -> 0)
cont_band_in: 0.002        # m: softmin: a sample deeper inside than this is penetration, costed like a gap
cont_tolerance: 0.002      # m: softmin: the palm's band reaches this far out (a finger's: refine.t_d)
w_nearest: 0.0             # L_nearest (not in the paper): the uniform-r0 rows (train.uniform_r0_fraction) regressed
                           # to the label grasp of their object and class nearest in rotation to r0. Measured on the
                           # standard data (w_nearest=10, uniform_r0_fraction=0.5, compose/matrix6d rotations): the
                           # validation top-10 eps under the execution ranking fell 0.118 -> 0.016 by epoch 40 (the
                           # regressed poses penetrate); off
