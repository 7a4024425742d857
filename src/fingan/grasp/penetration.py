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

import math

import numpy as np
import torch

from .fields import DistanceField, as_field, hand_cache, inside_boxes
from .groups import LinkGroups, link_cell_groups, padded_groups, place_spheres, sorted_groups
from .interpenetration import cell_table

Tensor = torch.Tensor


# object points are grouped into cubic cells this wide (m) for the link cull in `object_depth`
DEPTH_CELL = 0.0125


# the link solids' samples are grouped by link and by cubic cells this wide (m) in the link's frame,
# so `hand_depth` looks only at the groups whose bounding sphere reaches the object's box
SOLID_GROUP_CELL = 0.02


def solid_sample_groups(hand) -> LinkGroups:
    """`hand.solid_samples` grouped by link and SOLID_GROUP_CELL cell of the link's frame, with
    each group's bounding sphere there (`groups.link_cell_groups`); cached on the hand."""
    cache = hand_cache(hand)
    if "solid_groups" not in cache:
        eye = torch.eye(4, dtype=hand.dtype).expand(1, len(hand.link_names), 4, 4)
        local = hand.solid_samples(eye)[0]  # identity transforms: each sample in its link's frame
        cache["solid_groups"] = link_cell_groups(local, hand.solid_sample_link, SOLID_GROUP_CELL)
    return cache["solid_groups"]


@torch.no_grad()
def hand_depth(hand, obj_or_field, pose: Tensor, q: Tensor, T_links: Tensor | None = None) -> Tensor:
    """(B,) m: the deepest hand sample inside the object (0 when none is), pose (B, 4, 4), q (B, dof);
    `T_links` (B, L, 4, 4), `hand.link_transforms(pose, q)`, when the caller has them.

    Only the samples inside the object's field box (`fields.inside_boxes`: outside it the field is
    >= 0) are looked up, and only the sample groups (`solid_sample_groups`) whose bounding sphere
    reaches that box are placed at all: a grasp that does not penetrate costs a few spheres."""
    field: DistanceField = as_field(obj_or_field)
    T = hand.link_transforms(pose, q) if T_links is None else T_links
    B = T.shape[0]
    box = inside_boxes(field, B, T.dtype)
    out = torch.zeros(B, dtype=T.dtype)
    if box is None:
        pts = hand.solid_samples(T)  # (B, N, 3)
        N = pts.shape[1]
        b = torch.arange(B)[:, None].expand(B, N).reshape(-1)
        sel = pts.reshape(-1, 3)
    else:
        tab = solid_sample_groups(hand)
        centre, radius = place_spheres(tab, T)  # (B, G, 3), (B, G)
        gap = (centre - centre.clamp(box[:, None, 0], box[:, None, 1])).norm(dim=-1)
        gb, g = (gap <= radius).nonzero(as_tuple=True)  # (grasp, group) pairs that reach the box
        Tg = T.flatten(0, 1).index_select(0, gb * T.shape[1] + tab.link.index_select(0, g))  # (P, 4, 4)
        pts = tab.points.index_select(0, g) @ Tg[:, :3, :3].transpose(1, 2) + Tg[:, None, :3, 3]
        bx = box.index_select(0, gb)[:, None]  # (P, 1, 2, 3)
        inside = ((pts >= bx[..., 0, :]) & (pts <= bx[..., 1, :])).all(-1) & tab.valid.index_select(0, g)
        p, m = inside.nonzero(as_tuple=True)
        b, sel = gb[p], pts[p, m]
    if not b.numel():
        return out
    depth = (-field.distance(sel, b)).clamp_min(0.0)
    return out.scatter_reduce(0, b, depth.to(out.dtype), "amax")


def link_boxes(hand) -> tuple[Tensor, Tensor]:
    """(lo, hi) (L, 3) each: the axis-aligned bounds of every link solid in its own frame (m), cached."""
    cache = hand_cache(hand)
    if "link_boxes" not in cache:
        b = np.stack([np.asarray(hand.link_meshes[n].bounds, dtype=np.float64) for n in hand.link_names])
        cache["link_boxes"] = tuple(torch.as_tensor(b[:, i], dtype=hand.dtype) for i in (0, 1))
    return cache["link_boxes"]


