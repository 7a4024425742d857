# python -m fingan.pick dataset=ycb dataset.root=../shared/datasets/ycb split=unseen checkpoint=<train run>
# python -m fingan.pick dataset=egad dataset.root=../shared/datasets/egad split=null checkpoint=<train run> \
#   perception.completion.checkpoint=<complete run>/checkpoints/last.pt
# The paper's real-robot experiment (Table III) in simulation (fingan.evaluation.pick). Per object: the
# object dropped and settled on a table, one RGB-D view (camera=d435 at 45 degrees), segmentation without
# ground truth, shape completion (pick.shapes: a completer, or `true_mesh`), pick.grasps grasps
# per method planned and scored on the completed shape, the best *reachable* one under pick.rank_by (the
# paper: "the first physically reachable grasp with lowest intersection and highest quality") executed on
# the true object on the table with the `sim` protocol. Writes pick.parquet / pick.csv (one row per object,
# shape and method: outcome, the chosen grasp, scores on the completed and the true shape, every stage's
# time), pick_table.md / .tex (Table III in the paper's form), figure1.png and run.json.
# Schemas: `pick` fingan.schemas.PickConfig, `perception` PerceptionConfig, `sim` SimSettings.
defaults:
  - hand: bh280            # the planner's hand and the simulated hand (Multi-FinGAN uses the checkpoint's)
  - camera: d435
  - dataset: ycb
  - baseline: annealing    # the planner (paper budget: 75000 steps)
  - grasp: default         # closing + scores, the same for both methods
  - render: default        # the training renders' framing (render.fill) when the checkpoint has none
  - sim: lift_rotate       # the execution (the table is added by the pick test)
  - ranking: default       # rank_by=execution's limits
  - tracking: mlflow
  - /schema/perception@perception
  - /schema/pick@pick
  - /schema/refine_overrides@refine
  - _self_
  - profile: default

seed: 0              # scene seed of the i-th object = seed + i (drop, settled pose, azimuth, noise)
split: unseen        # a key of dataset.splits; null = the whole dataset
names: null          # explicit object names or patterns (override split)
checkpoint: null     # pick.methods has multifingan: a training run folder or a .pt file
refine: {}           # overrides of the checkpoint's refinement settings (as in conf/evaluate.yaml)
progress: true
output_dir: null     # output folder when called in process (fingan.runtime.output_dir)

perception:
  completion:
    methods: []                # unused here: pick.shapes names the shapes
    checkpoint: null           # the cnn completer's checkpoint (python -m fingan.complete complete.train=true)

pick:
  methods: [multifingan, annealing]
  shapes: [cnn, true_mesh]   # plan on the CNN-completed shape, and on the true mesh (the cost of perception)
  grasps: 20                 # per object and method (the paper: 20)
  rank_by: execution         # among the reachable grasps: within ranking.max_penetration_mm, highest epsilon
  reach:
    table_clearance: 0.005   # m, every hand surface sample above the table top
    pregrasp_distance: 0.1   # m, the open hand backed off along -approach clears the table too
    closing_steps: 4
    workspace: camera        # camera: the palm on the camera's (robot's) side of the object | any
    min_alignment: 0.0
    sample_in_workspace: true  # both methods start from approaches in the workspace
    sample_max_tilt_deg: 30.0  # at most this far from straight down (30: more picks reachable than 75)
    fit_backoffs: [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.1]  # m; [] = grasps as sampled
  simulate: true
  resume: true
  figures: 6

