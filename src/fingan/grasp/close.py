"""The close-hand primitive: close each finger until it touches the object or reaches its limit.

Like the real BH8-280's close command: the proximal joint turns (the distal joint following it
by `distal_coupling`, the URDF's 0.344, or not at all with 0) until a link of the finger reaches
`stop_distance` from the object surface or the joint limit; then the distal joint keeps turning
until the distal link reaches it or its limit.  The spread does not move.

How it is fast: a finger's links move rigidly with its joints, so for a swept angle delta the
links' frames are T_link(q) @ Rot(axis, delta), with the joint axis fixed in the link frame.  All
fingers and K candidate angles of every grasp are evaluated in one batch; a cheap bounding-sphere
test against the distance field skips (grasp, finger, angle) triples whose links cannot be near
the object, and only the rest query the finger's dense surface samples.  The first candidate
that touches is refined by bisection.  The finger ends at the largest bisected angle at which all
of its samples are still farther than `stop_distance`, so it never ends inside the object (up to
the sample spacing, reported as `sample_spacing`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import trimesh
from scipy.spatial import cKDTree

from ..geometry import invert_pose, matrix_to_axis_angle, skew
from ..objects.native import native_grouped_min, native_posed_min
from .fields import DistanceField, as_field, hand_cache, per_grid

Tensor = torch.Tensor


@dataclass
class _FingerGeometry:
    """Per hand, the fixed facts the sweep needs (F fingers, P/D padded sample counts)."""

    prox_link: Tensor  # (F,) link index of each proximal link
    dist_link: Tensor  # (F,) link index of each distal link
    prox_q: Tensor  # (F,) q index of each proximal joint
    dist_q: Tensor  # (F,) q index of each distal joint
    axis_prox: Tensor  # (F, 3) unit axis, proximal link frame, of increasing q
    axis_dist: Tensor  # (F, 3) unit axis, distal link frame
    gen_prox: Tensor  # (F, 2, 4, 4) the proximal axes' rotation generators (`_rotation_generators`)
    gen_dist: Tensor  # (F, 2, 4, 4) the distal axes'
    prox_pts: Tensor  # (F, P, 3) samples on the proximal link, link frame
    prox_valid: Tensor  # (F, P) bool
    dist_pts: Tensor  # (F, D, 3) samples on the distal link, link frame
    dist_valid: Tensor  # (F, D) bool
    prox_center: Tensor  # (F, 3) bounding-sphere centre of each proximal link, link frame
    prox_radius: Tensor  # (F,)
    dist_center: Tensor  # (F, 3)
    dist_radius: Tensor  # (F,)
    one: Tensor  # (F, 1) True, the validity mask of a single point
    prox_groups: tuple  # dense samples in spatial groups: points (F,G,M,3), valid (F,G,M),
    dist_groups: (
        tuple  #   sphere centres (F,G,3), radii (F,G) (-inf = padding), counts (F,G) (valid = first counts)
    )
    link_groups: tuple  # both links' groups, distal first: points (F,Gd+Gp,M,3), valid, is_distal (Gd+Gp,)
    sample_spacing: float  # largest distance from a link's surface to its nearest dense sample (m)


def _joint_axis(hand, link: int, qi: int, dtype) -> Tensor:
    """The rotation axis, in the link's own frame, that increasing q[qi] turns the link about."""
    q0 = ((hand.joint_lower + hand.joint_upper) / 2).to(dtype)[None].clone()
    q1 = q0.clone()
    q1[0, qi] += 0.05
    eye = torch.eye(4, dtype=dtype)[None]
    T0 = hand.link_transforms(eye, q0)[0, link]
    T1 = hand.link_transforms(eye, q1)[0, link]
    rel = invert_pose(T0) @ T1
    if rel[:3, 3].abs().max() > 1e-6:
        raise ValueError(
            f"joint q[{qi}] does not rotate link {hand.link_names[link]} about its frame origin; "
            "the close primitive needs the link frame on the joint axis (URDF convention)"
        )
    r = matrix_to_axis_angle(rel[:3, :3])
    return r / r.norm()


