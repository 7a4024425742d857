# python -m fingan.plan dataset=ycb dataset.root=../shared/datasets/ycb object=005_tomato_soup_can
# Runs the annealing planner (baseline=annealing) on one object, closes the hand on every candidate
# and scores it (grasp=default), and writes to the run folder: candidates.parquet (one row per
# candidate, ranked by epsilon after closing, 0 = best), best_grasps.png (the best `draw_best`
# grasps with the object) and run.json.  object=null takes the dataset's first object.
defaults:
  - hand: bh280
  - dataset: random_urdfs
  - baseline: annealing
  - grasp: default
  - tracking: none
  - _self_
  - profile: default

seed: 0
object: null         # object name in the dataset (null = the first one of `split`)
split: null          # dataset split searched for `object` (null = every object)
top_k: 10            # summary statistics over the top_k candidates by epsilon
draw_best: 3         # grasps drawn in best_grasps.png
eval_batch: 128      # candidates closed and scored per batch (bounds memory)
output_dir: null     # output folder when called in process (fingan.runtime.output_dir)
