# The paper's real-robot test (Table III) in PyBullet, executing the *scored* grasp (fingan.sim.protocols):
# the hand at the scored palm pose and q (penetration beyond invalid_depth -> invalid_grasp), palm held
# by a stiff driven base, object free, gravity off; fingers backed off by finger_backoff and closed
# contact-latched (proximal stops when its finger touches, the distal goes on until it touches; fewer
# than min_contact_links touching -> close_failed), then squeezed at the BH8-280's rated torques
# (object moved beyond expel_* meanwhile -> expelled_at_squeeze); gravity ramp, settle, lift 0.2 m
# (-> slip_under_load), +-90 deg about a horizontal axis through the object (-> dropped_rotation), hold.
# Held: the object's pose in the palm frame stays within max_translation / max_rotation of its pose
# after the squeeze. Also: unstable (NaN, flung away, palm off its path, wall time), error. SI units.
defaults:
  - /schema/sim@_here_
  - _self_

name: lift_rotate
protocol: lift_rotate
engine: pybullet             # pybullet | mujoco (fingan.sim.engine.make_scene)
# 1/1000 s x 100 iterations: the fingers hold their squeeze. Halving the step changes <= 5% of outcomes on
# the test's primitive grasps, 5.8% of successes on 86 stored YCB/EGAD top-1 grasps (1/500 s or 50
# iterations: 9.3%; tests/test_sim.py).
time_step: 0.001
solver_iterations: 100
gravity: 9.81
# approach: the scene is turned so the approach points down (a top-down pick; the mesh frame's "up" does
# not matter, EGAD has none). object_z: gravity along the object frame's -z (YCB's upright pose).
gravity_direction: approach
friction: ${oc.select:grasp.friction,0.5}   # object-hand Coulomb coefficient (= the analysis friction)
spinning_friction: 0.002     # m, torsional friction (Bullet spinningFriction)
rolling_friction: 0.0001     # m
density: 500.0               # kg/m^3 x mesh volume = mass (household objects are hollow: 300-700)
mass_min: 0.01               # kg: every simulated mass clamped to [mass_min, mass_max], measured ones too: the solver
mass_max: 2.0                # drops YCB's 6.2 g sponge from a grasp that holds it at 10 g (links weigh 33-58 g)
# coacd: CoACD convex decomposition of the mesh (parts hug the surface: 90th-percentile bulge <= 1 mm,
# benchmarks/results/collision.json; handles and cavities kept; tens of seconds to minutes per 16k-face
# mesh, once: cached in cache_dir by mesh hash + settings). vhacd: pybullet.vhacd (voxel based, fast,
# bulges 2-3 mm). hull: one convex hull (instant, but fills concavities: a bowl's inside is solid).
collision: coacd
coacd_threshold: 0.02        # CoACD concavity limit, fraction of the bbox diagonal (lower = tighter)
coacd_preprocess: "off"      # off: the loader's mesh is already watertight; on/auto: CoACD remeshes
coacd_resolution: 1000       # CoACD surface samples per part for its concavity estimate
coacd_mcts_iterations: 60    # CoACD cutting-plane search iterations
coacd_mcts_nodes: 12         # CoACD search children per node
coacd_max_hulls: -1          # -1 = no limit (merging to fewer parts bulges)
coacd_hull_first: true       # the convex hull instead, where it bulges <= hull_max_bulge (90th percentile; near-convex shapes)
hull_max_bulge: 0.001        # m
hull_max_vertices: 0          # > 0: a hull keeps at most this many vertices (farthest-point subset): PyBullet slows with
                             # them (an apple's 4374-vertex hull: 8 s per grasp, 512: 1.8 s), but the subset cuts inside the mesh
hull_tolerance: 0.0005       # m: each part thinned to the vertices that keep its hull within this (Hausdorff, from inside;
                             # fingan.sim.assets.thin_hull; the racquetball's 8085-vertex hull keeps 285)
