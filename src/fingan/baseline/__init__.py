"""GraspIt!-style simulated-annealing grasp planner (the paper's baseline, and our data source)."""

from .annealing import (
    AnnealResult,
    BestUniqueKeeper,
    SearchSpace,
    SearchState,
    acceptance_probability,
    anneal,
    ingber_step,
    mean_abs_ingber_step,
    schedule_steps,
    temperature,
)
from .eigengrasps import EigengraspPosture, JointPosture, make_posture
from .energies import hand_contacts_energy, make_energy, potential_quality_energy
from .planning import PlanResult, build_energy, build_search_space, initial_states, plan_grasps

__all__ = [
    "AnnealResult",
    "BestUniqueKeeper",
    "SearchSpace",
    "SearchState",
    "acceptance_probability",
    "anneal",
    "ingber_step",
    "mean_abs_ingber_step",
    "schedule_steps",
    "temperature",
    "EigengraspPosture",
    "JointPosture",
    "make_posture",
    "hand_contacts_energy",
    "make_energy",
    "potential_quality_energy",
    "PlanResult",
    "build_energy",
    "build_search_space",
    "initial_states",
    "plan_grasps",
]