def _even_samples(mesh: trimesh.Trimesh, spacing: float, seed: int) -> np.ndarray:
    """Surface samples about `spacing` apart plus the mesh's vertices, since corners and edges
    are what touch first: dense random samples thinned to one per cubic cell of side
    `spacing` (every surface point has a sample within about spacing * sqrt(3) / 2)."""
    n = max(64, int(30 * mesh.area / spacing**2))
    cand, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    cand = np.asarray(cand)
    cell = spacing
    _, first = np.unique(np.floor(cand / cell).astype(np.int64), axis=0, return_index=True)
    return np.unique(np.concatenate([cand[np.sort(first)], np.asarray(mesh.vertices)]).round(7), axis=0)


def finger_geometry(hand, *, spacing: float = 0.005, seed: int = 0) -> _FingerGeometry:
    """Build (and cache per hand) the sweep geometry: dense samples about `spacing` apart per
    link, also split into spatial groups with bounding spheres."""
    key = ("finger_geometry", spacing, seed)
    cache = hand_cache(hand)
    if key in cache:
        return cache[key]
    dtype = hand.dtype
    names = hand.link_names
    F = len(hand.fingers)
    prox_link = [names.index(f.proximal_link) for f in hand.fingers]
    dist_link = [names.index(f.distal_link) for f in hand.fingers]

    def pad(sets):
        m = max(len(s) for s in sets)
        pts = np.zeros((len(sets), m, 3))
        valid = np.zeros((len(sets), m), dtype=bool)
        for i, s in enumerate(sets):
            pts[i, : len(s)] = s
            valid[i, : len(s)] = True
        return torch.as_tensor(pts, dtype=dtype), torch.as_tensor(valid)

    dense_gap = 0.0
    dense, spheres, raw = {}, {}, {}
    for role, links in (("prox", prox_link), ("dist", dist_link)):
        ds, cs, rs = [], [], []
        for li in links:
            mesh = hand.link_meshes[names[li]]
            c = mesh.bounding_box.centroid
            cs.append(c)
            rs.append(np.linalg.norm(np.asarray(mesh.vertices) - c, axis=1).max())
            pts = _even_samples(mesh, spacing, seed)
            check, _ = trimesh.sample.sample_surface(mesh, 4000, seed=seed + 1)
            dense_gap = max(dense_gap, float(cKDTree(pts).query(check)[0].max()))
            ds.append(pts)
        dense[role] = pad(ds)
        raw[role] = ds
        spheres[role] = (
            torch.as_tensor(np.array(cs), dtype=dtype),
            torch.as_tensor(np.array(rs), dtype=dtype),
        )

    def grouped(sets, size=0.015):
        """Per finger, split its dense samples into cubes of side `size` (padded tensors)."""
        per = []
        for pts in sets:
            keys = np.floor(pts / size).astype(np.int64)
            _, inv = np.unique(keys, axis=0, return_inverse=True)
            inv = inv.reshape(-1)
            per.append([pts[inv == g] for g in range(inv.max() + 1)])
        G = max(len(gs) for gs in per)
        M = max(len(g) for gs in per for g in gs)
        P = np.zeros((len(per), G, M, 3))
        V = np.zeros((len(per), G, M), dtype=bool)
        C = np.zeros((len(per), G, 3))
        R = np.full((len(per), G), -np.inf)
        for i, gs in enumerate(per):
            for j, g in enumerate(gs):
                P[i, j, : len(g)], V[i, j, : len(g)] = g, True
                C[i, j] = (g.min(0) + g.max(0)) / 2
                R[i, j] = np.linalg.norm(g - C[i, j], axis=1).max()
        t = lambda a: torch.as_tensor(a, dtype=dtype)  # noqa: E731
        return t(P), torch.as_tensor(V), t(C), t(R), torch.as_tensor(V.sum(-1))

    prox_groups, dist_groups = grouped(raw["prox"]), grouped(raw["dist"])
    M = max(prox_groups[0].shape[2], dist_groups[0].shape[2])

    def pad_m(x):  # pad the per-group sample axis (dim 2) to M (zeros / False are masked)
        return torch.nn.functional.pad(x, (0, 0, 0, M - x.shape[2]) if x.dim() == 4 else (0, M - x.shape[2]))

    axis_prox = torch.stack(
        [_joint_axis(hand, prox_link[i], hand.fingers[i].proximal_q, dtype) for i in range(F)]
    )
    axis_dist = torch.stack(
        [_joint_axis(hand, dist_link[i], hand.fingers[i].distal_q, dtype) for i in range(F)]
    )
    geo = _FingerGeometry(
        prox_link=torch.tensor(prox_link),
        dist_link=torch.tensor(dist_link),
        prox_q=torch.tensor([f.proximal_q for f in hand.fingers]),
        dist_q=torch.tensor([f.distal_q for f in hand.fingers]),
        axis_prox=axis_prox,
        axis_dist=axis_dist,
        gen_prox=_rotation_generators(axis_prox),
        gen_dist=_rotation_generators(axis_dist),
        prox_pts=dense["prox"][0],
        prox_valid=dense["prox"][1],
        dist_pts=dense["dist"][0],
        dist_valid=dense["dist"][1],
        prox_center=spheres["prox"][0],
        prox_radius=spheres["prox"][1],
        dist_center=spheres["dist"][0],
        dist_radius=spheres["dist"][1],
        one=torch.ones(F, 1, dtype=torch.bool),
        prox_groups=prox_groups,
        dist_groups=dist_groups,
        link_groups=(
            torch.cat([pad_m(dist_groups[0]), pad_m(prox_groups[0])], 1),
            torch.cat([pad_m(dist_groups[1]), pad_m(prox_groups[1])], 1),
            torch.arange(dist_groups[0].shape[1] + prox_groups[0].shape[1]) < dist_groups[0].shape[1],
        ),
        sample_spacing=dense_gap,
    )
    cache[key] = geo
    return geo


