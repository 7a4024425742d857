# Multi-FinGAN networks (Lundell et al. 2021). Released-code values are noted where they exist.
defaults:
  - /schema/model@_here_
  - _self_

name: multifingan
classifier:
  num_classes: 7         # fingan.model.GRASP_CLASSES
  hidden: []             # [] = linear head on E(I) (released code); e.g. [256] for an MLP
  dropout: 0.0
  threshold: 0.5         # paper: classes with sigmoid > 0.5 are valid
  class_choice: random   # random (paper: uniform among valid classes) | most_likely
generator:
  feature_proj: 128      # E(I) -> 128 first (released: fc0 2048->128); 0 = no projection
  hidden: 512
  n_blocks: 2            # residual blocks (h -> relu(h + W2 relu(W1 h)))
  dropout: 0.0
  rot_input: axis_angle  # how r0 enters the net: axis_angle (paper) | matrix6d (continuous)
  rot_update: add        # r = wrap(r0 + dr) (paper) | compose: R = exp(dr) exp(r0)
  joint_residual: all    # all 7 joints | spread (released code: fingers left to refinement)
  t_scale: 0.1           # m: t_init enters the net as t_init / t_scale
  delta_scale:           # network outputs are multiplied by these
    q: 1.0               # rad
    t: 0.1               # m
    r: 1.0               # rad
  out_init_scale: 1.0e-3 # last layer ~ U(+-s): an untrained generator returns ~ (q_c, t_init, r0)
r0:                      # test time r0 is always uniform on SO(3) (fingan.model.sample_r0_test)
  train_sigma: 0.2       # rad per axis-angle component on the ground truth (released: N(0,1)/5)
critic:
  hidden: [48, 32, 16]   # released discriminator
  layer_norm: true       # released: ReLU then LayerNorm; no BatchNorm with a gradient penalty
  joints: all            # all 7 joints | spread (released code)
  rotation: axis_angle   # axis_angle (paper) | matrix6d
  t_scale: 0.1           # m: the critic sees (t - t_init) / t_scale
  condition_on_image: false  # paper: the critic sees the grasp only
  context_proj: 32       # image-feature projection when condition_on_image
