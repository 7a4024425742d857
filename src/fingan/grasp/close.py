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

from ..geometry import axis_angle_to_matrix, invert_pose, matrix_to_axis_angle
from .fields import DistanceField, as_field

Tensor = torch.Tensor


@dataclass
class _FingerGeometry:
    """Per hand, the fixed facts the sweep needs (F fingers, P/D padded sample counts)."""

    prox_link: Tensor      # (F,) link index of each proximal link
    dist_link: Tensor      # (F,) link index of each distal link
    prox_q: Tensor         # (F,) q index of each proximal joint
    dist_q: Tensor         # (F,) q index of each distal joint
    axis_prox: Tensor      # (F, 3) unit axis, proximal link frame, of increasing q
    axis_dist: Tensor      # (F, 3) unit axis, distal link frame
    prox_pts: Tensor       # (F, P, 3) samples on the proximal link, link frame
    prox_valid: Tensor     # (F, P) bool
    dist_pts: Tensor       # (F, D, 3) samples on the distal link, link frame
    dist_valid: Tensor     # (F, D) bool
    prox_center: Tensor    # (F, 3) bounding-sphere centre of the proximal link, link frame
    prox_radius: Tensor    # (F,)
    dist_center: Tensor    # (F, 3)
    dist_radius: Tensor    # (F,)
    sample_spacing: float  # largest distance from a link's surface to its nearest sample (m)


_GEOMETRY_CACHE: dict[tuple, _FingerGeometry] = {}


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
        raise ValueError(f"joint q[{qi}] does not rotate link {hand.link_names[link]} about its frame origin; "
                         "the close primitive needs the link frame on the joint axis (URDF convention)")
    r = matrix_to_axis_angle(rel[:3, :3])
    return r / r.norm()


def _even_samples(mesh: trimesh.Trimesh, spacing: float, seed: int) -> np.ndarray:
    """Surface samples about `spacing` apart plus the mesh's vertices (corners touch first)."""
    n = max(32, int(mesh.area / (spacing**2 * 0.8)))
    pts, _ = trimesh.sample.sample_surface_even(mesh, n, radius=spacing * 0.9, seed=seed)
    return np.concatenate([np.asarray(pts), np.asarray(mesh.vertices)])


def finger_geometry(hand, *, spacing: float = 0.003, seed: int = 0) -> _FingerGeometry:
    """Build (and cache per hand) the sweep geometry with samples about `spacing` apart."""
    key = (id(hand), spacing, seed, hand.dtype)
    if key in _GEOMETRY_CACHE:
        return _GEOMETRY_CACHE[key]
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

    spacing_bound = 0.0
    sets = {}
    spheres = {}
    for role, links in (("prox", prox_link), ("dist", dist_link)):
        s, centers, radii = [], [], []
        for li in links:
            mesh = hand.link_meshes[names[li]]
            pts = _even_samples(mesh, spacing, seed)
            s.append(pts)
            c = mesh.bounding_box.centroid
            centers.append(c)
            radii.append(np.linalg.norm(np.asarray(mesh.vertices) - c, axis=1).max())
            # Check coverage: the farthest a dense surface point is from its nearest sample.
            dense, _ = trimesh.sample.sample_surface(mesh, 4000, seed=seed + 1)
            from scipy.spatial import cKDTree

            spacing_bound = max(spacing_bound, float(cKDTree(pts).query(dense)[0].max()))
        sets[role] = pad(s)
        spheres[role] = (torch.as_tensor(np.array(centers), dtype=dtype), torch.as_tensor(np.array(radii), dtype=dtype))
    geo = _FingerGeometry(
        prox_link=torch.tensor(prox_link), dist_link=torch.tensor(dist_link),
        prox_q=torch.tensor([f.proximal_q for f in hand.fingers]),
        dist_q=torch.tensor([f.distal_q for f in hand.fingers]),
        axis_prox=torch.stack([_joint_axis(hand, prox_link[i], hand.fingers[i].proximal_q, dtype) for i in range(F)]),
        axis_dist=torch.stack([_joint_axis(hand, dist_link[i], hand.fingers[i].distal_q, dtype) for i in range(F)]),
        prox_pts=sets["prox"][0], prox_valid=sets["prox"][1],
        dist_pts=sets["dist"][0], dist_valid=sets["dist"][1],
        prox_center=spheres["prox"][0], prox_radius=spheres["prox"][1],
        dist_center=spheres["dist"][0], dist_radius=spheres["dist"][1],
        sample_spacing=spacing_bound,
    )
    _GEOMETRY_CACHE[key] = geo
    return geo


def _rot4(axis: Tensor, angle: Tensor) -> Tensor:
    """axis (F, 3), angle (..., F) -> homogeneous rotations (..., F, 4, 4)."""
    R = axis_angle_to_matrix(axis * angle[..., None])
    T = torch.zeros(angle.shape + (4, 4), dtype=angle.dtype, device=angle.device)
    T[..., :3, :3] = R
    T[..., 3, 3] = 1.0
    return T


def _apply(T: Tensor, p: Tensor) -> Tensor:
    """T (..., 4, 4), p (..., N, 3) -> (..., N, 3)."""
    return p @ T[..., :3, :3].transpose(-1, -2) + T[..., None, :3, 3]