def _rotation_generators(axis: Tensor) -> Tensor:
    """(F, 2, 4, 4): [K, K^2] per unit axis (F, 3), K its cross-product matrix padded to 4 x 4, for
    `_rot4`."""
    K = torch.zeros(axis.shape[0], 4, 4, dtype=axis.dtype)
    K[:, :3, :3] = skew(axis)
    return torch.stack([K, K @ K], 1)


def _rot4(gen: Tensor, angle: Tensor) -> Tensor:
    """Homogeneous rotations (S, 4, 4) by angles (S,) about unit axes given by their generators
    gen (S, 2, 4, 4) (`_rotation_generators`): Rodrigues' R = I + sin(angle) K + (1 - cos(angle)) K^2,
    three broadcast products (the sweep builds thousands of these per grasp batch)."""
    eye = torch.eye(4, dtype=gen.dtype)
    return (
        eye
        + torch.sin(angle)[:, None, None] * gen[:, 0]
        + (1.0 - torch.cos(angle))[:, None, None] * gen[:, 1]
    )


def _apply(T: Tensor, p: Tensor) -> Tensor:
    """T (..., 4, 4), p (..., N, 3) -> (..., N, 3)."""
    return p @ T[..., :3, :3].transpose(-1, -2) + T[..., None, :3, 3]


