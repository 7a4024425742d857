"""Class-seeded grasp labelling: the planner's grasps of each grasp type on one object.

For every class c (GRASP_CLASSES order) the annealing planner runs seeded from c's preshape
(`preshape_q`: spread, equal finger flexion) with every chain starting palm-towards-the-centre
of mass at the preshape's `standoff` from the object's surface (`surface_facing_poses`).
Spread choice (`generate.spread`):
- ``band`` (default): the posture search keeps the spread joint inside c's spread band
  (`plan_grasps(joint_limits=...)`; the flexion and the pose search freely), so each run
  explores only grasps that can be of type c;
- ``free``: the spread is only seeded, not held; the rule filter below discards the rest.
With `generate.palm=contact` (or retreat) every candidate's open hand is first moved along its
approach to first contact, as the evaluation's `refine.palm`. Every candidate is closed and
scored (`score_staged`: `evaluate_grasps`' steps, cheapest filters first) and kept for class c
when it
1. satisfies c's rule (`class_rule_mask` on the contacts of the closed grasp),
2. is force-closure (epsilon > `min_epsilon`, default 0), and
3. interpenetrates less than `max_interpenetration_cm3`;
at most `max_grasps_per_class` kept grasps per class (best epsilon first).  The object's
feasible set is the classes with at least one kept grasp.

Contact roles for the rules: the palm link and the two knuckle links (they sit on the palm and
only touch an object pressed into the palm) are PALM; proximal and distal finger links are
PROXIMAL / DISTAL of their finger.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from ..geometry import invert_pose, transform_points
from ..grasp import close_fingers, find_contacts, interpenetration_volume
from ..grasp.approach import PALM_MODES, place_palm
from ..grasp.quality import epsilon_quality_batch
from ..grasp.scoring import _settings
from ..baseline import plan_grasps
from ..results import rank_order
from ..schemas import GraspConfig
from .candidates import surface_facing_poses
from .classes import GRASP_CLASSES, NUM_CLASSES
from .class_rules import DISTAL, PALM, PROXIMAL, class_rule_mask, preshape_q, summarize_contacts

Tensor = torch.Tensor


def link_tables(hand) -> tuple[Tensor, Tensor]:
    """(link_role (L,), link_finger (L,)) long over `hand.link_names` (see module doc; -1 = none)."""
    L = len(hand.link_names)
    role = torch.full((L,), -1, dtype=torch.long)
    finger = torch.full((L,), -1, dtype=torch.long)
    base = getattr(hand, "base_link", None) or hand.link_names[0]
    if base in hand.link_names:
        role[hand.link_names.index(base)] = PALM
    for fi, f in enumerate(hand.fingers):
        if f.knuckle_link:
            role[hand.link_names.index(f.knuckle_link)] = PALM
        role[hand.link_names.index(f.proximal_link)] = PROXIMAL
        finger[hand.link_names.index(f.proximal_link)] = fi
        role[hand.link_names.index(f.distal_link)] = DISTAL
        finger[hand.link_names.index(f.distal_link)] = fi
    return role, finger


def contact_class_mask(hand, pose: Tensor, q_closed: Tensor, contacts, cfg_labels) -> Tensor:
    """(B, 7) bool: which class rules each closed grasp satisfies, from its contacts.

    pose (B, 4, 4) T_object_palm; q_closed (B, 7); contacts: `fingan.grasp.Contacts` (object frame)."""
    if pose.shape[0] == 0:
        return torch.zeros(0, NUM_CLASSES, dtype=torch.bool)
    role, finger = link_tables(hand)
    pts_palm = transform_points(invert_pose(pose.double())[:, None], contacts.points.double())
    s = summarize_contacts(q_closed.double(), pts_palm, contacts.link, contacts.mask, role, finger)
    return class_rule_mask(s, cfg_labels)


def recheck_class_mask(hand, obj, pose: Tensor, q_closed: Tensor, cfg_labels, cfg_grasp) -> Tensor:
    """(B, 7) class-rule mask recomputed from stored arrays: contacts of (pose, q_closed) found
    again with the grasp config's contact settings (no closing), then the rules."""
    g = dict(cfg_grasp or {})
    c = find_contacts(
        hand,
        obj.sdf,
        pose.to(hand.dtype),
        q_closed.to(hand.dtype),
        tolerance=float(g.get("contact_tolerance", GraspConfig.contact_tolerance)),
        band_in=g.get("contact_band_in", GraspConfig.contact_band_in),
        cluster_radius=float(g.get("cluster_radius", 0.01)),
        max_per_link=int(g.get("max_contacts_per_link", 2)),
    )
    return contact_class_mask(hand, pose, q_closed, c, cfg_labels)