class _Sweep:
    """Evaluates the finger clearance (min signed distance of a finger's samples) for angle pairs."""

    def __init__(self, geo: _FingerGeometry, field: DistanceField, T_prox: Tensor, T_pd: Tensor):
        self.geo, self.field = geo, field
        self.T_prox, self.T_pd = T_prox, T_pd  # (B, F, 4, 4) each

    def clearance(self, d_prox: Tensor, d_dist: Tensor, *, with_proximal: bool, threshold: float) -> Tensor:
        """Min distance (B, F, K) of the finger's samples for swept angles d_prox, d_dist (B, F, K).

        Triples whose bounding spheres are farther than `threshold` get the (lower-bound) sphere
        clearance instead of the exact sample minimum: either way they do not touch.
        """
        g = self.geo
        B, F, K = d_prox.shape
        A = self.T_prox[:, :, None] @ _rot4(g.axis_prox, d_prox.transpose(1, 2)).transpose(1, 2)  # (B,F,K,4,4)
        Dm = A @ self.T_pd[:, :, None] @ _rot4(g.axis_dist, d_dist.transpose(1, 2)).transpose(1, 2)
        bidx = torch.arange(B, device=d_prox.device)[:, None, None].expand(B, F, K)
        # Bounding spheres: clearance >= d(centre) - radius (a signed distance is 1-Lipschitz).
        cd = _apply(Dm, g.dist_center[None, :, None, None, :].expand(B, F, K, 1, 3)).squeeze(-2)
        lower = self.field.query(cd, bidx)[0] - g.dist_radius[None, :, None]
        if with_proximal:
            cp = _apply(A, g.prox_center[None, :, None, None, :].expand(B, F, K, 1, 3)).squeeze(-2)
            lower = torch.minimum(lower, self.field.query(cp, bidx)[0] - g.prox_radius[None, :, None])
        out = lower.clone()
        near = (lower <= threshold).nonzero(as_tuple=True)
        if near[0].numel():
            b, f, k = near
            pts = _apply(Dm[b, f, k], g.dist_pts[f])
            d = self.field.query(pts, b[:, None].expand(pts.shape[:-1]))[0]
            m = torch.where(g.dist_valid[f], d, torch.full_like(d, float("inf"))).min(-1).values
            if with_proximal:
                pp = _apply(A[b, f, k], g.prox_pts[f])
                dp = self.field.query(pp, b[:, None].expand(pp.shape[:-1]))[0]
                m = torch.minimum(m, torch.where(g.prox_valid[f], dp, torch.full_like(dp, float("inf"))).min(-1).values)
            out[b, f, k] = m
        return out


def _first_contact(clear: Tensor, stop: float) -> tuple[Tensor, Tensor]:
    """clear (B, F, K+1) over increasing angles -> (index of first candidate <= stop or K+1, any)."""
    hit = clear <= stop
    anyhit = hit.any(-1)
    first = torch.where(anyhit, hit.float().argmax(-1), torch.full_like(anyhit, clear.shape[-1], dtype=torch.long))
    return first, anyhit


def _sweep_joint(sweep: _Sweep, span: Tensor, base_prox: Tensor, base_dist: Tensor, *, moving: str,
                 coupling: float, dist_room: Tensor, stop: float, steps: int, bisect: int) -> Tensor:
    """Sweep one joint per finger from 0 to `span` (B, F); returns the swept angle (B, F).

    moving = "proximal": the proximal angle sweeps (distal follows by `coupling`, capped at
    `dist_room`), both links count; "distal": the distal angle sweeps, only the distal link counts.
    """
    frac = torch.linspace(0.0, 1.0, steps + 1, dtype=span.dtype, device=span.device)
    delta = span[..., None] * frac  # (B, F, K+1)

    def angles(dlt):
        if moving == "proximal":
            return base_prox[..., None] + dlt, base_dist[..., None] + torch.minimum(coupling * dlt, dist_room[..., None])
        return base_prox[..., None].expand_as(dlt), base_dist[..., None] + dlt

    def clear(dlt):
        dp, dd = angles(dlt)
        return sweep.clearance(dp, dd, with_proximal=moving == "proximal", threshold=stop)

    c = clear(delta)
    first, anyhit = _first_contact(c, stop)
    # Start already touching (or inside): the finger does not move.
    result = torch.where(anyhit, torch.zeros_like(span), span)
    need = anyhit & (first > 0)
    lo = torch.gather(delta, -1, (first - 1).clamp(0, steps)[..., None]).squeeze(-1)
    hi = torch.gather(delta, -1, first.clamp(0, steps)[..., None]).squeeze(-1)
    for _ in range(bisect):
        mid = (lo + hi) / 2
        cm = clear(mid[..., None]).squeeze(-1)
        free = cm > stop
        lo = torch.where(free, mid, lo)
        hi = torch.where(free, hi, mid)
    return torch.where(need, lo, result)


@torch.no_grad()
def close_fingers(hand, obj_or_field, pose: Tensor, q: Tensor, *, stop_distance: float = 0.0,
                  distal_coupling: float = 0.344, steps: int = 32, bisect: int = 7,
                  sample_spacing: float = 0.003, fingers_only: bool = True) -> Tensor:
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
    dp = _sweep_joint(sweep, room_p, zeros, zeros, moving="proximal", coupling=distal_coupling,
                      dist_room=room_d, stop=stop_distance, steps=steps, bisect=bisect)
    dd_follow = torch.minimum(distal_coupling * dp, room_d)
    dd = _sweep_joint(sweep, room_d - dd_follow, dp, dd_follow, moving="distal", coupling=0.0,
                      dist_room=room_d, stop=stop_distance, steps=steps, bisect=bisect)
    out = q.clone()
    out[:, geo.prox_q] = qp + dp
    out[:, geo.dist_q] = qd + dd_follow + dd
    return hand.clamp_joints(out)