class _Sweep:
    """Finger clearance (min signed distance of a finger's samples) for swept angle pairs."""

    def __init__(self, geo: _FingerGeometry, field: DistanceField, T_prox: Tensor, T_pd: Tensor):
        self.geo, self.field = geo, field
        self.T_prox, self.T_pd = T_prox, T_pd  # (B, F, 4, 4) each

    def _min_dist(self, b, frames, pts, valid):
        p = _apply(frames, pts)
        d = self.field.distance(p, b[:, None].expand(p.shape[:-1]))
        return torch.where(valid, d, torch.full_like(d, float("inf"))).min(-1).values

    def nearest_samples(
        self, b, f, d_prox, d_dist, *, with_proximal: bool, k: int, n_groups: int = 3
    ) -> tuple[Tensor, Tensor]:
        """Local coordinates (S, k, 3) and link flags (S, k) (True = distal) of each row's k dense
        samples nearest the object at the given angles, chosen among the samples of the
        `n_groups` sample groups whose bounding spheres come nearest (a sample's distance is at
        least its group's bound, so the nearest samples lie in those groups but for ties)."""
        g = self.geo
        A, D = self._frames(b, f, d_prox, d_dist)
        bounds = []
        for frames, (_, _, gc, gr, _) in [(D, g.dist_groups), (A, g.prox_groups)][
            : 2 if with_proximal else 1
        ]:
            c = gc[f] @ frames[:, :3, :3].transpose(-1, -2) + frames[:, None, :3, 3]  # (S, G, 3)
            bounds.append(self.field.distance(c, b[:, None].expand(c.shape[:-1])) - gr[f])
        bound = torch.cat(bounds, 1)  # (S, G'): distal groups, then proximal
        n = min(n_groups, bound.shape[1])
        gi = bound.topk(n, dim=1, largest=False).indices  # (S, n) into `link_groups`
        gpts, gvalid, gdist = g.link_groups
        S, M = b.shape[0], gpts.shape[2]
        local = gpts[f[:, None], gi].reshape(S, n * M, 3)
        valid = gvalid[f[:, None], gi].reshape(S, n * M)
        is_dist = gdist[gi][..., None].expand(S, n, M).reshape(S, n * M)
        pts = torch.where(is_dist[..., None], _apply(D, local), _apply(A, local))
        d = self.field.distance(pts, b[:, None].expand(pts.shape[:-1]))
        d = torch.where(valid, d, torch.full_like(d, float("inf")))
        best = d.topk(min(k, d.shape[1]), dim=1, largest=False)
        # fewer than k real samples in those groups: repeat the nearest instead of padding
        idx = torch.where(torch.isinf(best.values), best.indices[:, :1], best.indices)
        return local.gather(1, idx[..., None].expand(-1, -1, 3)), is_dist.gather(1, idx)

    def clearance_subset(self, b, f, d_prox, d_dist, active: tuple[Tensor, Tensor]) -> Tensor:
        """(S,) min distance of the `active` samples (from `nearest_samples`) at the given angles."""
        local, is_dist = active
        A, D = self._frames(b, f, d_prox, d_dist)
        out = per_grid(self.field, b, native_posed_min, D, A, local, is_dist)  # None: not grids
        if out is not None:
            return out
        pts = torch.where(is_dist[..., None], _apply(D, local), _apply(A, local))
        return self.field.distance(pts, b[:, None].expand(pts.shape[:-1])).min(-1).values

    def _frames(self, b, f, d_prox, d_dist):
        """World frames (S, 4, 4) of the proximal and distal links of rows (grasp b, finger f)
        with the proximal joint turned by d_prox and the distal by d_dist (rad)."""
        g = self.geo
        rows = b * self.T_prox.shape[1] + f  # one flat index: index_select beats 2-D indexing
        A = self.T_prox.flatten(0, 1).index_select(0, rows) @ _rot4(g.gen_prox.index_select(0, f), d_prox)
        D = A @ self.T_pd.flatten(0, 1).index_select(0, rows) @ _rot4(g.gen_dist.index_select(0, f), d_dist)
        return A, D

    def _grouped_min(self, b, f, frames, groups, stop: float) -> Tensor:
        """(S,) min distance of the dense samples, exact wherever it is <= `stop`: only groups
        whose bounding sphere comes within `stop` are queried; the others contribute their
        lower bound (which is > stop).  The native kernel where the field is SDF grids, else
        `_grouped_min_torch`."""
        gpts, _, gc, gr, counts = groups
        out = per_grid(
            self.field,
            b,
            lambda grid, fr, ff: native_grouped_min(grid, fr, ff, gc, gr, gpts, counts, stop),
            frames,
            f,
        )
        return out if out is not None else self._grouped_min_torch(b, f, frames, groups, stop)

    def _grouped_min_torch(self, b, f, frames, groups, stop: float) -> Tensor:
        """`_grouped_min` in torch, for any field."""
        gpts, gvalid, gc, gr, _ = groups
        R, t = frames[:, :3, :3], frames[:, :3, 3]
        S, G = b.shape[0], gc.shape[1]
        c = gc[f] @ R.transpose(-1, -2) + t[:, None]  # (S, G, 3)
        bound = self.field.distance(c, b[:, None].expand(S, G)) - gr[f]
        out = bound.min(-1).values
        s, gi = (bound <= stop).nonzero(as_tuple=True)
        if s.numel():
            p = gpts[f[s], gi] @ R[s].transpose(-1, -2) + t[s][:, None]  # (N, M, 3)
            d = self.field.distance(p, b[s][:, None].expand(p.shape[:-1]))
            d = torch.where(gvalid[f[s], gi], d, torch.full_like(d, float("inf"))).min(-1).values
            far = torch.where(bound <= stop, torch.full_like(bound, float("inf")), bound).min(-1).values
            exact = torch.full((S,), float("inf"), dtype=d.dtype).scatter_reduce(0, s, d, "amin")
            out = torch.minimum(exact, far)
        return out

    def clearance(
        self,
        b: Tensor,
        f: Tensor,
        d_prox: Tensor,
        d_dist: Tensor,
        *,
        with_proximal: bool,
        level: str = "dense",
        stop: float = 0.0,
    ) -> Tensor:
        """(S,) clearance for S rows (grasp b, finger f, absolute swept angles d_prox, d_dist).

        level "dense": the minimum over the dense samples (exact where it is <= `stop`; above it
        only known to be > stop, which is all the sweep asks; sample groups whose bounding sphere
        stays clear are not queried).  "sphere": a lower bound from each link's bounding sphere
        (centre distance minus radius; a signed distance is 1-Lipschitz).  "all": the plain
        minimum over every dense sample (the reference the others are tested against)."""
        g = self.geo
        A, D = self._frames(b, f, d_prox, d_dist)
        if level == "dense":
            m = self._grouped_min(b, f, D, g.dist_groups, stop)
            if with_proximal:
                m = torch.minimum(m, self._grouped_min(b, f, A, g.prox_groups, stop))
            return m
        if level == "sphere":
            pd, vd, pp, vp = g.dist_center[f][:, None], g.one[f], g.prox_center[f][:, None], g.one[f]
            sub_d, sub_p = g.dist_radius[f], g.prox_radius[f]
        elif level == "all":
            pd, vd, pp, vp = g.dist_pts[f], g.dist_valid[f], g.prox_pts[f], g.prox_valid[f]
            sub_d = sub_p = 0.0
        else:
            raise ValueError(f"clearance level must be 'dense', 'sphere' or 'all', got {level!r}")
        m = self._min_dist(b, D, pd, vd) - sub_d
        if with_proximal:
            m = torch.minimum(m, self._min_dist(b, A, pp, vp) - sub_p)
        return m


