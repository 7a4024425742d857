# YCB objects in the official layout: <root>/<id>_<name>/google_16k/textured.obj (or nontextured.*).
# python -m fingan.objects dataset=ycb dataset.root=../shared/datasets/ycb
defaults:
  - /schema/dataset@_here_
  - _common                # scale, extent range, sampling, repair, cache and SDF settings
  - _self_

name: ycb
loader: ycb
root: null                 # required: the YCB folder (fingan.paths.resolve: working dir, repository, shared data)
units: auto                # google_16k meshes are in metres; auto also catches a mm export
# Patterns over names ('!pat' excludes, '@split' / '!@split' refer to another split).
# The paper trains on YCB and tests on unseen objects: 6 of the 36 held out here.
splits:
  unseen: [006_mustard_bottle, 011_banana, 025_mug, 037_scissors, 055_baseball, 072-b_toy_airplane]
  train: ["*", "!@unseen"]
