"""Settings of the physics check (`conf/sim/*.yaml` -> `SimSettings`).

Every number here is SI (metres, radians, seconds, kilograms, newtons, newton-metres). The values of
the config files are the defaults of the dataclasses; the dataclasses exist so that library code and
tests can run without Hydra (`SimSettings()` is `sim=lift_rotate`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

from omegaconf import DictConfig, OmegaConf

from ..results import SIM_ERROR_REASON

PROTOCOLS = ("lift_rotate", "disturbance")
# Outcome reasons (column `sim_reason`).
SUCCESS = "success"
MISSED = "missed"                      # no grip after closing, or object not held when the lift starts
SLIPPED_LIFT = "slipped_lift"          # left the hand while lifting
DROPPED_ROTATION = "dropped_rotation"  # left the hand while rotating about the wrist or holding
INITIAL_COLLISION = "initial_collision"  # open hand already penetrates the object at the grasp pose
DISTURBANCE = "disturbance"            # held, but lost under one of the six disturbance forces
UNSTABLE = "unstable"                  # NaN, object flung away, hand torn off its path, wall-time budget
ERROR = SIM_ERROR_REASON               # the grasp or its object could not be simulated (bad input)
REASONS = (SUCCESS, MISSED, SLIPPED_LIFT, DROPPED_ROTATION, INITIAL_COLLISION, DISTURBANCE, UNSTABLE, ERROR)
# Disturbance directions, in the object frame at the moment the grasp closed.
DIRECTIONS = ("+x", "-x", "+y", "-y", "+z", "-z")
DIRECTION_VECTORS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))
DIRECTION_COLUMNS = ("px", "nx", "py", "ny", "pz", "nz")


@dataclass
class HandDrive:
    """How the simulated BH8-280 is driven.

    Force limits: Barrett quotes about 15 N of active fingertip force (20 N passive); with the fingertip
    ~0.12 m from the proximal joint that is ~1.8 N m, and ~0.75 N m at the distal joint (5 cm to the tip).
    The spread is worm-driven and holds its angle: a larger holding torque. `coupling` is the
    distal/proximal ratio of the real hand's TorqueSwitch before breakaway (distal 0.84 / proximal 2.44).
    """
    proximal_force: float = 2.0       # N m, stall torque of each finger's proximal joint
    distal_force: float = 0.8         # N m
    spread_force: float = 5.0         # N m, holding torque of the spread
    close_velocity: float = 1.5       # rad/s, proximal closing speed (the real hand: ~1 s for 140 deg)
    distal_velocity: float = 1.5      # rad/s, distal speed after breakaway
    coupling: float = 0.344           # distal follows coupling x proximal until the proximal stalls
    stall_velocity: float = 0.05      # rad/s: a joint slower than this ...
    stall_time: float = 0.05          # s: ... for this long has stalled (breakaway / closing finished)
    base_max_force: float = 300.0     # N, the constraint that carries the palm along its path
    lateral_friction: float = 1.0     # the hand's own coefficient; Bullet multiplies both bodies' values


@dataclass
class Disturbance:
    """The DexGraspBench / D(R,O)-style test: with gravity off, push the held object with
    `force_scale` x its weight along each of +-x, +-y, +-z of the object frame for `duration` s, each
    direction from the same closed grasp (`saveState`/`restoreState`). A direction is resisted when the
    object's pose in the palm frame stays within the thresholds; the grasp succeeds when all six are."""
    force_scale: float = 1.0
    duration: float = 0.5
    max_translation: float = 0.02
    max_rotation: float = 0.35