def _sweep_joint(
    sweep: _Sweep,
    span: Tensor,
    base_prox: Tensor,
    base_dist: Tensor,
    *,
    moving: str,
    coupling: float,
    dist_room: Tensor,
    stop: float,
    steps: int,
    bisect: int,
    window: int = 1,
    active_k: int = 24,
) -> Tensor:
    """Sweep one joint per finger from 0 to `span` (B, F); returns the swept angle (B, F).

    moving = "proximal": the proximal angle sweeps (distal follows by `coupling`, capped at
    `dist_room`), both links count; "distal": the distal angle sweeps, only the distal link counts.
    Coarse-to-fine: a lower bound from the links' bounding spheres at every candidate angle finds
    where a contact may start; the dense samples (by groups) check the candidates it cannot rule
    out, `window` at a time, in order, until one touches; bisection refines between the last free
    and the first touching candidate.
    """
    B, F = span.shape
    K1 = steps + 1
    frac = torch.linspace(0.0, 1.0, K1, dtype=span.dtype, device=span.device)
    delta = span[..., None] * frac  # (B, F, K+1)
    with_prox = moving == "proximal"

    def angles_of(b, f, dlt):
        if with_prox:
            return base_prox[b, f] + dlt, base_dist[b, f] + torch.minimum(coupling * dlt, dist_room[b, f])
        return base_prox[b, f], base_dist[b, f] + dlt

    def clear(b, f, dlt, level):
        dp, dd = angles_of(b, f, dlt)
        return sweep.clearance(b, f, dp, dd, with_proximal=with_prox, level=level, stop=stop)

    def bisect_free(lo, hi, is_free):
        """`bisect` halvings of [lo, hi] (free at lo, touching at hi); the last free angle."""
        for _ in range(bisect):
            mid = (lo + hi) / 2
            free = is_free(mid)
            lo, hi = torch.where(free, mid, lo), torch.where(free, hi, mid)
        return lo

    # Only the FIRST touching candidate matters, so candidates are examined in order from the
    # first one the cheap sphere bound cannot rule out.
    bb, ff = torch.meshgrid(torch.arange(B), torch.arange(F), indexing="ij")
    bb = bb[..., None].expand(B, F, K1).reshape(-1)
    ff = ff[..., None].expand(B, F, K1).reshape(-1)
    maybe = (clear(bb, ff, delta.reshape(-1), "sphere") <= stop).reshape(B, F, K1)
    ar = torch.arange(K1)
    first = torch.full((B, F), K1, dtype=torch.long)  # first dense-confirmed touching index
    cursor = torch.where(maybe.any(-1), maybe.float().argmax(-1), torch.full_like(first, K1))
    pending = cursor < K1
    rounds = 0
    while pending.any():
        # the next `window` candidates the sphere bound cannot rule out (one at a time measured
        # fastest while most rows are pending: a dense check costs more than a round of these
        # small tensor operations); the window doubles after 3 rounds, so the few rows whose
        # sphere bound is near the object along the whole sweep (a fingertip sliding by it) take
        # a handful of rounds rather than one per candidate, each of which costs its fixed overhead
        b, f = pending.nonzero(as_tuple=True)
        open_ = maybe[b, f] & (ar[None] >= cursor[b, f][:, None])  # (S, K+1)
        sel = open_ & (open_.cumsum(1) <= window * 2 ** max(0, rounds - 2))
        rounds += 1
        r, sk = sel.nonzero(as_tuple=True)
        sb, sf = b[r], f[r]
        hit_rows = clear(sb, sf, delta[sb, sf, sk], "dense") <= stop
        maybe[sb[~hit_rows], sf[~hit_rows], sk[~hit_rows]] = False
        hit = torch.zeros_like(sel)
        hit[r[hit_rows], sk[hit_rows]] = True
        found = hit.any(-1)
        first[b[found], f[found]] = hit.float().argmax(-1)[found]  # earlier ones are all free
        # none touched: continue after the last candidate examined
        last = torch.where(sel, ar[None], torch.full_like(sel, -1, dtype=torch.long)).max(-1).values
        later = maybe[b, f] & (ar[None] > last[:, None])
        nxt = torch.where(later.any(-1), later.float().argmax(-1), torch.full_like(b, K1))
        cursor[b, f] = torch.where(found, torch.full_like(b, K1), nxt)
        pending = cursor < K1

    touched = first < K1
    result = torch.where(touched, torch.zeros_like(span), span)  # untouched: full span (the limit)
    need = touched & (first > 0)  # first == 0: already touching, stay
    if need.any():
        b, f = need.nonzero(as_tuple=True)
        lo = delta[b, f, first[b, f] - 1]  # verified free (dense check, or sphere bound > stop)
        hi = delta[b, f, first[b, f]]  # verified touching
        # Bisect with the `active` samples nearest the object at `hi` only: a sample farther than
        # the others can still be the first to touch, so the result is checked with all of them
        # and, where it fails (~3% of rows), the bisection is redone with all of them.
        active = sweep.nearest_samples(b, f, *angles_of(b, f, hi), with_proximal=with_prox, k=active_k)
        lo = bisect_free(lo, hi, lambda a: sweep.clearance_subset(b, f, *angles_of(b, f, a), active) > stop)
        ok = clear(b, f, lo, "dense") > stop
        if not bool(ok.all()):
            # a sample outside the active set touches first: bisect those rows with all samples
            r = (~ok).nonzero(as_tuple=True)[0]
            lo[r] = bisect_free(
                delta[b[r], f[r], first[b[r], f[r]] - 1],
                lo[r],
                lambda a: clear(b[r], f[r], a, "dense") > stop,
            )
        result[b, f] = lo
    return result


