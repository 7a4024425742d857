# GraspIt!-style simulated-annealing planner (src/fingan/baseline/, `plan_grasps`; the group and the package share the name).
# GraspIt ANNEAL_DEFAULT: T(k) = t0 * exp(-c * k^(1/dim)), c = yc (neighbour) / hc (acceptance),
# acceptance exp(err_adj * (E_old - E_new) / T), step y * max_jump with Ingber's y in [-1, 1].
defaults:
  - /schema/baseline@_here_
  - _self_

name: annealing
t0: 1.0e6
k0: 30000
steps: 75000            # GraspIt's step counter runs k0 -> steps (the paper: 75000)
count_from_k0: true     # budget = steps - k0 = 45000 energy evaluations over all chains (GraspIt's count)
compress_schedule: true # every chain traverses k0 -> steps in its share of the budget
dim: 8
yc: 7.0
hc: 7.0
err_adj: 1.0e-6
nbr_adj: 1.0
neighbour_t0: null      # null = t0, as GraspIt; 1.0 = normalised neighbour temperature (smaller steps)
n_chains: 64
torch_threads: 1        # intra-op threads during a run (small batches; null = leave torch's setting)
search: eigengrasp      # eigengrasp (spread + flexion amplitudes) | full (7 joints)
energy: potential_quality  # potential_quality | hand_contacts
max_jump:
  translation: 0.1      # m   (GraspIt axis-angle space: 150 mm; typical |y| ~ 0.003-0.09)
  rotation: 0.785398    # rad per axis-angle component (GraspIt: pi/5 .. pi/2)
  eigengrasp_fraction: 0.25  # of the amplitude range (GraspIt PostureStateEigen)
  joint_fraction: 0.5        # of the joint range (GraspIt PostureStateDOF)
translation_margin: 0.25     # translations stay within center_of_mass +- (max_radius + margin), m
resample_rounds: 10
init:
  standoff: 0.05        # palm centre starts max_radius + standoff from the centre of mass, m
  posture: origin       # origin (eigengrasp origin, GraspIt) | random
keep_best: 360          # best unique states kept (the paper: ~360 candidates)
unique:                 # two states are duplicates when closer than all three
  translation: 0.01     # m
  rotation: 0.2         # rad (geodesic)
  joints: 0.2           # rad (max over the 7 joints)
hand_contacts:
  normal_weight: 50.0   # mm per unit (1 - cos)
potential_quality:
  friction: 1.0         # GraspIt: Barrett rubber links on plastic
  max_distance: 0.05    # m, scaling factor reaches 0 here
  min_cos: 0.7
  active_factor: 0.25
  min_contacts: 3
  cone_edges: 8
  wrench_space: force   # force (GraspIt's 3-D approximation) | full (6-D)
  backend: planner      # planner (scaled wrenches, here) | grasp (fingan.grasp.quality.epsilon_quality_batch)
collision:
  points: surface       # surface (hand.surface_points) | virtual | none
  max_points: null      # surface samples tested per state, evenly spread (null = all, exact; 512 ~4x cheaper, misses ~mm)
  sdf_backend: null     # null = obj.sdf.distance(points) (distance-only eager kernel); "compiled" = SDFGrid's compiled kernel (~30 s compile)
  tolerance: 0.002      # m below the surface before a state is illegal
  energy: 1000.0        # added to an illegal state's energy
  depth_weight: 10.0    # per mm of penetration
