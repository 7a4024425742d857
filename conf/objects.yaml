# python -m fingan.objects [dataset=ycb dataset.root=../shared/datasets/ycb] [split=unseen]
# Loads every object of the dataset (repair, units, surface samples, SDF grid: cached on disk),
# prints the table and writes manifest.csv + run.json to the run's output folder.
defaults:
  - dataset: random_urdfs
  - _self_
  - profile: default

seed: 0
split: null          # a key of dataset.splits (train / unseen), null = the whole dataset
names: null          # explicit object names or patterns (override split and dataset.max_objects)
progress: true       # tqdm bar over the objects
sign_check: true     # compare each SDF grid's signs within 3 mm of the surface with the exact
                     # winding number: columns sign_flips (disagreements) and sign_uncertain
                     # (winding number within 0.25 of 0.5: open parts of a scan)
output_dir: null     # manifest folder when called in process (fingan.runtime.output_dir)
