"""Settings of the physics check (`conf/sim/*.yaml` -> `SimSettings`).

Every number here is SI (metres, radians, seconds, kilograms, newtons, newton-metres). The dataclasses
are the `sim` group's schema (`fingan.schemas`, where they live): their defaults are the values of
conf/sim/lift_rotate.yaml, so library code and tests can run without Hydra (`SimSettings()` is
`sim=lift_rotate`).
"""

from __future__ import annotations

from ..results import SIM_ERROR_REASON
from ..schemas import SIM_PROTOCOLS as PROTOCOLS  # noqa: F401
from ..schemas import Disturbance, HandDrive, SimSettings  # noqa: F401

# Outcome reasons (column `sim_reason`).
SUCCESS = "success"
MISSED = "missed"  # no grip after closing, or object not held when the lift starts
SLIPPED_LIFT = "slipped_lift"  # left the hand while lifting
DROPPED_ROTATION = "dropped_rotation"  # left the hand while rotating about the wrist or holding
INITIAL_COLLISION = "initial_collision"  # open hand already penetrates the object at the grasp pose
DISTURBANCE = "disturbance"  # held, but lost under one of the six disturbance forces
UNSTABLE = "unstable"  # NaN, object flung away, hand torn off its path, wall-time budget
ERROR = SIM_ERROR_REASON  # the grasp or its object could not be simulated (bad input)
REASONS = (SUCCESS, MISSED, SLIPPED_LIFT, DROPPED_ROTATION, INITIAL_COLLISION, DISTURBANCE, UNSTABLE, ERROR)
# Disturbance directions, in the object frame at the moment the grasp closed.
DIRECTIONS = ("+x", "-x", "+y", "-y", "+z", "-z")
DIRECTION_VECTORS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))
DIRECTION_COLUMNS = ("px", "nx", "py", "ny", "pz", "nz")
