"""Interpenetration volume: how much of the hand's solid links lies inside the object.

Each link's solid (`hand.link_meshes`, watertight) is covered at start-up by a regular grid of
cubic cells of side h (default 5 mm), each split into s^3 sub-cells of side a = h/s (s = 4),
with the link's signed distance dl at every sub-cell centre (from a fine SDF grid of the link).
For a posed hand, with the object's signed distance d:
- a cell whose centre is deeper in the object than its half-diagonal counts its whole link part;
- a cell the object's surface may cross (|d| <= half-diagonal) is resolved on its sub-cells;
- a cell farther outside counts nothing, and links whose bounding sphere is clear of the object
  are skipped before any cell is looked at.
A sub-cell's share of link AND object is measured along one line through its centre: the link
extends to -dl, the object from d (their surfaces facing each other, as where a link presses
on the object), so the share is clamp(min(-dl, a/2) - max(d, -a/2), 0, a) / a.  This is exact
when only one surface crosses the sub-cell, and for a flat link face pressed into a flat object
face, so shallow overlaps are measured well below the sub-cell size, and touching gives 0.
Link solids overlap each other near the joints (knuckle and palm, proximal link and knuckle,
...), so the hand's volume is the UNION of its links: a sub-cell (or full cell) of link j is
dropped when its centre lies inside an earlier link that can overlap j (pairs found at start-up
over random configurations).
Where the field is SDF grids, the sub-cell shares run in the native kernel (objects/native.py);
the torch code below is its twin for other fields.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass

import numpy as np
import torch

from ..objects.native import native_subcell_shares
from ..objects.sdf import SDFSettings, get_sdf
from ..paths import cache_dir
from ..runtime import atomic_torch_save, cache_write_failed, remove_stale_temporaries
from .fields import DistanceField, as_field, hand_cache, per_grid

Tensor = torch.Tensor


@dataclass
class _CellTable:
    centre: Tensor  # (L, Cmax, 3) cell centres, link frame
    link_frac: Tensor  # (L, Cmax) fraction of the cell inside the link (0 for padding)
    sub_dl: Tensor  # (L, Cmax, s^3) link signed distance at the sub-cell centres (m)
    sub_offset: Tensor  # (s^3, 3) sub-cell centre offsets from the cell centre
    sphere_c: Tensor  # (L, 3) bounding-sphere centre, link frame
    sphere_r: Tensor  # (L,)
    h: float
    s: int
    owners: list  # owners[j]: earlier links that can overlap link j
    link_sdf: list  # SDFGrid of each link solid, link frame
    prone: Tensor  # (L, Cmax) bool: the cell came within h of an owner in some configuration
    group_c: Tensor  # (L, G, 3) bounding-sphere centres of cell groups (cubes of 4 x 4 x 4 cells), link frame
    group_r: Tensor  # (L, G) radii, reaching the cells' corners (-inf for padding)
    group_cells: Tensor  # (L, G, M) long: the cells of each group (0 for padding)
    group_valid: Tensor  # (L, G, M) bool: False for padding


def cell_table_file(hand, *, cell: float = 0.005, sub: int = 4):
    """The disk cache of `cell_table`: `<cache>/hand/cells-<hash of the link meshes and settings>.pt`."""
    digest = hashlib.sha256(f"cells-v3 {cell} {sub}".encode())
    for n in hand.link_names:
        digest.update(n.encode())
        digest.update(np.ascontiguousarray(hand.link_meshes[n].vertices, dtype=np.float64).tobytes())
        digest.update(np.ascontiguousarray(hand.link_meshes[n].faces, dtype=np.int64).tobytes())
    return cache_dir() / "hand" / f"cells-{digest.hexdigest()[:20]}.pt"


def cell_table(hand, *, cell: float = 0.005, sub: int = 4) -> _CellTable:
    """Build (once per hand and setting) the link cell grids described in the module docstring.

    The slow part (cell centres, sub-cell distances, overlap-prone cells) is cached on disk in
    `cell_table_file`: tensors only, read with
    `torch.load(weights_only=True)` (a file carrying pickled objects is refused and rebuilt, never
    run); an unwritable cache keeps the table in memory with one warning."""
    key = ("cell_table", cell, sub)
    cache = hand_cache(hand)
    if key in cache:
        return cache[key]
    disk = cell_table_file(hand, cell=cell, sub=sub)
    remove_stale_temporaries(disk.parent, min_age_s=3600)  # shared by concurrent processes
    cached = None
    if disk.exists():
        try:
            cached = torch.load(disk, weights_only=True)
            cached = {
                "centres": [c.numpy() for c in cached["centres"]],
                "dls": list(cached["dls"]),
                "prone": cached["prone"],
            }
        except Exception as exc:  # corrupt, foreign or pickled-code file: never run it, rebuild below
            warnings.warn(
                f"unusable hand cell-table cache {disk} ({type(exc).__name__}: {str(exc)[:120]}); "
                "rebuilding it",
                stacklevel=2,
            )
            cached = None

    h, s = float(cell), int(sub)
    a = h / s
    g = (np.arange(s) + 0.5) / s - 0.5
    off = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) * h
    t = lambda x: torch.as_tensor(np.asarray(x), dtype=hand.dtype)  # noqa: E731
    grids, centres, dls, sc, sr = [], [], [], [], []
    for li, name in enumerate(hand.link_names):
        mesh = hand.link_meshes[name]
        grid = get_sdf(
            np.asarray(mesh.vertices),
            np.asarray(mesh.faces),
            SDFSettings(pitch=0.0015, margin=0.006),
            label=f"hand link {name}",
        )
        grids.append(grid)
        lo, hi = mesh.bounds
        if cached is not None:
            c, dl = cached["centres"][li], cached["dls"][li]
        else:
            axes = [np.arange(lo[i] - h / 2, hi[i] + h, h) for i in range(3)]
            c = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
            dl = grid.distance(t((c[:, None] + off[None]).reshape(-1, 3))).reshape(len(c), -1)
            keep = (dl < a / 2).any(1).numpy()
            c, dl = c[keep], dl[torch.as_tensor(keep)]
        centres.append(c)
        dls.append(dl)
        bc = (lo + hi) / 2
        sc.append(bc)
        sr.append(np.linalg.norm(np.asarray(mesh.vertices) - bc, axis=1).max() + h)
    cmax = max(len(c) for c in centres)
    L = len(centres)
    C = torch.zeros(L, cmax, 3, dtype=hand.dtype)
    D = torch.full((L, cmax, s**3), 1.0, dtype=hand.dtype)  # padding: far outside the link
    for i in range(L):
        n = len(centres[i])
        C[i, :n], D[i, :n] = t(centres[i]), dls[i]
    link_frac = (0.5 - D / a).clamp(0.0, 1.0).mean(-1)
    # Links that can overlap: bounding spheres intersect in some of 256 random configurations.
    gen = torch.Generator().manual_seed(0)
    qs = hand.joint_lower + (hand.joint_upper - hand.joint_lower) * torch.rand(
        256, hand.dof, generator=gen, dtype=hand.dtype
    )
    Tq = hand.link_transforms(torch.eye(4, dtype=hand.dtype).expand(256, 4, 4), qs)
    scw, srw = t(np.array(sc)), t(np.array(sr))
    cw = (Tq[..., :3, :3] @ scw[None, :, :, None]).squeeze(-1) + Tq[..., :3, 3]
    gap = (cw[:, :, None] - cw[:, None]).norm(dim=-1) - (srw[:, None] + srw[None])
    can = (gap < 0).any(0)
    owners = [[p for p in range(j) if bool(can[j, p])] for j in range(L)]
    # Only cells within h of an owner in one of 64 configurations get the ownership test at
    # query time (the overlaps are near the joints, where 64 configurations cover the sweep).
    if cached is not None:
        prone = cached["prone"]
    else:
        prone = torch.zeros(L, cmax, dtype=torch.bool)
        for j in range(L):
            for p in owners[j]:
                Tr = torch.linalg.inv(Tq[:64, p]) @ Tq[:64, j]  # (64, 4, 4) link j -> p
                local = C[j][None] @ Tr[:, :3, :3].transpose(-1, -2) + Tr[:, None, :3, 3]
                d = grids[p].distance(local.reshape(-1, 3)).reshape(64, -1)
                prone[j] |= (d < h).any(0)
        try:
            atomic_torch_save(
                {
                    "centres": [torch.from_numpy(np.ascontiguousarray(c)) for c in centres],
                    "dls": dls,
                    "prone": prone,
                },
                disk,
            )
        except OSError as exc:  # read-only or missing FINGAN_CACHE: the table lives in memory only
            cache_write_failed("hand cell-table", disk, exc)
    # Groups of cells, so a query skips whole groups far from the object.
    groups = []
    for i in range(L):
        n = len(centres[i])
        _, inv = np.unique(np.floor(C[i, :n].numpy() / (4 * h)).astype(np.int64), axis=0, return_inverse=True)
        groups.append(inv.reshape(-1))
    G = max(int(g.max()) + 1 for g in groups)
    gc = torch.zeros(L, G, 3, dtype=hand.dtype)
    gr = torch.full((L, G), -float("inf"), dtype=hand.dtype)
    for i, g in enumerate(groups):
        n = len(g)
        for k in range(int(g.max()) + 1):
            pts = C[i, :n][torch.as_tensor(g == k)]
            lo, hi = pts.min(0).values, pts.max(0).values
            gc[i, k] = (lo + hi) / 2
            gr[i, k] = (pts - gc[i, k]).norm(dim=-1).max() + 0.5 * 3**0.5 * h
    members = [[np.flatnonzero(g == k) for k in range(int(g.max()) + 1)] for g in groups]
    M = max(len(m) for ms in members for m in ms)
    group_cells = torch.zeros(L, G, M, dtype=torch.long)
    group_valid = torch.zeros(L, G, M, dtype=torch.bool)
    for i, ms in enumerate(members):
        for k, m in enumerate(ms):
            group_cells[i, k, : len(m)], group_valid[i, k, : len(m)] = torch.as_tensor(m), True
    table = _CellTable(
        C, link_frac, D, t(off), scw, srw, h, s, owners, grids, prone, gc, gr, group_cells, group_valid
    )
    cache[key] = table
    return table


@torch.no_grad()
def interpenetration_volume(
    hand, obj_or_field, pose: Tensor, q: Tensor, *, cell: float = 0.005, sub: int = 4
) -> Tensor:
    """Volume (B,) in m^3 of the hand's links inside the object, at pose (B, 4, 4) and q (B, 7)."""
    field: DistanceField = as_field(obj_or_field)
    tab = cell_table(hand, cell=cell, sub=sub)
    T = hand.link_transforms(pose, q)  # (B, L, 4, 4)
    B, L = T.shape[:2]
    R, t = T[..., :3, :3], T[..., :3, 3]
    c = (R @ tab.sphere_c[None, :, :, None]).squeeze(-1) + t
    bidx = torch.arange(B)[:, None].expand(B, L)
    # summed in float64: a deep overlap adds ~1e5 sub-cell shares
    out = torch.zeros(B, dtype=torch.float64)
    near = (field.distance(c, bidx) < tab.sphere_r[None]).nonzero(as_tuple=True)
    if not near[0].numel():
        return out.to(hand.dtype)
    b, li = near
    Rn, tn = R[b, li], t[b, li]
    # groups of cells whose bounding sphere reaches into the object
    gw = tab.group_c[li] @ Rn.transpose(-1, -2) + tn[:, None]  # (S, G, 3)
    g_near = field.distance(gw, b[:, None].expand(gw.shape[:-1])) < tab.group_r[li]
    gs, gi = g_near.nonzero(as_tuple=True)
    if not gs.numel():
        return out.to(hand.dtype)
    # the cells of the near groups (every stored cell has link_frac > 0); flat indices into the
    # (L * Cmax) cell tables, since index_select on one dimension is several times cheaper than
    # advanced indexing with two index tensors
    slots = tab.group_valid[li[gs], gi]  # (N, M)
    r = gs[:, None].expand(slots.shape)[slots]
    cell = li.index_select(0, r) * tab.centre.shape[1] + tab.group_cells[li[gs], gi][slots]
    bb = b.index_select(0, r)
    p = _rotate(Rn.index_select(0, r), tab.centre.view(-1, 3).index_select(0, cell)) + tn.index_select(0, r)
    d = field.distance(p, bb)  # (Q,) at the cell centres
    half_diag = 0.5 * 3**0.5 * tab.h
    full = (d < -half_diag).nonzero().squeeze(-1)
    if full.numel():
        fc = cell.index_select(0, full)
        owned = _owned_elsewhere(
            tab,
            T,
            bb[full],
            fc // tab.centre.shape[1],
            p[full][:, None],
            tab.prone.view(-1).index_select(0, fc)[:, None],
        )[:, 0]
        out.index_add_(0, bb[full], (tab.link_frac.view(-1).index_select(0, fc) * ~owned).double() * tab.h**3)
    cross = (d.abs() <= half_diag).nonzero().squeeze(-1)
    if cross.numel():
        # Sub-cells that can hold link AND object: inside (or within a/2 of) the link, and, since
        # a signed distance is 1-Lipschitz, no farther outside the object than the cell centre's
        # distance minus the sub-cell's offset allows.  Only those are queried.
        a = tab.h / tab.s
        n_sub = tab.sub_offset.shape[0]
        cc = cell.index_select(0, cross)
        dl = tab.sub_dl.view(-1, n_sub).index_select(0, cc)  # (N, s^3)
        reach = tab.sub_offset.norm(dim=-1)  # (s^3,)
        cb, rot = bb.index_select(0, cross), Rn.index_select(0, r.index_select(0, cross))
        pc, dc = p.index_select(0, cross), d.index_select(0, cross)
        shares = per_grid(
            field,
            cb,
            lambda grid, *x: native_subcell_shares(grid, *x, tab.sub_offset, reach, a),
            pc,
            rot,
            dc,
            dl,
        )
        if shares is not None:  # the native kernel did the sub-cells; the union rule stays here
            i, j = ((shares > 0) & tab.prone.view(-1).index_select(0, cc)[:, None]).nonzero(as_tuple=True)
            if i.numel():
                sp = pc[i] + _rotate(rot[i], tab.sub_offset[j])
                owned = _owned_elsewhere(
                    tab,
                    T,
                    cb[i],
                    cc[i] // tab.centre.shape[1],
                    sp[:, None],
                    torch.ones(i.numel(), 1, dtype=torch.bool),
                )[:, 0]
                shares[i, j] = shares[i, j] * ~owned
            out.index_add_(0, cb, shares.double().sum(1) * a**3)
            return out.to(hand.dtype)
        maybe = (dl < a / 2) & (dc[:, None] - reach[None] < a / 2)
        flat = maybe.view(-1).nonzero().squeeze(-1)
        if flat.numel():
            n = flat // n_sub
            # sub-cell centre = cell centre + the rotated offset (one (3, 3) x (3, s^3) product per
            # crossing cell instead of one matrix-vector product per sub-cell)
            off_w = (rot @ tab.sub_offset.T).transpose(1, 2)
            sp = pc.index_select(0, n) + off_w.reshape(-1, 3).index_select(0, flat)
            sb = cb.index_select(0, n)
            ds = field.distance(sp, sb)
            dls = dl.view(-1).index_select(0, flat)
            share = (torch.minimum(-dls, torch.full_like(ds, a / 2)) - ds.clamp(min=-a / 2)).clamp(0.0, a) / a
            # the union rule only matters where a share is counted
            sc = cc.index_select(0, n)
            hit = ((share > 0) & tab.prone.view(-1).index_select(0, sc)).nonzero().squeeze(-1)
            if hit.numel():
                owned = _owned_elsewhere(
                    tab,
                    T,
                    sb[hit],
                    sc[hit] // tab.centre.shape[1],
                    sp[hit][:, None],
                    torch.ones(hit.numel(), 1, dtype=torch.bool),
                )[:, 0]
                share[hit] = share[hit] * ~owned
            out.index_add_(0, sb, share.double() * a**3)
    return out.to(hand.dtype)


