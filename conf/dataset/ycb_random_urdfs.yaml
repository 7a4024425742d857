# The standard profile's training set (issue 16): 300 of pybullet_data's random_urdfs and the shared YCB objects
# as one dataset (loader union, fingan.schemas.UnionDatasetConfig). Each part keeps its own root, splits,
# max_objects, masses and density; a split of the union is that split of every part (train: random_urdfs
# 000-299 and the 30 YCB training objects; unseen: 900-999 and the 6 unseen YCB objects). Needs
# dataset.parts.ycb.root=../shared/datasets/ycb. Evaluate on the parts themselves (dataset=ycb, ...).
defaults:
  - /schema/dataset_union@_here_
  - _common
  - /dataset@parts.random_urdfs: random_urdfs
  - /dataset@parts.ycb: ycb
  - _self_

name: ycb_random_urdfs
loader: union
splits: {train: [], unseen: []}   # the split names (membership comes from the parts)
parts:
  random_urdfs:
    max_objects: 300         # the first 300 of each split (random_urdfs.yaml caps it at 24 for the quick pipeline)
