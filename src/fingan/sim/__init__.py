"""Physics check of grasps in PyBullet: the paper's lift-and-rotate test and a six-direction
disturbance test, one fresh scene per grasp, parallel over grasps.

`simulate_grasp(hand, obj, pose_t, pose_r, q, settings)` runs one grasp (`SimResult`);
`simulate_table(df, objects, hand, settings)` runs a grasp table and adds the `sim_*` columns;
`success_table(df)` gives success rates with Wilson intervals; `run_simulate(cfg)` is the command
(`python -m fingan.simulate`). Settings: `SimSettings` / `conf/sim/*.yaml`.
"""

from .assets import HandSpec, SimObject, Table, collision_bulge, collision_file, collision_parts, write_obj
from .batch import OUTCOME_COLUMNS, simulate_table, success_table
from .command import run_simulate, select_top_k
from .protocols import SimResult, grasp_matrix, simulate_grasp
from .scene import GraspScene, get_client
from .settings import DIRECTIONS, REASONS, Disturbance, HandDrive, SimSettings

__all__ = [
    "HandSpec",
    "SimObject",
    "Table",
    "collision_bulge",
    "collision_file",
    "collision_parts",
    "write_obj",
    "OUTCOME_COLUMNS",
    "simulate_table",
    "success_table",
    "SimResult",
    "grasp_matrix",
    "simulate_grasp",
    "GraspScene",
    "get_client",
    "DIRECTIONS",
    "REASONS",
    "Disturbance",
    "HandDrive",
    "SimSettings",
    "run_simulate",
    "select_top_k",
]
