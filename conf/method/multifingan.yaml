# Multi-FinGAN from a checkpoint (checkpoint=...): the views and grasp counts are in eval
# (eval.n_views, eval.grasps_per_view); the hand, refinement layer and t0 come from the checkpoint.
defaults:
  - /schema/method_multifingan@_here_
  - _self_

name: multifingan
class_choice: null        # null = the checkpoint's (random among the classifier's valid classes) | random | most_likely
refine: {}                # overrides of the checkpoint's refinement settings, e.g. {steps: 32}
render_from: checkpoint   # checkpoint: the render settings of the training data (manifest) | config: `render`
render: {}                # single-key overrides of those render settings (n_views is eval.n_views)