coacd_seed: 0                # CoACD's random seed (the decomposition is deterministic given it)
vhacd_resolution: 100000     # VHACD voxels (collision=vhacd)
vhacd_max_hulls: 32          # VHACD clipping depth
vhacd_concavity: 0.0025      # VHACD concavity limit
collision_margin: 0.0005     # m, Bullet contact margin on the object (PyBullet's default 1 mm)
contact_breaking_threshold: 0.01   # m, Bullet's contact-keeping distance (its default 2 cm keeps ~100 points between
                             # the hand and a 400-part cup). With hull_tolerance: 86 stored grasps 2.70 -> 1.70 s each,
                             # 4 of 86 outcomes changed (halving the step changes 5; benchmarks/results/sim_settings.json)
decomposition_timeout: 300.0 # s per object (the decomposition runs in a child process)
collision_fallback: [coacd_coarse, vhacd]  # where the decomposition fails (timeout, crash): these instead, in order, with a warning;
                             # [] = its rows are errors. coacd_coarse: CoACD at the settings below (seconds, not 30+ min)
coacd_coarse_threshold: 0.05
coacd_coarse_mcts_iterations: 20
coacd_coarse_mcts_nodes: 8
cache_dir: null              # null = fingan.paths.cache_dir()/collision
mujoco_margin: null          # m on MuJoCo's convex geoms (engine=mujoco); null = PyBullet's margins (same surfaces), 0 = exact geometry
# invalid_grasp: penetration (m) of the hand at the scored pose and q into the collision geometry. The
# planner accepts 2 mm into the true mesh, a decomposition bulges ~1 mm, the engine keeps ~1 mm margin.
invalid_depth: 0.004
finger_backoff: 0.1          # rad: closing starts from the scored q opened by this much per finger joint
close_time: 1.5              # s at most for contact-latched closing
squeeze_angle: 0.3           # rad: squeeze targets beyond the contact angles (at the rated torques)
squeeze_time: 0.2            # s of squeeze, gravity still off
expel_translation: 0.04      # m moved in the palm frame while closing/squeezing -> expelled_at_squeeze
expel_rotation: 0.5          # rad
gravity_ramp_time: 0.25      # s, gravity 0 -> 1 linearly
settle_time: 0.15            # s under full gravity before the lift
lift_height: 0.2             # m, straight up
lift_time: 0.6               # s
rotate_angle: 1.5707963267948966   # rad, +angle then -angle
rotate_axis: [1.0, 0.0, 0.0] # palm-frame axis, made horizontal (gravity component removed); through the COM
rotate_time: 0.5             # s per rotate_angle of travel
hold_time: 0.3               # s at the end
min_contact_links: 2         # hand links touching the object after closing, else close_failed
max_translation: 0.04        # m of object COM displacement in the palm frame under load
max_rotation: 0.785          # rad (45 deg) of object rotation in the palm frame under load
max_speed: 10.0              # m/s: faster = exploded (unstable)
max_hand_error: 0.02         # m: palm this far off its commanded path = unstable
max_wall_s: 60.0             # s of wall time per grasp = unstable
check_every: 4               # steps between checks
jitter_translation: 0.0      # m std of a seeded grasp-pose perturbation (robustness studies)
jitter_rotation: 0.0         # rad std
gui: false                   # PyBullet GUI (forces n_jobs = 1)
n_jobs: 1                    # joblib worker processes, one PyBullet client each
hand:
  # BH8-280 datasheet: ~15 N active fingertip force per finger, ~2 kg payload. Fingertip ~0.12 m from
  # the proximal joint -> 1.8 N m; ~0.05 m from the distal joint -> 0.75 N m (the squeeze torques).
  proximal_force: 1.8        # N m
  distal_force: 0.75         # N m
  hold_force: 20.0           # N m: a latched joint / the spread hold their angle (worm gear, not back-drivable)
  close_velocity: 1.5        # rad/s (the real hand closes 140 deg in about a second)
  distal_velocity: 1.5       # rad/s once the proximal has latched
  coupling: 0.344            # distal speed = coupling x proximal speed while the proximal closes
  base_max_force: 2000.0     # N of the stiff constraint carrying the palm
  lateral_friction: 1.0      # the hand's own coefficient (Bullet multiplies: effective = friction)
disturbance:                 # used by sim=disturbance (DexGraspBench's thresholds)
  force_scale: 1.0           # k: push = k x m g
  duration: 0.3              # s per direction
  max_translation: 0.05      # m
  max_rotation: 0.2617993877991494   # rad (15 deg)
