# The Barrett BH8-280, the project's own model (src/fingan/hand/bh280.py -> src/fingan/assets/bh280.urdf).
# Loaded by fingan.hand.load_hand(cfg.hand). Units: metres, radians.
defaults:
  - /schema/hand@_here_
  - _self_

name: bh280
# URDF file: null = the project's generated BH8-280; a path resolves by fingan.paths.resolve (the
# working directory, the repository, then the shared data folder: FINGAN_SHARED, default ../shared).
urdf: null
base_link: bh_palm            # the palm frame: +z palm normal, palm surface at z = 0.0795
# The 7-DoF joint vector q (docs/conventions.md) and its limits.
joint_names: [spread, prox1, prox2, prox3, dist1, dist2, dist3]
joint_lower: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
joint_upper: [3.14159, 2.44, 2.44, 2.44, 0.84, 0.84, 0.84]
# URDF joint value = multiplier * q[q_index] (+ optional 4th entry: offset). URDF joints not listed
# stay at 0. One q entry may drive several URDF joints (the spread drives both knuckles; the
# URDF gives them opposite axes, so both multipliers are +1).
joint_map:
  - [bh_j11_joint, 0, 1.0]
  - [bh_j21_joint, 0, 1.0]
  - [bh_j12_joint, 1, 1.0]
  - [bh_j22_joint, 2, 1.0]
  - [bh_j32_joint, 3, 1.0]
  - [bh_j13_joint, 4, 1.0]
  - [bh_j23_joint, 5, 1.0]
  - [bh_j33_joint, 6, 1.0]
# Links with geometry, in this fixed order (null = every URDF link with geometry, URDF order).
links: [bh_palm, bh_finger_11, bh_finger_12, bh_finger_13, bh_finger_21, bh_finger_22, bh_finger_23,
        bh_finger_32, bh_finger_33]
# Fingers in q order: proximal / distal q indices and their links (knuckle: null for the fixed finger 3).
fingers:
  - {name: finger1, proximal_q: 1, distal_q: 4, knuckle: bh_finger_11, proximal: bh_finger_12, distal: bh_finger_13}
  - {name: finger2, proximal_q: 2, distal_q: 5, knuckle: bh_finger_21, proximal: bh_finger_22, distal: bh_finger_23}
  - {name: finger3, proximal_q: 3, distal_q: 6, knuckle: null, proximal: bh_finger_32, distal: bh_finger_33}
# Geometry: solid (watertight, interior samples, booleans) from the URDF's `collision` elements
# (mesh elements become convex hulls); surface samples from `solid_source` or `visual`.
solid_source: collision
surface_source: collision
n_surface_points: 2048        # total; split over links by area, each link a multiple of surface_chunk
surface_chunk: 16
n_interior_points: 3000       # total (approximate: a regular grid per link), split by volume
seed: 0                       # surface sampling seed (deterministic samples)
palm_center: [0.0, 0.0, 0.0795]   # centre of the palm surface, palm frame
approach: [0.0, 0.0, 1.0]         # approach direction (palm normal), palm frame
fingertip: null               # fingertip in the distal link frame; null = farthest point of the distal solid
# Virtual contacts (GraspIt's Barrett set: 4 palm + 3 x (2 proximal + 3 distal) = 19). Each row
# [x, y, z, dx, dy, dz] in the link frame: a ray from (x,y,z) + 0.2 d back along -d, first hit on the
# link = contact, outward face normal = contact normal. Roles palm/proximal/distal apply to every finger.
virtual_contacts:
  palm:
    - [0.0, 0.0, 0.07, 0.0, 0.0, 1.0]
    - [0.02, 0.02, 0.07, 0.0, 0.0, 1.0]
    - [-0.02, 0.02, 0.07, 0.0, 0.0, 1.0]
    - [0.0, -0.025, 0.07, 0.0, 0.0, 1.0]
  proximal:                   # finger links: -x along the finger, +y the inner (grasping) side
    - [-0.022, 0.0, 0.0008, 0.0, 1.0, 0.0]
    - [-0.046, 0.0, 0.0008, 0.0, 1.0, 0.0]
  distal:                     # along the 42-degree bent tip, normal to its inner face
    - [-0.0089, 0.0080, 0.0007, 0.669, 0.743, 0.0]
    - [-0.0208, 0.0187, 0.0007, 0.669, 0.743, 0.0]
    - [-0.0327, 0.0294, 0.0007, 0.669, 0.743, 0.0]
