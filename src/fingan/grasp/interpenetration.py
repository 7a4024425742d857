"""Interpenetration volume: how much of the hand's solid links lies inside the object.

Each link's solid (`hand.link_meshes`, watertight) is covered at start-up by a regular grid of
cubic cells of side h (default 5 mm); every cell stores the fraction of it inside the link,
from s^3 sub-cell centres (default s = 4) tested against the link mesh.  For a posed hand:
- a cell whose centre is deeper inside the object than its half-diagonal counts its whole
  link part, h^3 * link_fraction;
- a cell the object's surface may cross (|d| <= half-diagonal) is resolved on its sub-cells:
  (h/s)^3 for every sub-cell centre inside both the link and the object;
- a cell farther outside counts nothing, and links whose bounding sphere is clear of the object
  are skipped before any cell is looked at.
The error is that of a grid of side h/s at the object's surface (~1-3 % of typical overlaps),
and touching without overlap gives 0.  Link solids overlap each other near the joints (knuckle
and palm, proximal link and knuckle, ...), so the hand's volume is the UNION of its links: a
counted cell or sub-cell of link j is dropped when it lies inside an earlier link that can
overlap j (pairs found at start-up over random configurations; tested with small signed-distance
grids of the link solids).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .fields import DistanceField, as_field

Tensor = torch.Tensor


@dataclass
class _CellTable:
    centre: Tensor      # (L, Cmax, 3) cell centres, link frame
    link_frac: Tensor   # (L, Cmax) fraction of the cell inside the link (0 for padding)
    sub_inside: Tensor  # (L, Cmax, s^3) bool: sub-cell centre inside the link
    sub_offset: Tensor  # (s^3, 3) sub-cell centre offsets from the cell centre
    sphere_c: Tensor    # (L, 3) bounding-sphere centre, link frame
    sphere_r: Tensor    # (L,)
    h: float
    s: int
    owners: list        # owners[j]: earlier links that can overlap link j
    link_sdf: list      # SDFGrid of each link solid, link frame


_TABLES: dict[tuple, _CellTable] = {}


def cell_table(hand, *, cell: float = 0.005, sub: int = 4) -> _CellTable:
    """Build (once per hand and setting) the link cell grids described in the module docstring."""
    key = (id(hand), cell, sub, hand.dtype)
    if key in _TABLES:
        return _TABLES[key]
    h, s = float(cell), int(sub)
    g = (np.arange(s) + 0.5) / s - 0.5
    off = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) * h
    centres, fracs, insides, sc, sr = [], [], [], [], []
    for name in hand.link_names:
        mesh = hand.link_meshes[name]
        lo, hi = mesh.bounds
        axes = [np.arange(lo[i] - h / 2, hi[i] + h, h) for i in range(3)]
        c = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        subpts = (c[:, None] + off[None]).reshape(-1, 3)
        inside = mesh.contains(subpts).reshape(len(c), -1)
        keep = inside.any(1)
        centres.append(c[keep]), insides.append(inside[keep]), fracs.append(inside[keep].mean(1))
        bc = (lo + hi) / 2
        sc.append(bc), sr.append(np.linalg.norm(np.asarray(mesh.vertices) - bc, axis=1).max())
    cmax = max(len(c) for c in centres)
    L = len(centres)
    C = np.zeros((L, cmax, 3))
    F = np.zeros((L, cmax))
    I = np.zeros((L, cmax, s**3), dtype=bool)
    for i in range(L):
        n = len(centres[i])
        C[i, :n], F[i, :n], I[i, :n] = centres[i], fracs[i], insides[i]
    t = lambda a: torch.as_tensor(a, dtype=hand.dtype)  # noqa: E731
    from ..objects.sdf import SDFSettings, get_sdf

    grids = [get_sdf(np.asarray(hand.link_meshes[n].vertices), np.asarray(hand.link_meshes[n].faces),
                     SDFSettings(pitch=0.0015, margin=0.01), label=f"hand link {n}") for n in hand.link_names]
    # Links that can overlap: bounding spheres intersect in some of 256 random configurations.
    gen = torch.Generator().manual_seed(0)
    qs = hand.joint_lower + (hand.joint_upper - hand.joint_lower) * torch.rand(256, hand.dof, generator=gen,
                                                                                  dtype=hand.dtype)
    Tq = hand.link_transforms(torch.eye(4, dtype=hand.dtype).expand(256, 4, 4), qs)
    cw = (Tq[..., :3, :3] @ t(np.array(sc))[None, :, :, None]).squeeze(-1) + Tq[..., :3, 3]
    gap = (cw[:, :, None] - cw[:, None]).norm(dim=-1) - (t(np.array(sr))[:, None] + t(np.array(sr))[None])
    can = (gap < 0).any(0)
    owners = [[p for p in range(j) if bool(can[j, p])] for j in range(L)]
    table = _CellTable(t(C), t(F), torch.as_tensor(I), t(off), t(np.array(sc)), t(np.array(sr)), h, s,
                       owners, grids)
    _TABLES[key] = table
    return table


@torch.no_grad()
def interpenetration_volume(hand, obj_or_field, pose: Tensor, q: Tensor, *, cell: float = 0.005,
                            sub: int = 4) -> Tensor:
    """Volume (B,) in m^3 of the hand's links inside the object, at pose (B, 4, 4) and q (B, 7)."""
    field: DistanceField = as_field(obj_or_field)
    tab = cell_table(hand, cell=cell, sub=sub)
    T = hand.link_transforms(pose, q)                                   # (B, L, 4, 4)
    B, L = T.shape[:2]
    R, t = T[..., :3, :3], T[..., :3, 3]
    c = (R @ tab.sphere_c[None, :, :, None]).squeeze(-1) + t
    bidx = torch.arange(B)[:, None].expand(B, L)
    out = torch.zeros(B, dtype=hand.dtype)
    near = (field.query(c, bidx)[0] < tab.sphere_r[None]).nonzero(as_tuple=True)
    if not near[0].numel():
        return out
    b, li = near
    Rn, tn = R[b, li], t[b, li]
    p = tab.centre[li] @ Rn.transpose(-1, -2) + tn[:, None]            # (S, Cmax, 3)
    valid = tab.link_frac[li] > 0
    d = field.query(p, b[:, None].expand(p.shape[:-1]))[0]
    half_diag = 0.5 * 3**0.5 * tab.h
    full = valid & (d < -half_diag)
    full &= ~_owned_elsewhere(tab, T, b, li, p)
    out.index_add_(0, b, (tab.link_frac[li] * full).sum(-1) * tab.h**3)
    cross = (valid & (d.abs() <= half_diag)).nonzero(as_tuple=True)
    if cross[0].numel():
        r, k = cross
        bb, ll = b[r], li[r]
        sp = (tab.centre[ll, k][:, None] + tab.sub_offset[None]) @ Rn[r].transpose(-1, -2) + tn[r][:, None]
        ds = field.query(sp, bb[:, None].expand(sp.shape[:-1]))[0]
        inside = (ds < 0) & tab.sub_inside[ll, k] & ~_owned_elsewhere(tab, T, bb, ll, sp)
        out.index_add_(0, bb, inside.sum(-1).to(hand.dtype) * (tab.h / tab.s) ** 3)
    return out


def _owned_elsewhere(tab: _CellTable, T: Tensor, b: Tensor, li: Tensor, pts: Tensor) -> Tensor:
    """(S, P) bool: points pts (S, P, 3) of link li[s] (grasp b[s]) inside an earlier link that
    can overlap it, so the union of the links is counted once."""
    out = torch.zeros(pts.shape[:-1], dtype=torch.bool)
    for j in torch.unique(li).tolist():
        rows = (li == j).nonzero().squeeze(-1)
        for p in tab.owners[j]:
            Tp = T[b[rows], p]
            local = (pts[rows] - Tp[:, None, :3, 3]) @ Tp[:, :3, :3]      # world -> link p frame
            out[rows] |= tab.link_sdf[p].query(local)[0] < 0
    return out
