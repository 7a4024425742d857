"""The finger refinement layer of Multi-FinGAN: parameter-free, differentiable (straight-through).

Per finger, the proximal joint is swept within its limits until the finger comes within the
offset `epsilon` (5 mm) of the object, then the distal joint the same way (the close-hand
primitive `fingan.grasp.close_fingers` with `stop_distance=offset` and `distal_coupling=0`: the
paper treats the 7 joints as independent).  A finger that touches therefore ends with its
clearance in (offset, t_d], t_d the contact threshold (`refine.t_d`); a finger that never gets
near the object ends at its joint limit.  The spread is not moved.

Where the sweep starts (`refine.start`): "open" (default) opens the fingers to their lower limits
first and closes from there, as the real hand and GraspIt's autoGrasp do, so a finger that the
generator put inside the object is pulled out and closed onto the surface instead of being left
inside (a sweep that starts in contact cannot move); "coarse" starts from q_r as the paper's text
reads.

Gradient: the sweep itself has no useful derivative, so it runs without gradient and is added
as a constant,  q* = q_r + (q_closed - q_r).detach().  The value of q* is the closed joint vector;
d q* / d q_r = I wherever q* depends on q_r: every joint within its limits with start="coarse"
(the paper; the released code gave the finger joints zero gradient and never swept the distal
joint at test time, this one does both), only the spread with start="open" (the swept fingers
then do not depend on q_r; an identity gradient there would push q_r's fingers without bound).
The losses evaluated at (t, r, q*) reach t and r through the hand's forward kinematics.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping, NamedTuple

import torch
from torch import Tensor

from ..grasp import as_field, close_fingers
from ..grasp.approach import PALM_MODES
from ..schemas import RefineConfig, RefineOverrides, settings


# refine.palm (`fingan.grasp.approach.PALM_MODES`, `place_palm`): "keep" leaves the palm where the
# sampler put it (the paper); "retreat" moves a palm whose open hand is inside the object back along
# its approach to first contact before the fingers close, so that no sampler's grasp starts inside;
# "contact" moves every open hand to its first contact, forward as well as back. A test-time step of
# the shared tail (`fingan.model.sampling.refine_and_score`): training's losses see the generated pose.


class Refined(NamedTuple):
    """q (B, 7) rad: q* (value = q_closed, gradient identity to q_r); q_closed (B, 7) detached; dq (B, 7)."""

    q: Tensor
    q_closed: Tensor
    dq: Tensor


def refine_settings(cfg: Mapping | None) -> dict[str, Any]:
    """`cfg.refine` (conf/train.yaml) over the defaults (`fingan.schemas.RefineConfig`)."""
    out = dataclasses.asdict(settings(RefineConfig, cfg))
    if not 0 <= float(out["offset"]) < float(out["t_d"]):
        raise ValueError(f"refine: need 0 <= offset < t_d, got offset={out['offset']} t_d={out['t_d']}")
    if out["palm"] not in PALM_MODES:
        raise ValueError(f"refine.palm must be one of {PALM_MODES}, got {out['palm']!r}")
    if not float(out["approach_travel"]) > 0:
        raise ValueError(f"refine.approach_travel must be > 0 m, got {out['approach_travel']}")
    return out


def with_overrides(base: Mapping | None, overrides: Mapping | None) -> dict[str, Any]:
    """A checkpoint's `refine` settings with the command's `refine.*` overrides (conf/sample.yaml,
    conf/evaluate.yaml: `fingan.schemas.RefineOverrides`, null = the checkpoint's value) on top."""
    over = settings(RefineOverrides, overrides)
    return {**dict(base or {}), **{k: v for k, v in dataclasses.asdict(over).items() if v is not None}}


def refine_fingers(hand, field, pose: Tensor, q_r: Tensor, cfg: Mapping | None = None) -> Refined:
    """Close every finger of B coarse grasps to `offset` from the object, straight-through.

    hand: HandModel; field: a distance field with `query(points, batch_index)` (e.g.
    `fingan.grasp.MultiObjectField` for a batch over several objects) or a GraspObject/SDFGrid;
    pose (B, 4, 4) T_object_palm (may carry gradient; the sweep uses its value); q_r (B, 7) rad,
    the generator's joints (not necessarily within the limits); cfg: `refine` settings
    (offset m, t_d m, steps, bisect, sample_spacing m).
    Returns `Refined(q, q_closed, dq)` with q = q_r + dq, dq = (q_closed - q_r) detached.
    """
    s = refine_settings(cfg)
    with torch.no_grad():
        q_start = q_r.detach().to(hand.dtype).clone()
        if s["start"] == "open":
            q_start = hand.open_fingers(q_start)
        elif s["start"] != "coarse":
            raise ValueError(f"refine.start must be 'open' or 'coarse', got {s['start']!r}")
        q_closed = close_fingers(
            hand,
            field,
            pose.detach().to(hand.dtype),
            q_start,
            stop_distance=float(s["offset"]),
            distal_coupling=0.0,
            steps=int(s["steps"]),
            bisect=int(s["bisect"]),
            sample_spacing=float(s["sample_spacing"]),
        )
        q_closed = q_closed.to(q_r.dtype)
        dq = q_closed - q_r.detach()
    # Straight-through only where q* depends on q_r: within the joint limits (a sweep starts from
    # the clamped q_r), and, with start=open, on the spread alone (the swept finger joints are
    # then independent of q_r).  An identity gradient elsewhere has nothing to act on: it drives
    # q_r without bound, and the shared hidden layers with it (training diverges).
    lower, upper = hand.joint_lower.to(q_r), hand.joint_upper.to(q_r)
    live = (q_r.detach() >= lower) & (q_r.detach() <= upper)
    if s["start"] == "open":
        live[:, hand.finger_joints] = False
    q_star = q_closed + torch.where(live, q_r - q_r.detach(), torch.zeros_like(q_r))
    return Refined(q=q_star, q_closed=q_closed, dq=dq)


@torch.no_grad()
def finger_clearance(hand, field, pose: Tensor, q: Tensor) -> Tensor:
    """(B, F) smallest signed distance of each finger's moving surface samples (proximal and
    distal links) to the object, metres; `field.query(points, batch_index)` as in `refine_fingers`."""
    fld = as_field(field)
    pts, _ = hand.surface_points(pose, q)
    B = pts.shape[0]
    d = fld.distance(pts, torch.arange(B, device=pts.device)[:, None].expand(pts.shape[:-1]))
    out = []
    for f in hand.fingers:
        m = f.surface_mask_proximal.to(d.device)
        out.append(d[:, m].min(-1).values)
    return torch.stack(out, -1)
