"""Penetration depth: how deep the hand and the object reach into each other.

The interpenetration *volume* misses a palm pushed through a thin wall: the wall is thin, so little
volume overlaps however far the palm went. The depth looks from both sides:
- hand in object: the deepest hand sample (surface, interior and feature samples of every link: the
  feature samples trace the links' corners and rims every 2.5 mm) inside the object,
  -d_object(p), from the object's signed distance field;
- object in hand: the deepest object point (surface sample or mesh vertex) inside a hand link, -d_link(T_link^-1 p), from
  each link solid's signed distance field (the grids `interpenetration.cell_table` builds).
`penetration_depth` is the larger of the two, >= 0 (0 = no overlap). A palm 10 mm through a 3 mm
wall reads ~10 mm from the object side, while the hand side sees at most half the wall.
Resolution: the object's surface samples (2048 by default) and mesh vertices
(`GraspObject.depth_points`) and the hand's samples; depths are exact at the samples. With area
samples alone (~5 mm apart) the depth of planner grasps that PyBullet and MuJoCo found 4.6-5.5 mm
deep read 0.05-1.9 mm: rims, edges and the links' corners fall between them; with the vertices and
the links' feature samples they read 2.2-4.2 mm (the rest is the collision geometry's bulge and
margin).
"""

from __future__ import annotations

import numpy as np
import torch

from .fields import DistanceField, as_field, hand_cache
from .interpenetration import cell_table

Tensor = torch.Tensor


@torch.no_grad()
def hand_depth(hand, obj_or_field, pose: Tensor, q: Tensor) -> Tensor:
    """(B,) m: the deepest hand sample inside the object (0 when none is), pose (B, 4, 4), q (B, dof)."""
    field: DistanceField = as_field(obj_or_field)
    pts = torch.cat(
        [hand.surface_positions(pose, q), hand.interior_points(pose, q), hand.feature_points(pose, q)], dim=1
    )  # (B, N, 3)
    B, N = pts.shape[:2]
    bidx = torch.arange(B)[:, None].expand(B, N)
    d = field.distance(pts.reshape(-1, 3), bidx.reshape(-1)).reshape(B, N)
    return (-d).clamp_min(0.0).amax(dim=1)


def link_boxes(hand) -> tuple[Tensor, Tensor]:
    """(lo, hi) (L, 3) each: the axis-aligned bounds of every link solid in its own frame (m), cached."""
    cache = hand_cache(hand)
    if "link_boxes" not in cache:
        b = np.stack([np.asarray(hand.link_meshes[n].bounds, dtype=np.float64) for n in hand.link_names])
        cache["link_boxes"] = tuple(torch.as_tensor(b[:, i], dtype=hand.dtype) for i in (0, 1))
    return cache["link_boxes"]


@torch.no_grad()
def object_depth(hand, object_points: Tensor, pose: Tensor, q: Tensor) -> Tensor:
    """(B,) m: the deepest of `object_points` (S, 3) (object frame) inside a hand link, 0 when none is.

    Per link, only the points inside the link's bounding box are looked up in its SDF grid (a loop
    over the hand's links, never over grasps or points)."""
    tab = cell_table(hand)
    T = hand.link_transforms(hand.pose_matrix(pose).to(hand.dtype), q.to(hand.dtype))  # (B, L, 4, 4)
    B, L = T.shape[:2]
    P = object_points.to(hand.dtype)  # (S, 3)
    out = torch.zeros(B, dtype=hand.dtype)
    R, t = T[..., :3, :3], T[..., :3, 3]
    lo, hi = link_boxes(hand)
    for li in range(L):
        # every point in the link frame at once, R^T (p - t) (one matrix product), then only the
        # points inside the link's bounding box are looked up in its SDF grid
        Rl = R[:, li]  # (B, 3, 3); p^T R - t^T R as one (S, 3) x (3, 3B) product
        local = (P @ Rl.permute(1, 0, 2).reshape(3, 3 * B)).reshape(-1, B, 3) - (t[:, li, None] @ Rl)[:, 0]
        s, b = ((local >= lo[li]) & (local <= hi[li])).all(-1).nonzero(as_tuple=True)  # local: (S, B, 3)
        if not b.numel():
            continue
        d = tab.link_sdf[li].distance(local[s, b])
        depth = (-d).clamp_min(0.0)
        out = torch.maximum(out, torch.zeros_like(out).scatter_reduce(0, b, depth, "amax"))
    return out


@torch.no_grad()
def penetration_depth(
    hand, obj_or_field, pose: Tensor, q: Tensor, object_points: Tensor | None = None
) -> Tensor:
    """(B,) m: max(`hand_depth`, `object_depth`) for pose (B, 4, 4), q (B, dof); `object_points`
    default to the object's `depth_points` (needs a GraspObject then; a bare field gives the hand
    side only)."""
    pose = hand.pose_matrix(pose).to(hand.dtype)
    q = q.to(hand.dtype)
    depth = hand_depth(hand, obj_or_field, pose, q)
    if object_points is None:
        object_points = getattr(obj_or_field, "depth_points", None)
    if object_points is not None and len(object_points):
        depth = torch.maximum(depth, object_depth(hand, object_points, pose, q))
    return depth