def point_cells(points: Tensor, cell: float = DEPTH_CELL) -> tuple[Tensor, Tensor, Tensor]:
    """Group points (S, 3) into cubic cells `cell` m wide: (padded (K, M, 3) each cell's points,
    padded with zeros; valid (K, M) bool, False for the padding; centre (K, 3) m). Every point lies
    within sqrt(3)/2 * cell of its cell's centre."""
    key = torch.floor(points / cell).long()
    uniq, inverse = torch.unique(key, dim=0, return_inverse=True)
    padded, valid = padded_groups(points, sorted_groups(inverse, len(uniq)))
    return padded, valid, (uniq.to(points.dtype) + 0.5) * cell


@torch.no_grad()
def object_depth(
    hand, object_points: Tensor, pose: Tensor, q: Tensor, T_links: Tensor | None = None
) -> Tensor:
    """(B,) m: the deepest of `object_points` (S, 3) (object frame) inside a hand link, 0 when none is.

    Coarse to fine, a loop over the hand's links, never over grasps or points: the points are
    grouped into cells (`point_cells`); per link, the cells whose bounding sphere reaches the link's
    bounding box (in the link's frame, for every grasp at once) are kept, and only their points
    inside the box are looked up in the link's SDF grid. The cull is exact: a point inside the link
    is inside its box, and so is within its cell's sphere of the box."""
    tab = cell_table(hand)
    T = (
        hand.link_transforms(hand.pose_matrix(pose).to(hand.dtype), q.to(hand.dtype))
        if T_links is None
        else T_links
    )
    B, L = T.shape[:2]
    P = object_points.to(hand.dtype)  # (S, 3)
    out = torch.zeros(B, dtype=hand.dtype)
    if not len(P):
        return out
    padded, valid, centre = point_cells(P)
    reach = 0.5 * math.sqrt(3.0) * DEPTH_CELL + 1e-6  # a cell's points lie within this of its centre
    R, t = T[..., :3, :3], T[..., :3, 3]
    lo, hi = link_boxes(hand)
    for li in range(L):
        Rl, tl = R[:, li], t[:, li]  # (B, 3, 3), (B, 3)
        # cell centres in the link frame, R^T (c - t) for every grasp: one (K, 3) x (3, 3B) product
        rotated = (centre @ Rl.permute(1, 0, 2).reshape(3, 3 * B)).reshape(-1, B, 3)
        local_c = rotated - (tl[:, None] @ Rl)[:, 0]
        gap = (local_c - local_c.clamp(lo[li], hi[li])).norm(dim=-1)  # (K, B): centre to the box
        k, b = (gap <= reach).nonzero(as_tuple=True)
        if not k.numel():
            continue
        # the kept (cell, grasp) pairs' points in the link frame, R^T (p - t): one batched product
        local = (padded.index_select(0, k) - tl.index_select(0, b)[:, None]) @ Rl.index_select(0, b)
        inside = ((local >= lo[li]) & (local <= hi[li])).all(-1) & valid.index_select(0, k)
        pk, pm = inside.nonzero(as_tuple=True)
        if not pk.numel():
            continue
        depth = (-tab.link_sdf[li].distance(local[pk, pm])).clamp_min(0.0)
        out = torch.maximum(out, torch.zeros_like(out).scatter_reduce(0, b[pk], depth, "amax"))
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
    T = hand.link_transforms(pose, q)
    depth = hand_depth(hand, obj_or_field, pose, q, T_links=T)
    if object_points is None:
        object_points = getattr(obj_or_field, "depth_points", None)
    if object_points is not None and len(object_points):
        depth = torch.maximum(depth, object_depth(hand, object_points, pose, q, T_links=T))
    return depth
