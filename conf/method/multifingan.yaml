# Multi-FinGAN from a checkpoint (checkpoint=...): the views and grasp counts are in eval
# (eval.n_views, eval.grasps_per_view); the hand, refinement layer and t_init come from the checkpoint
# (refine.* on the command line overrides single refinement settings, as in `python -m fingan.sample`).
defaults:
  - /schema/method_multifingan@_here_
  - _self_

name: multifingan
class_choice: null        # null = the checkpoint's (random among the classifier's valid classes) | random | most_likely
render_from: checkpoint   # checkpoint: the render settings of the training data (manifest) | config: `render`
render: {}                # single-key overrides of those render settings (n_views is eval.n_views)