@torch.no_grad()
def score_staged(
    hand,
    obj,
    pose: Tensor,
    q: Tensor,
    cfg_grasp,
    cfg_labels,
    c: int,
    *,
    min_epsilon: float = 0.0,
    max_interpenetration_cm3: float = 1.0,
) -> dict[str, Tensor]:
    """Close and score B open grasps for class index `c`, cheapest filters first.

    The same steps and settings as `fingan.grasp.evaluate_grasps` (close, contacts, epsilon,
    interpenetration), but the interpenetration volume (the costliest step, ~0.1 s per grasp
    here) is computed only for grasps that already pass c's rule and are force-closure; the
    others get NaN.  Returns q_closed (B,7), epsilon (B,), interpenetration_cm3 (B,),
    n_contacts (B,), rule / force_closure / keep (B,) bool.
    """
    s = _settings(cfg_grasp)
    B = pose.shape[0]
    pose = pose.to(hand.dtype)
    if B == 0:
        z = torch.zeros(0)
        zb = torch.zeros(0, dtype=torch.bool)
        return dict(
            q_closed=torch.zeros(0, 7),
            epsilon=z,
            interpenetration_cm3=z,
            n_contacts=z.long(),
            rule=zb,
            force_closure=zb,
            keep=zb,
        )
    qc = close_fingers(hand, obj.sdf, pose, q.to(hand.dtype), **s["close"])
    contacts = find_contacts(
        hand,
        obj.sdf,
        pose,
        qc,
        tolerance=float(s["contact_tolerance"]),
        band_in=s["contact_band_in"],
        cluster_radius=float(s["cluster_radius"]),
        max_per_link=int(s["max_contacts_per_link"]),
    )
    rule = contact_class_mask(hand, pose, qc, contacts, cfg_labels)[:, c]
    radius = float(s["torque_radius"]) if s["torque_radius"] is not None else float(obj.max_radius)
    centre = obj.center_of_mass.detach().cpu().numpy().astype(np.float64)
    eps = torch.zeros(B, dtype=torch.float32)
    if bool(rule.any()):  # epsilon only where the rule holds
        r = rule.nonzero().squeeze(-1)
        e, _ = epsilon_quality_batch(
            contacts.points[r].double().numpy(),
            contacts.normals[r].double().numpy(),
            contacts.mask[r].numpy(),
            friction=float(s["friction"]),
            torque_radius=radius,
            center=centre,
            cone_edges=int(s["cone_edges"]),
            n_jobs=1,
            volume="none",
        )
        eps[r] = torch.as_tensor(np.asarray(e), dtype=torch.float32)
    fc = eps > float(min_epsilon)
    pen = torch.full((B,), float("nan"))
    cand = (rule & fc).nonzero().squeeze(-1)
    if cand.numel():
        pen[cand] = (interpenetration_volume(hand, obj.sdf, pose[cand], qc[cand]) * 1e6).float().cpu()
    keep = rule & fc & (pen < float(max_interpenetration_cm3))
    return dict(
        q_closed=qc.cpu().float(),
        epsilon=eps,
        interpenetration_cm3=pen,
        n_contacts=contacts.count.cpu(),
        rule=rule,
        force_closure=fc,
        keep=keep,
    )


@dataclass
class LabelledGrasps:
    """Kept grasps of one object, all classes together (G grasps), plus per-class bookkeeping.

    pose (G,4,4) float32; q (G,7) closed; q_open (G,7); grasp_class (G,) long; epsilon,
    interpenetration_cm3 (G,) float32; n_contacts (G,) long; feasible (7,) bool;
    stats: per class {tried, rule, force_closure, kept, seconds}.
    """

    pose: Tensor
    q: Tensor
    q_open: Tensor
    grasp_class: Tensor
    epsilon: Tensor
    interpenetration_cm3: Tensor
    n_contacts: Tensor
    feasible: Tensor
    stats: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.grasp_class.shape[0])

    def class_counts(self) -> dict[str, int]:
        n = torch.bincount(self.grasp_class, minlength=NUM_CLASSES)
        return {c: int(n[i]) for i, c in enumerate(GRASP_CLASSES)}


def spread_band(cfg_labels, name: str) -> tuple[float, float]:
    lo, hi = (float(x) for x in cfg_labels.spread_bands[cfg_labels.rules[name].spread])
    return lo, hi


