# python -m fingan.show: pictures of the hand, the hand beside an object, and a closed grasp.
defaults:
  - hand: bh280
  - dataset: random_urdfs
  - grasp: default
  - _self_
  - profile: default
seed: 0
object: null          # object name in the dataset (null = the first one)
q: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # hand-alone / beside-object configuration
approach: [0.0, 0.0, -1.0]    # direction the palm approaches the object along (object frame)
standoff: 0.002       # m between the palm and the object surface along the approach, before closing
views: [[25, -60], [80, -90]]
