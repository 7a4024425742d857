"""Interpenetration volume: how much of the hand's solid links lies inside the object.

Each link's solid is covered by a regular grid of interior samples (the hand model's
`interior_points`, `interior_volume` m^3 each, summing to the link's volume).  Each sample
stands for a cell of side h; the part of the cell inside both the link and the object is
estimated along one line through the cell centre: the object occupies signed distances below
0 (distance d at the centre), the link extends `depth` (the centre's distance to the link's own
surface) beyond the centre, so the overlap fraction is
    clamp(min(depth, h/2) - max(d, -h/2), 0, h) / h.
Deep in the link this is clamp(1/2 - d/h, 0, 1), exact for a plane parallel to a cell face; at a
link face that rests on the object surface it is 0, so touching is not counted as overlap and
shallow overlaps are measured below the grid spacing.  Links whose bounding sphere is clear of
the object are skipped.

Note: where two link solids overlap (the knuckles and the palm at some spreads), an object inside
both is counted twice; the overlap is small and constant, see the hand model.
"""

from __future__ import annotations

import torch

from .fields import DistanceField, as_field

Tensor = torch.Tensor


def _interior_table(hand):
    cached = getattr(hand, "_interior_table", None)
    if cached is not None:
        return cached
    L = len(hand.link_names)
    counts = torch.bincount(hand.interior_link, minlength=L)
    mmax = int(counts.max())
    local = torch.zeros(L, mmax, 3, dtype=hand.dtype)
    vol = torch.zeros(L, mmax, dtype=hand.dtype)
    centre = torch.zeros(L, 3, dtype=hand.dtype)
    radius = torch.zeros(L, dtype=hand.dtype)
    cell = torch.zeros(L, dtype=hand.dtype)
    depth = torch.zeros(L, mmax, dtype=hand.dtype)
    for li in range(L):
        w = (hand.interior_link == li).nonzero().squeeze(-1)
        if len(w) == 0:
            continue
        p = hand._int_local[w]
        local[li, : len(w)] = p
        vol[li, : len(w)] = hand.interior_volume[w]
        lo, hi = p.min(0).values, p.max(0).values
        centre[li] = (lo + hi) / 2
        h = float(hand.interior_volume[w].mean()) ** (1 / 3)
        cell[li] = h
        radius[li] = (p - centre[li]).norm(dim=-1).max() + h  # cells reach h/2*sqrt(3) < h past centres
        mesh = hand.link_meshes[hand.link_names[li]]
        _, dist, _ = mesh.nearest.on_surface(p.double().numpy())
        depth[li, : len(w)] = torch.as_tensor(dist, dtype=hand.dtype)
    hand._interior_table = (local, vol, centre, radius, cell, depth)
    return hand._interior_table


@torch.no_grad()
def interpenetration_volume(hand, obj_or_field, pose: Tensor, q: Tensor) -> Tensor:
    """Volume (B,) in m^3 of the hand's links inside the object, at pose (B, 4, 4) and q (B, 7)."""
    field: DistanceField = as_field(obj_or_field)
    local, vol, centre, radius, cell, depth = _interior_table(hand)
    T = hand.link_transforms(pose, q)                                   # (B, L, 4, 4)
    B, L = T.shape[:2]
    c = (T[..., :3, :3] @ centre[None, :, :, None]).squeeze(-1) + T[..., :3, 3]
    bidx = torch.arange(B)[:, None].expand(B, L)
    dc = field.query(c, bidx)[0]
    near = (dc < radius[None]).nonzero(as_tuple=True)                  # links that may overlap
    out = torch.zeros(B, dtype=hand.dtype)
    if near[0].numel():
        b, li = near
        Tn = T[b, li]
        p = local[li] @ Tn[:, :3, :3].transpose(-1, -2) + Tn[:, None, :3, 3]
        d = field.query(p, b[:, None].expand(p.shape[:-1]))[0]
        h = cell[li][:, None]
        frac = (torch.minimum(depth[li], h / 2) - torch.maximum(d, -h / 2)).clamp(min=0.0) / h
        frac = frac.clamp(max=1.0)
        out.index_add_(0, b, (frac * vol[li]).sum(-1))
    return out
