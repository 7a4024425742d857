# python -m fingan.generate [dataset=ycb dataset.root=../shared/datasets/ycb] [profile=quick]
# Objects -> renders (render.n_views each) -> class-seeded planner grasps (baseline=annealing,
# one run per class seeded from labels.preshapes, spread held in the class's band) -> labels ->
# one cached dataset in the format of docs/conventions.md ("Generated dataset"), read by
# fingan.data.GraspDataset.  Re-running resumes; a changed config makes a new cache folder.
defaults:
  - hand: bh280
  - dataset: random_urdfs
  - baseline: annealing
  - grasp: default
  - labels: default
  - render: default
  - tracking: none
  - /schema/generate@generate   # typed: fingan.schemas.GenerateConfig
  - _self_
  - profile: default

seed: 0
output_dir: null           # run.json folder when called in process (fingan.runtime.output_dir)
generate:
  splits: [train, unseen]  # dataset splits to build (each object's split is stored)
  max_objects: null        # per-split caps, e.g. {train: 12, unseen: 4} (null: the dataset's max_objects)
  classes: null            # grasp classes tried per object (null: all 7 of GRASP_CLASSES)
  spread: band             # band: the spread joint stays in the class's band during the search; free: only seeded
  jitter: 0.01             # m: chains aim at the centre of mass +- jitter (off-centre grasps)
  min_epsilon: 0.0         # kept grasps are force-closure: epsilon > min_epsilon
  max_interpenetration_cm3: 1.0  # kept grasps interpenetrate less than this
  max_grasps_per_class: 50 # per object and class, best epsilon first (null: every passing grasp)
  eval_batch: 128
  palm: keep               # each planner candidate before closing, as refine.palm: keep (the paper) | retreat |
                           # contact (its open hand moved along its approach to first contact: GraspIt's approach to contact).
                           # contact on 8 random_urdfs objects at profile=standard: 252 grasps instead of 112 (mean eps
                           # 0.076 vs 0.074), but all large_wrap / power_sphere: the palm reaches the object first, so the
                           # fingertip-only classes (precision, medium_wrap: 17 grasps with keep) vanish
  approach_travel: 0.1     # m: palm=contact moves a clear hand forward at most this far
  val_views: 10            # the last val_views views of every object are the validation views
  # Not part of the content hash:
  n_jobs: 1                # joblib processes over objects
  shard: null              # "i/n": this job builds every n-th object from the i-th; the shards share the folder:
                           #   python -m fingan.generate -m generate.shard=0/4,1/4,2/4,3/4 (hydra/launcher=submitit_slurm on a cluster)
  progress: true           # tqdm bar
  cache_dir: null          # null = fingan.paths.cache_dir()/datasets (data/cache/datasets)