def label_object(
    hand,
    obj,
    cfg_baseline,
    cfg_grasp,
    cfg_labels,
    *,
    seed: int,
    classes=None,
    spread: str = "band",
    max_interpenetration_cm3: float = 1.0,
    min_epsilon: float = 0.0,
    max_grasps_per_class: int | None = 50,
    jitter: float = 0.01,
    eval_batch: int | None = 128,
    palm: str = "keep",
    approach_travel: float = 0.1,
) -> LabelledGrasps:
    """Class-seeded planner grasps of `obj` that pass their class rule (see module doc).

    classes: names to try (default all 7); seed: the run seed (class c uses seed * 1000 + c).
    palm: every candidate's palm placed as the samplers' `refine.palm` before it is closed
    (`place_palm`, `grasp.contact_tolerance` short of first contact; "contact": GraspIt's approach
    to contact, forward at most `approach_travel` m); "keep" (the paper) scores the planner's states.
    """
    if palm not in PALM_MODES:
        raise ValueError(f"generate.palm must be one of {PALM_MODES}, got {palm!r}")
    backoff = float(_settings(cfg_grasp)["contact_tolerance"])
    names = list(GRASP_CLASSES) if classes is None else [str(c) for c in classes]
    unknown = [c for c in names if c not in GRASP_CLASSES]
    if unknown:
        raise ValueError(f"unknown grasp classes {unknown}; choose from {list(GRASP_CLASSES)}")
    if spread not in ("band", "free"):
        raise ValueError(f"generate.spread must be 'band' or 'free', got {spread!r}")
    lo_hand = torch.as_tensor(hand.joint_lower, dtype=torch.float32).flatten().cpu()
    hi_hand = torch.as_tensor(hand.joint_upper, dtype=torch.float32).flatten().cpu()
    parts: dict[str, list[Tensor]] = {k: [] for k in ("pose", "q", "q_open", "cls", "eps", "pen", "nc")}
    stats: dict[str, dict[str, Any]] = {}
    for name in names:
        c = GRASP_CLASSES.index(name)
        start = time.perf_counter()
        q0 = preshape_q(cfg_labels, name)
        limits = None
        if spread == "band":
            lo, hi = spread_band(cfg_labels, name)
            lo_c, hi_c = lo_hand.clone(), hi_hand.clone()
            lo_c[0], hi_c[0] = max(lo, float(lo_hand[0])), min(hi, float(hi_hand[0]))
            limits = (lo_c, hi_c)
            q0 = q0.clone()
            q0[0] = q0[0].clamp(lo_c[0], hi_c[0])
        standoff = float(cfg_labels.preshapes[name].get("standoff", 0.01))
        plan = plan_grasps(
            hand,
            obj,
            cfg_baseline,
            seed=int(seed) * 1000 + c,
            initial_q=q0,
            initial_pose=surface_facing_poses(hand, obj, standoff, jitter=jitter),
            joint_limits=limits,
        )
        poses = plan.poses
        if palm != "keep" and len(plan):
            poses, _ = place_palm(
                hand, obj.sdf, poses, plan.q, palm, backoff=backoff, max_travel=float(approach_travel)
            )
            poses = poses.to(plan.poses.dtype)
        sg = score_staged(
            hand,
            obj,
            poses,
            plan.q,
            cfg_grasp,
            cfg_labels,
            c,
            min_epsilon=min_epsilon,
            max_interpenetration_cm3=max_interpenetration_cm3,
        )
        rule, fc, ok = sg["rule"], sg["force_closure"], sg["keep"]
        # Epsilon order (descending), ties by the planner's energy.
        order = (
            torch.as_tensor(rank_order(sg["epsilon"], plan.energies))
            if len(plan)
            else torch.zeros(0, dtype=torch.long)
        )
        ok_sorted = order[ok[order]]
        rec = sg
        idx = ok_sorted
        if max_grasps_per_class:
            idx = idx[: int(max_grasps_per_class)]
        parts["pose"].append(poses[idx].float())
        parts["q"].append(rec["q_closed"][idx].float())
        parts["q_open"].append(plan.q[idx].float())
        parts["cls"].append(torch.full((len(idx),), c, dtype=torch.long))
        parts["eps"].append(rec["epsilon"][idx].float())
        parts["pen"].append(rec["interpenetration_cm3"][idx].float())
        parts["nc"].append(rec["n_contacts"][idx].long())
        stats[name] = {
            "tried": len(plan),
            "rule": int(rule.sum()),
            "force_closure": int(fc.sum()),
            "rule_and_fc": int((rule & fc).sum()),
            "kept": int(len(idx)),
            "seconds": time.perf_counter() - start,
        }
    cat = lambda k, shape, dt: torch.cat(parts[k]) if parts[k] else torch.zeros(shape, dtype=dt)  # noqa: E731
    cls = cat("cls", (0,), torch.long)
    feasible = torch.bincount(cls, minlength=NUM_CLASSES) > 0
    return LabelledGrasps(
        pose=cat("pose", (0, 4, 4), torch.float32),
        q=cat("q", (0, 7), torch.float32),
        q_open=cat("q_open", (0, 7), torch.float32),
        grasp_class=cls,
        epsilon=cat("eps", (0,), torch.float32),
        interpenetration_cm3=cat("pen", (0,), torch.float32),
        n_contacts=cat("nc", (0,), torch.long),
        feasible=feasible,
        stats=stats,
    )


def class_joint_means(grasp_q: list[np.ndarray], grasp_class: list[np.ndarray], cfg_labels) -> np.ndarray:
    """(7, 7) float32: row c = mean closed q of class c over the given grasps (the TRAIN split's);
    a class without grasps gets its preshape (`preshape_q`)."""
    out = np.stack([preshape_q(cfg_labels, n).numpy() for n in GRASP_CLASSES]).astype(np.float64)
    if grasp_q:
        q = np.concatenate([np.asarray(x, dtype=np.float64).reshape(-1, 7) for x in grasp_q])
        c = np.concatenate([np.asarray(x, dtype=np.int64).reshape(-1) for x in grasp_class])
        for i in range(NUM_CLASSES):
            if (c == i).any():
                out[i] = q[c == i].mean(0)
    return out.astype(np.float32)
