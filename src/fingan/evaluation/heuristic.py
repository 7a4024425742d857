"""The non-learned samplers of the evaluation protocol: approach-to-first-contact, and the class prior.

`heuristic_grasps` (``method=heuristic``): per view, n grasps with
- a rotation uniform on SO(3) (`fingan.geometry.random_rotations`, seeded): its approach direction
  d = R @ approach_local is uniform on the sphere and its roll about d uniform;
- a grasp class drawn uniformly from the 7 `GRASP_CLASSES` and its class-mean spread (the row of
  `class_joint_table`, as the untrained Multi-FinGAN's class prior q_c), the fingers open (joint
  lower limits);
- the open hand placed with its palm centre on the line c - s d through the object centre c
  (the centre of mass, as `method=multifingan`'s t_init), far enough out that no part of the hand
  can touch (`start_distance`), then moved along +d until its first contact (`first_contact`: the
  first hand surface sample reaching the object's zero level set), backed off by `backoff` (the
  contact tolerance by default);
- then the same refinement, closing and scoring as Multi-FinGAN
  (`fingan.model.sampling.refine_and_score`).

A grasp whose approach line never brings the hand onto the object within `2 * start_distance` of
travel ("miss": only possible when the centre lies outside the object and the hand passes beside
it) stays at its start pose, touching nothing (epsilon 0); it is kept, so every view holds n rows.

`first_contact` is batched: sphere tracing on the object's SDF over all hand surface and feature
samples (`fingan.grasp.approach.contact_points`) of all grasps at once (a step of `safety` x the
smallest signed distance, never less than `min_step`), then bisection of the last step until the
bracket is below `precision` (on the samples that can touch within it).
"""

from __future__ import annotations

import json
import time
from typing import Any, Mapping

import numpy as np
import torch
from torch import Tensor

from ..data.labelling import class_joint_means
from ..geometry import random_rotations
from ..grasp.approach import Contact, approach_poses, approach_standoff, first_contact, start_distance
from ..model.classes import NUM_CLASSES
from ..model.sampling import refine_and_score
from ..paths import resolve


def class_joint_table(source: str | None, cfg_labels: Any) -> Tensor:
    """(7, 7) float32 rad: the class prior q_c, one row per `GRASP_CLASSES` entry.

    source None: the labels' preshapes (`fingan.data.labelling.class_joint_means` without grasps,
    what the data stage gives a class with no grasps); else a generated dataset folder (or its
    manifest.json) whose `class_joint_means` the data stage wrote (the trained model's q_c)."""
    if source is None or str(source) == "":
        return torch.as_tensor(class_joint_means([], [], cfg_labels))
    p = resolve(str(source), what="class_joints (a generated dataset)")
    manifest = p / "manifest.json" if p.is_dir() else p
    try:
        table = json.loads(manifest.read_text())["class_joint_means"]
    except (OSError, json.JSONDecodeError, KeyError) as exc:
        raise ValueError(
            f"class_joints={source}: need a generated dataset folder whose manifest.json holds "
            f"class_joint_means (python -m fingan.generate); reading {manifest} failed: {exc}"
        ) from None
    q = torch.as_tensor(np.asarray(table, dtype=np.float32))
    if q.shape != (NUM_CLASSES, 7) or not torch.isfinite(q).all():
        raise ValueError(
            f"{manifest}: class_joint_means must be finite ({NUM_CLASSES}, 7), got {tuple(q.shape)}"
        )
    return q


@torch.no_grad()
def heuristic_grasps(
    hand,
    obj,
    n: int,
    seed: int,
    *,
    class_joints: Tensor,
    grasp_cfg: Mapping | None = None,
    refine_cfg: Mapping | None = None,
    backoff: float = 0.002,
    margin: float = 0.01,
    min_step: float = 5e-4,
    max_steps: int = 400,
    safety: float = 0.9,
    precision: float = 1e-5,
    score: bool = True,
) -> dict[str, Any]:
    """n approach-to-first-contact grasps of one object (module doc), refined, closed and scored.

    hand: HandModel; obj: GraspObject (sdf, center_of_mass, max_radius); seed: the directions,
    rolls and classes; class_joints (7, 7) rad (`class_joint_table`); backoff m back along -d from
    the first contact; margin m of clearance at the start; the search settings as `first_contact`.
    Returns a dict: record (GraspRecord over the n grasps, or None with score=False), classes (n,)
    long, pose (n, 4, 4) T_object_palm before closing, q_open (n, 7) the open hand searched with,
    q_refined (n, 7), contact (`Contact`), timings (s: search_s, refine_s, score_s + the score's
    split, total_s; n_miss and the iteration counts)."""
    if n < 1:
        raise ValueError(f"heuristic_grasps: n must be >= 1, got {n}")
    if backoff < 0:
        raise ValueError(f"heuristic backoff must be >= 0 m, got {backoff}")
    tm: dict[str, float] = {}
    t_start = t = time.perf_counter()
    gen = torch.Generator().manual_seed(int(seed))
    dtype = hand.dtype
    R = random_rotations(n, generator=gen, dtype=dtype)
    classes = torch.randint(0, NUM_CLASSES, (n,), generator=gen)
    q = hand.joint_lower.to(dtype).repeat(n, 1)  # fingers open
    q[:, 0] = class_joints.to(dtype)[classes, 0]  # the class-mean spread (joint 0)
    q = hand.clamp_joints(q)
    center = obj.center_of_mass.to(dtype)
    distance, contact = approach_standoff(
        hand,
        obj.sdf,
        center,
        R,
        q,
        float(obj.max_radius),
        backoff=backoff,
        margin=margin,
        min_step=min_step,
        max_steps=max_steps,
        safety=safety,
        precision=precision,
    )
    pose = approach_poses(hand, center, R, distance)
    tm["search_s"] = time.perf_counter() - t
    tm["n_miss"] = float((~contact.hit).sum())
    tm["search_steps"] = float(contact.n_steps)
    tm["bisect_steps"] = float(contact.n_bisect)
    pose, ref, record = refine_and_score(
        hand, obj, pose, q, grasp_cfg=grasp_cfg, refine_cfg=refine_cfg, score=score, timings=tm
    )
    tm["total_s"] = time.perf_counter() - t_start
    return {
        "record": record,
        "classes": classes,
        "pose": pose,
        "q_open": q,
        "q_refined": ref.q,
        "contact": contact,
        "timings": tm,
    }


__all__ = [
    "Contact",
    "approach_standoff",
    "approach_poses",
    "class_joint_table",
    "first_contact",
    "heuristic_grasps",
    "start_distance",
]