def _rotate(R: Tensor, v: Tensor) -> Tensor:
    """R (Q, 3, 3) applied to v (Q, 3): elementwise products beat Q tiny matrix products."""
    return (R * v[:, None, :]).sum(-1)


def _owned_elsewhere(tab: _CellTable, T: Tensor, b: Tensor, li: Tensor, pts: Tensor, check: Tensor) -> Tensor:
    """(S, P) bool: points pts (S, P, 3) of link li[s] (grasp b[s]) inside an earlier link that
    can overlap it, so the union of the links is counted once; only points with `check` (S, P)
    are tested (the others are known to be clear of every owner)."""
    out = torch.zeros(pts.shape[:-1], dtype=torch.bool)
    rows, cols = check.nonzero(as_tuple=True)
    if not rows.numel():
        return out
    x = pts[rows, cols]
    lr = li[rows]
    for j in torch.unique(lr).tolist():
        sel = (lr == j).nonzero().squeeze(-1)
        hit = torch.zeros(len(sel), dtype=torch.bool)
        for p in tab.owners[j]:
            Tp = T[b[rows[sel]], p]
            local = ((x[sel] - Tp[:, :3, 3])[:, None] @ Tp[:, :3, :3]).squeeze(1)  # world -> link p
            hit |= tab.link_sdf[p].distance(local) < 0
        out[rows[sel], cols[sel]] = hit
    return out