@torch.no_grad()
def close_fingers(
    hand,
    obj_or_field,
    pose: Tensor,
    q: Tensor,
    *,
    stop_distance: float = 0.0,
    distal_coupling: float = 0.344,
    steps: int = 32,
    bisect: int = 7,
    sample_spacing: float = 0.005,
) -> Tensor:
    """Close every finger of every grasp until contact or joint limit.

    hand: HandModel; obj_or_field: GraspObject, SDFGrid or a DistanceField (fields.py);
    pose (B, 4, 4) T_object_palm (or (t, r)); q (B, 7) start joints (clamped to the limits).
    stop_distance: metres from the surface at which a finger stops (0 = touching; Multi-FinGAN's
    refinement uses its 5 mm offset). distal_coupling: distal/proximal speed ratio while the
    proximal joint turns (0.344 = the real hand's; 0 = independent joints).
    Returns the closed q (B, 7); the spread and the starting angles are never reduced.
    """
    field = as_field(obj_or_field)
    pose = hand.pose_matrix(pose)
    q = hand.clamp_joints(q.to(hand.dtype))
    geo = finger_geometry(hand, spacing=sample_spacing)
    T = hand.link_transforms(pose, q)
    T_prox = T[:, geo.prox_link]
    T_pd = invert_pose(T_prox) @ T[:, geo.dist_link]
    qp = q[:, geo.prox_q]
    qd = q[:, geo.dist_q]
    room_p = hand.joint_upper[geo.prox_q] - qp
    room_d = hand.joint_upper[geo.dist_q] - qd
    sweep = _Sweep(geo, field, T_prox, T_pd)
    zeros = torch.zeros_like(qp)
    dp = _sweep_joint(
        sweep,
        room_p,
        zeros,
        zeros,
        moving="proximal",
        coupling=distal_coupling,
        dist_room=room_d,
        stop=stop_distance,
        steps=steps,
        bisect=bisect,
    )
    dd_follow = torch.minimum(distal_coupling * dp, room_d)
    dd = _sweep_joint(
        sweep,
        room_d - dd_follow,
        dp,
        dd_follow,
        moving="distal",
        coupling=0.0,
        dist_room=room_d,
        stop=stop_distance,
        steps=steps,
        bisect=bisect,
    )
    out = q.clone()
    out[:, geo.prox_q] = qp + dp
    out[:, geo.dist_q] = qd + dd_follow + dd
    return hand.clamp_joints(out)
