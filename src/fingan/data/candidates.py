"""Planner candidates, closed and scored: the step shared by `fingan.plan` and `fingan.generate`.

`plan_and_score` runs the annealing planner (`fingan.baseline.plan_grasps`, open-hand states),
closes the hand on every candidate and scores it (`fingan.grasp.evaluate_grasps`), and ranks
the candidates by Ferrari–Canny epsilon after closing (descending; ties, e.g. the many
epsilon = 0 grasps, broken by the planner's energy, ascending).  `candidate_rows` turns the
result into the columns of a results table (docs/conventions.md, "Results").
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch

from ..geometry import pose_matrix, random_rotations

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


def rank_by_epsilon(epsilon: Tensor, energy: Tensor) -> Tensor:
    """(K,) long permutation: epsilon descending, ties by energy ascending (stable)."""
    e = energy.double()
    by_energy = torch.argsort(e, stable=True)
    by_eps = torch.argsort(-epsilon.double()[by_energy], stable=True)
    return by_energy[by_eps]


def _index_record(record, idx: Tensor):
    """A GraspRecord restricted / reordered to the grasps `idx`."""
    from ..grasp.evaluate import GraspRecord

    return GraspRecord(pose=record.pose[idx], q=record.q[idx], q_closed=record.q_closed[idx],
                       contacts=record.contacts[idx], epsilon=record.epsilon[idx], volume=record.volume[idx],
                       legacy_epsilon=record.legacy_epsilon[idx],
                       interpenetration_cm3=record.interpenetration_cm3[idx], n_contacts=record.n_contacts[idx],
                       friction=record.friction, timings=dict(record.timings))


def evaluate_in_batches(hand, obj, pose: Tensor, q: Tensor, cfg_grasp, batch: int | None = None):
    """`evaluate_grasps` over chunks of at most `batch` grasps (bounded memory), concatenated."""
    from ..grasp import evaluate_grasps
    from ..grasp.contacts import Contacts
    from ..grasp.evaluate import GraspRecord

    K = pose.shape[0]
    if not batch or K <= batch:
        return evaluate_grasps(hand, obj, pose, q, cfg_grasp)
    parts = [evaluate_grasps(hand, obj, pose[i:i + batch], q[i:i + batch], cfg_grasp) for i in range(0, K, batch)]
    cat = lambda name: torch.cat([getattr(p, name) for p in parts])  # noqa: E731
    c = Contacts(*(torch.cat([getattr(p.contacts, f) for p in parts]) for f in
                   ("points", "normals", "link", "depth", "mask")))
    timings = {k: sum(p.timings.get(k, 0.0) for p in parts) for k in parts[0].timings}
    return GraspRecord(pose=cat("pose"), q=cat("q"), q_closed=cat("q_closed"), contacts=c, epsilon=cat("epsilon"),
                       volume=cat("volume"), legacy_epsilon=cat("legacy_epsilon"),
                       interpenetration_cm3=cat("interpenetration_cm3"), n_contacts=cat("n_contacts"),
                       friction=parts[0].friction, timings=timings)


def plan_and_score(hand, obj, cfg_baseline, cfg_grasp, *, seed: int, initial_q: Tensor | None = None,
                   initial_pose: Tensor | Callable | None = None, eval_batch: int | None = 128,
                   joint_limits=None) -> ScoredCandidates:
    """Plan on `obj`, close and score every candidate, rank by epsilon (see module doc).

    cfg_baseline: the `baseline=annealing` node; cfg_grasp: the `grasp` node; initial_q (7,) or
    (n_chains, 7), initial_pose and joint_limits as `plan_grasps`.  With no candidate (every state collided) the
    result is empty (K = 0).
    """
    from ..baseline import plan_grasps

    t0 = time.perf_counter()
    plan = plan_grasps(hand, obj, cfg_baseline, seed=int(seed), initial_q=initial_q, initial_pose=initial_pose,
                       joint_limits=joint_limits)
    plan_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    if len(plan) == 0:
        from ..grasp import evaluate_grasps

        record = evaluate_grasps(hand, obj, torch.eye(4).expand(0, 4, 4), torch.zeros(0, 7), cfg_grasp)
        order = torch.zeros(0, dtype=torch.long)
    else:
        record = evaluate_in_batches(hand, obj, plan.poses, plan.q, cfg_grasp, eval_batch)
        order = rank_by_epsilon(record.epsilon, plan.energies)
        record = _index_record(record, order)
    score_s = time.perf_counter() - t0
    energies = plan.energies[order].double() if len(plan) else torch.zeros(0, dtype=torch.float64)
    return ScoredCandidates(plan=plan, record=record, order=order, energies=energies, plan_s=plan_s, score_s=score_s)


def candidate_rows(sc: ScoredCandidates, *, method: str, dataset: str, obj: str, view: int = -1,
                   grasp_class: list | None = None) -> dict[str, Any]:
    """Table columns (one entry per ranked candidate): `GraspRecord.rows()` plus method, dataset,
    object, view, rank (0 = best epsilon), class, energy, planner step/chain, and the times:
    `time_s` (the whole run: planning + closing + scoring, s), `plan_time_s`, `score_time_s`."""
    K = len(sc)
    rows = sc.record.rows() if K else {k: [] for k in ("epsilon", "volume", "legacy_epsilon", "interpenetration_cm3",
                                                        "n_contacts", "pose_t", "pose_r", "q", "q_open", "friction")}
    rows.update({
        "method": [method] * K, "dataset": [dataset] * K, "object": [obj] * K, "view": np.full(K, int(view)),
        "rank": np.arange(K, dtype=np.int64),
        "class": list(grasp_class) if grasp_class is not None else [None] * K,
        "energy": sc.energies.numpy().astype(np.float64),
        "planner_step": sc.plan.steps[sc.order].numpy().astype(np.int64) if K else np.zeros(0, np.int64),
        "planner_chain": sc.plan.chains[sc.order].numpy().astype(np.int64) if K else np.zeros(0, np.int64),
        "time_s": np.full(K, sc.seconds), "plan_time_s": np.full(K, sc.plan_s), "score_time_s": np.full(K, sc.score_s),
    })
    return rows


def surface_facing_poses(hand, obj, standoff: float, *, jitter: float = 0.0) -> Callable[[int, torch.Generator], Tensor]:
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
            locs, ray_idx, _ = obj.mesh.ray.intersects_location(origins.numpy(), a.numpy(), multiple_hits=False)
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