@dataclass
class SimSettings:
    """All knobs of `fingan.sim` (defaults = `conf/sim/lift_rotate.yaml`)."""
    protocol: str = "lift_rotate"
    time_step: float = 1.0 / 240.0
    solver_iterations: int = 50
    gravity: float = 9.81
    # approach: the scene is turned so the approach points down (a top-down pick: the object hangs in the
    # fingers, the frame convention of the mesh does not matter); object_z: gravity along -z of the
    # object frame (YCB's upright pose), the hand comes from wherever the grasp says.
    gravity_direction: str = "approach"
    friction: float = 0.5             # object lateral friction = the effective hand-object coefficient
    spinning_friction: float = 0.002  # m (torsional friction length, Bullet's spinningFriction)
    rolling_friction: float = 0.0001  # m
    density: float = 500.0            # kg/m^3 (hollow household objects: 300-700)
    mass_min: float = 0.01            # kg: clamp so tiny or huge meshes stay simulable
    mass_max: float = 2.0
    # Object collision geometry: vhacd (convex decomposition, cached on disk by mesh hash; concavities
    # such as mug handles and bowls are kept) or hull (one convex hull: instant, but fills concavities,
    # so fingers in a handle read as penetrating and cavities cannot be grasped).
    collision: str = "vhacd"
    vhacd_resolution: int = 100000
    vhacd_max_hulls: int = 32         # VHACD depth (maximum clipping stages)
    vhacd_concavity: float = 0.0025
    cache_dir: str | None = None      # null = fingan.paths.cache_dir() / "vhacd"
    preshape: str = "open"            # open: spread from the grasp, fingers at 0; grasp: the grasp's q
    # The object is held in place with this many times its weight (a constraint with that force limit)
    # while the hand approaches and closes, standing in for the paper's table (which resists pushes);
    # released before gravity comes on. 0 = a free-floating object that a first touch can knock away.
    hold_scale: float = 2.0
    approach_offset: float = 0.1      # m, the pre-grasp pose is -approach x offset from the grasp pose
    approach_time: float = 0.5        # s
    close_time: float = 2.0           # s, at most (closing ends earlier once every joint has stalled)
    squeeze_time: float = 0.25        # s of squeezing after the fingers stall, gravity still off
    settle_time: float = 0.25         # s with gravity on before lifting ("held at lift start")
    lift_height: float = 0.2          # m, straight up (against gravity)
    lift_time: float = 1.0
    rotate_angle: float = math.pi / 2  # rad about the wrist (approach) axis: +angle, then -angle
    rotate_time: float = 1.0          # s per `rotate_angle` of travel
    hold_time: float = 0.5
    initial_collision_depth: float = 0.005  # m of hand-object penetration (open hand, grasp pose)
    min_contact_links: int = 2        # hand links touching the object after closing, else "missed"
    max_translation: float = 0.04     # m, object COM displacement in the palm frame
    max_rotation: float = 0.785       # rad, object rotation in the palm frame
    max_speed: float = 10.0           # m/s: faster means the simulation exploded (unstable)
    max_hand_error: float = 0.05      # m: palm this far from its commanded path = unstable
    max_wall_s: float = 60.0          # s of wall time per grasp before it is called unstable
    check_every: int = 4              # steps between outcome checks
    jitter_translation: float = 0.0   # m, std of a seeded perturbation of the grasp pose (0 = none)
    jitter_rotation: float = 0.0      # rad
    gui: bool = False
    n_jobs: int = 1
    hand: HandDrive = field(default_factory=HandDrive)
    disturbance: Disturbance = field(default_factory=Disturbance)

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS:
            raise ValueError(f"sim.protocol={self.protocol!r}: choose one of {PROTOCOLS} (sim=lift_rotate | sim=disturbance)")
        if self.gravity_direction not in ("approach", "object_z"):
            raise ValueError(f"sim.gravity_direction={self.gravity_direction!r}: use approach or object_z")
        if self.collision not in ("vhacd", "hull"):
            raise ValueError(f"sim.collision={self.collision!r}: use vhacd or hull")
        if self.preshape not in ("open", "grasp"):
            raise ValueError(f"sim.preshape={self.preshape!r}: use open or grasp")
        if not 0 < self.time_step <= 0.02:
            raise ValueError(f"sim.time_step={self.time_step} s is not a usable physics step (try 1/240)")
        if isinstance(self.hand, Mapping):
            self.hand = HandDrive(**dict(self.hand))
        if isinstance(self.disturbance, Mapping):
            self.disturbance = Disturbance(**dict(self.disturbance))

    @classmethod
    def from_cfg(cls, cfg: Any | None) -> "SimSettings":
        """From `cfg.sim` (DictConfig or dict); unknown keys are an error that names them."""
        if cfg is None:
            return cls()
        if isinstance(cfg, DictConfig):
            cfg = OmegaConf.to_container(cfg, resolve=True)
        cfg = {k: v for k, v in dict(cfg).items() if k != "name"}
        known = {f.name for f in dataclasses.fields(cls)}
        extra = sorted(set(cfg) - known)
        if extra:
            raise ValueError(f"unknown sim settings {extra}; known: {sorted(known)}")
        for key, sub in (("hand", HandDrive), ("disturbance", Disturbance)):
            if key in cfg and isinstance(cfg[key], Mapping):
                sub_known = {f.name for f in dataclasses.fields(sub)}
                bad = sorted(set(cfg[key]) - sub_known)
                if bad:
                    raise ValueError(f"unknown sim.{key} settings {bad}; known: {sorted(sub_known)}")
                cfg[key] = sub(**cfg[key])
        if cfg.get("friction") is None:
            cfg.pop("friction", None)
        return cls(**cfg)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
