"""Planner candidates, closed and scored: the step shared by `fingan.plan` and `fingan.generate`.

`plan_and_score` runs the annealing planner (`fingan.baseline.plan_grasps`, open-hand states),
closes the hand on every candidate and scores it (`fingan.grasp.evaluate_grasps`), and ranks
the candidates by Ferrari–Canny epsilon after closing (descending; ties, e.g. the many
epsilon = 0 grasps, broken by the planner's energy, ascending; `fingan.results.rank_order`).
`candidate_table` turns the result into a results table (docs/conventions.md, "Results").
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import pandas as pd
import torch

from ..geometry import pose_matrix, random_rotations
from ..grasp import GraspRecord, evaluate_grasps
from ..grasp.approach import place_palm
from ..baseline import plan_grasps
from ..results import grasp_table, rank_order

Tensor = torch.Tensor


@dataclass
class ScoredCandidates:
    """K planner candidates after closing and scoring, in rank order (0 = best epsilon).

    plan: the `PlanResult` (planner order); record: the `GraspRecord` in rank order;
    order (K,) long: planner index of each ranked candidate; energies (K,) planner energy in rank
    order; plan_s / score_s: wall seconds of planning and of closing + scoring.
    """

    plan: Any
    record: Any
    order: Tensor
    energies: Tensor
    plan_s: float
    score_s: float

    def __len__(self) -> int:
        return int(self.order.shape[0])

    @property
    def seconds(self) -> float:
        return self.plan_s + self.score_s


def evaluate_in_batches(
    hand, obj, pose: Tensor, q: Tensor, cfg_grasp, batch: int | None = None
) -> GraspRecord:
    """`evaluate_grasps` over chunks of at most `batch` grasps (bounded memory), concatenated."""
    K = pose.shape[0]
    if not batch or K <= batch:
        return evaluate_grasps(hand, obj, pose, q, cfg_grasp)
    return GraspRecord.concat(
        [
            evaluate_grasps(hand, obj, pose[i : i + batch], q[i : i + batch], cfg_grasp)
            for i in range(0, K, batch)
        ]
    )


def plan_and_score(
    hand,
    obj,
    cfg_baseline,
    cfg_grasp,
    *,
    seed: int,
    initial_q: Tensor | None = None,
    initial_pose: Tensor | Callable | None = None,
    eval_batch: int | None = 128,
    joint_limits=None,
    palm: str = "keep",
    backoff: float = 0.002,
    approach_travel: float = 0.1,
) -> ScoredCandidates:
    """Plan on `obj`, close and score every candidate, rank by epsilon (see module doc).

    cfg_baseline: the `baseline=annealing` node; cfg_grasp: the `grasp` node; initial_q (7,) or
    (n_chains, 7), initial_pose and joint_limits as `plan_grasps`.  palm: the samplers'
    `refine.palm` mode for every candidate before it is closed (`place_palm`, `backoff` m short of
    first contact): "keep" (the paper), "retreat" (an open hand inside the object, which the
    planner tolerates up to `baseline.collision.tolerance`, backed out along its approach) or
    "contact" (every open hand moved along its approach to first contact, forward at most
    `approach_travel` m: GraspIt's approach to contact before the auto-grasp).  With
    no candidate (every state collided) the result is empty (K = 0).
    """
    start = time.perf_counter()
    plan = plan_grasps(
        hand,
        obj,
        cfg_baseline,
        seed=int(seed),
        initial_q=initial_q,
        initial_pose=initial_pose,
        joint_limits=joint_limits,
    )
    plan_s = time.perf_counter() - start
    start = time.perf_counter()
    if len(plan) == 0:
        record = evaluate_grasps(hand, obj, torch.eye(4).expand(0, 4, 4), torch.zeros(0, 7), cfg_grasp)
        order = torch.zeros(0, dtype=torch.long)
    else:
        poses = plan.poses
        if palm != "keep":
            poses, _ = place_palm(
                hand, obj.sdf, poses, plan.q, palm, backoff=float(backoff), max_travel=float(approach_travel)
            )
            poses = poses.to(plan.poses.dtype)
        record = evaluate_in_batches(hand, obj, poses, plan.q, cfg_grasp, eval_batch)
        order = torch.as_tensor(rank_order(record.epsilon, plan.energies))
        record = record.select(order)
    score_s = time.perf_counter() - start
    energies = plan.energies[order].double() if len(plan) else torch.zeros(0, dtype=torch.float64)
    return ScoredCandidates(
        plan=plan, record=record, order=order, energies=energies, plan_s=plan_s, score_s=score_s
    )


def candidate_table(
    sc: ScoredCandidates,
    *,
    method: str,
    dataset: str,
    obj: str,
    view: int = -1,
    grasp_class: list | None = None,
) -> pd.DataFrame:
    """One row per ranked candidate (`fingan.results.grasp_table`): the record's columns plus method,
    dataset, object, view, rank (0 = best epsilon), class, and after them energy, planner step/chain and
    the times: `time_s` (the whole run: planning + closing + scoring, s), `plan_time_s`, `score_time_s`."""
    K = len(sc)
    return grasp_table(
        sc.record,
        method=method,
        dataset=dataset,
        object=obj,
        view=int(view),
        rank=np.arange(K, dtype=np.int64),
        **{"class": list(grasp_class) if grasp_class is not None else None},
        time_s=sc.seconds,
        energy=sc.energies.numpy().astype(np.float64),
        planner_step=sc.plan.steps[sc.order].numpy().astype(np.int64) if K else np.zeros(0, np.int64),
        planner_chain=sc.plan.chains[sc.order].numpy().astype(np.int64) if K else np.zeros(0, np.int64),
        plan_time_s=sc.plan_s,
        score_time_s=sc.score_s,
    )


def surface_facing_poses(
    hand, obj, standoff: float, *, jitter: float = 0.0
) -> Callable[[int, torch.Generator], Tensor]:
    """An `initial_pose` callable for `plan_grasps`: ``(n, generator) -> (n, 4, 4)`` random palm
    orientations, each with its approach direction through the centre of mass (plus a uniform
    offset in [-jitter, jitter]^3 m, so off-centre grasps are tried) and the palm centre `standoff`
    (m) outside the object's surface along that line.  The surface point is the first hit of a ray
    cast on `obj.mesh` from outside; a ray that misses uses the bounding sphere (max_radius).
    Used by the class-seeded labelling so every chain starts at its preshape's palm distance."""
    center = obj.center_of_mass.detach().cpu().double().flatten()
    far = float(obj.max_radius) + 0.05

    def make(n: int, generator: torch.Generator) -> Tensor:
        R = random_rotations(n, generator=generator, dtype=torch.float64)
        aim = center[None].expand(n, 3).clone()
        if jitter > 0:
            aim = aim + (torch.rand(n, 3, generator=generator, dtype=torch.float64) * 2 - 1) * float(jitter)
        T0 = pose_matrix(torch.zeros(n, 3, dtype=hand.dtype), R.to(hand.dtype))
        a = hand.approach_direction(T0).double()
        a = a / a.norm(dim=-1, keepdim=True)
        origins = aim - far * a
        dist = torch.full((n,), float(obj.max_radius), dtype=torch.float64)  # surface distance before `aim`
        try:
            locs, ray_idx, _ = obj.mesh.ray.intersects_location(
                origins.numpy(), a.numpy(), multiple_hits=False
            )
            if len(ray_idx):
                hit = np.linalg.norm(locs - origins.numpy()[ray_idx], axis=1)
                dist[torch.as_tensor(ray_idx)] = torch.as_tensor(far - hit)
        except Exception:  # pragma: no cover - no ray backend: keep the bounding sphere
            pass
        p0 = hand.palm_center(T0).double()  # palm centre offset, rotated
        t = aim - (dist.clamp_min(0.0) + float(standoff))[:, None] * a - p0
        return pose_matrix(t, R).float()

    return make


def finite_or_nan(x) -> float:
    x = float(x)
    return x if math.isfinite(x) else float("nan")
