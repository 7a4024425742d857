"""Search energies of the annealing planner (GraspIt `ContactEnergy`, `PotentialQualityEnergy`).

Both work on the hand's virtual contacts, batched over B chains, and use only the module
contracts of docs/conventions.md: ``hand.virtual_contacts(pose, q) -> (points (B,V,3), normals
(B,V,3))`` (normals point out of the link surface, i.e. towards where the object should be),
optionally ``hand.surface_points(pose, q)`` for the collision test, and ``obj.sdf.query(points)
-> (distance (...), gradient (...,3))`` (metres, negative inside), ``obj.center_of_mass``,
``obj.max_radius``.  Each energy returns a dict of (B,) tensors: ``total`` (what the annealer
minimises), its terms, and ``legal`` (bool).

For a virtual contact at x with SDF d(x) and gradient g(x) (outward normal direction): the
nearest object surface point is ``s = x - d g``, the direction from the contact to it is ``-g``
(outside the object; GraspIt never evaluates states inside), and ``cos = n . (-g)`` is the
alignment of the contact normal with it.

- Hand contacts (GraspIt ContactEnergy): mean over contacts of ``|d_mm| + 50 (1 - cos)``.
- Potential quality (GraspIt PotentialQualityEnergy): each contact's friction-cone wrenches are
  scaled by ``sf = cos(pi d_mm / 50) + 1`` when ``d <= 50 mm`` and ``cos >= 0.7`` (else 0);
  contacts with ``sf > 0.25`` are active; with >= 3 active contacts the epsilon quality of the
  hull of their scaled wrenches is computed, ``gq = -1`` otherwise or when the origin is not
  strictly inside; energy ``-gq``.  GraspIt evaluates this in the 3-D force subspace ("to make
  computations more efficient, we only use a 3D approximation of the 6D wrench space");
  ``wrench_space="force"`` (default) does the same, ``"full"`` adds torques about the centre of
  mass divided by the object's max radius.  Friction cones: ``cone_edges`` edges
  ``f = n_in + mu (cos t1 + sin t2)`` (unit normal force along the inward normal ``-g``) applied
  at ``s``.  The hull epsilon is computed here (``backend="planner"``, scipy qhull per chain,
  only for chains with enough active contacts), or, with ``backend="grasp"``, by
  ``fingan.grasp.quality.epsilon_quality_batch`` imported at call time (unscaled cones at the
  active contacts: that function knows nothing of GraspIt's scaling; called as
  ``epsilon_quality_batch(points (B,C,3), normals (B,C,3) outward, mask=(B,C) bool, friction=,
  torque_radius=, center=, cone_edges=, n_jobs=1, volume="none") -> (eps (B,), vol)``).
- Collision (GraspIt rejects colliding states as illegal): points of the hand (its surface
  samples, or the virtual contacts) deeper than ``tolerance`` inside the object make the state
  illegal and add ``energy + depth_weight * depth_mm`` to the total, so an illegal state is
  never preferred to a legal one (an energy rise of 1000 is accepted with probability
  ``exp(-1e-3 / T) ~ 0`` at GraspIt's temperatures) and colliding starts are pulled out.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import torch
from scipy.spatial import ConvexHull, QhullError

from ..grasp.quality import epsilon_quality_batch

Tensor = torch.Tensor


# --------------------------------------------------------------------------- geometry helpers


def object_center(obj) -> Tensor:
    """obj.center_of_mass (numpy, list or torch on any device) -> (3,) float64 CPU tensor."""
    c = obj.center_of_mass
    c = c.detach().cpu() if isinstance(c, Tensor) else torch.as_tensor(np.asarray(c, dtype=np.float64))
    return c.to(torch.float64).flatten()


def contact_geometry(obj, points: Tensor, normals: Tensor) -> dict[str, Tensor]:
    """SDF at contacts points (B,V,3) with link normals (B,V,3) ->
    distance (B,V) m, gradient (B,V,3) unit, cos (B,V) alignment of n with -g, surface (B,V,3)."""
    d, g = obj.sdf.query(points)
    d = d.to(points.dtype)
    g = g.to(points.dtype)
    g = g / g.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    n = normals / normals.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    cos = -(n * g).sum(-1)
    surface = points - d[..., None] * g
    return dict(distance=d, gradient=g, cos=cos, surface=surface)


def _spread_subset(n: int, k: int | None) -> Tensor | None:
    """Evenly spaced indices of at most k of n samples (None: all)."""
    if not k or k >= n:
        return None
    return torch.unique(torch.linspace(0, n - 1, int(k)).round().long())


def collision_terms(
    hand,
    obj,
    pose: Tensor,
    q: Tensor,
    *,
    points: str = "surface",
    tolerance: float = 0.002,
    energy: float = 1000.0,
    depth_weight: float = 10.0,
    max_points: int | None = None,
    sdf_backend: str | None = None,
    contact_points: Tensor | None = None,
) -> dict[str, Tensor]:
    """Interpenetration test of a batch of hand states.

    points: "surface" (``hand.surface_points``; falls back to the virtual contacts when the hand
    has none), "virtual" (the virtual contacts, ``contact_points`` (B,V,3) if given) or "none".
    max_points: at most this many surface samples, evenly spaced through the (link-sorted)
    sample list so every link keeps its share (None/0: all, exact; the default).
    sdf_backend: passed as ``obj.sdf.query(points, backend=...)`` when set (an `SDFGrid` option).
    Why these knobs: the SDF query of all samples of every chain dominates an iteration
    (2032 samples x 64 chains = 130k points: ~160 ms with the eager kernel on this busy CPU,
    ~30 ms with the compiled one after a one-off ~30 s compile, vs ~15 ms for everything else).
    512 samples (~1 cm apart on the BH8-280) are ~4x cheaper but miss shallow penetrations
    (measured: up to ~6 mm deep on a box), so the exact test is the default.
    Returns penetration_mm (B,) = deepest point beyond ``tolerance`` (mm, 0 when none),
    legal (B,) bool, penalty (B,) = ``energy + depth_weight * penetration_mm`` where illegal.
    """
    B = pose.shape[0]
    zeros = torch.zeros(B, dtype=pose.dtype, device=pose.device)
    if points == "none":
        return dict(
            penetration_mm=zeros, legal=torch.ones(B, dtype=torch.bool, device=pose.device), penalty=zeros
        )
    if points == "surface" and hasattr(hand, "surface_points"):
        pts = hand.surface_points(pose, q)[0]
        sub = _spread_subset(pts.shape[1], max_points)
        if sub is not None:
            pts = pts[:, sub.to(pts.device)]
    elif points in ("surface", "virtual"):
        pts = contact_points if contact_points is not None else hand.virtual_contacts(pose, q)[0]
    else:
        raise ValueError(f"unknown collision points {points!r}: use 'surface', 'virtual' or 'none'")
    if sdf_backend is not None:
        d = obj.sdf.query(pts, backend=sdf_backend)[0]
    elif hasattr(obj.sdf, "distance"):  # distance only: several times cheaper than query
        d = obj.sdf.distance(pts)
    else:
        d = obj.sdf.query(pts)[0]
    depth = (-d.to(pose.dtype) - tolerance).clamp_min(0.0).amax(-1)
    colliding = depth > 0
    pen_mm = depth * 1000.0
    penalty = torch.where(colliding, energy + depth_weight * pen_mm, zeros)
    return dict(penetration_mm=pen_mm, legal=~colliding, penalty=penalty)


# --------------------------------------------------------------------------- hand contacts


def hand_contacts_energy(
    hand, obj, pose: Tensor, q: Tensor, *, normal_weight: float = 50.0, collision: dict | None = None
) -> dict[str, Tensor]:
    """GraspIt "Hand Contacts": mean over virtual contacts of ``|d_mm| + normal_weight (1 - cos)``.

    pose (B,4,4) T_object_palm, q (B,7) rad -> dict of (B,): total (+ collision penalty),
    distance_mm (mean |d| in mm), alignment (mean normal_weight (1 - cos)), penetration_mm,
    penalty, legal.
    """
    pts, nrm = hand.virtual_contacts(pose, q)
    geo = contact_geometry(obj, pts, nrm)
    dist_mm = geo["distance"].abs() * 1000.0
    align = normal_weight * (1.0 - geo["cos"])
    col = collision_terms(hand, obj, pose, q, contact_points=pts, **(collision or {}))
    base = (dist_mm + align).mean(-1)
    return dict(
        total=base + col["penalty"],
        contact_energy=base,
        distance_mm=dist_mm.mean(-1),
        alignment=align.mean(-1),
        **col,
    )


# --------------------------------------------------------------------------- potential quality


def potential_scaling(
    distance_mm: Tensor, cos: Tensor, *, max_distance_mm: float = 50.0, min_cos: float = 0.7
) -> Tensor:
    """GraspIt's potentialQualityScalingFunction: ``cos(pi d/50) + 1`` for ``d <= 50 mm`` and
    ``cos >= 0.7``, else 0 (same shape as the inputs; 2 at contact, 0 at 50 mm)."""
    sf = torch.cos(math.pi * distance_mm / max_distance_mm) + 1.0
    ok = (cos >= min_cos) & (distance_mm <= max_distance_mm)
    return torch.where(ok, sf, torch.zeros_like(sf))


def tangent_basis(n: Tensor) -> tuple[Tensor, Tensor]:
    """Two unit tangents (...,3) orthogonal to unit normals n (...,3) and to each other."""
    a = torch.where(
        (n[..., :1].abs() < 0.9),
        torch.tensor([1.0, 0.0, 0.0], dtype=n.dtype, device=n.device),
        torch.tensor([0.0, 1.0, 0.0], dtype=n.dtype, device=n.device),
    )
    t1 = torch.cross(n, a.expand_as(n), dim=-1)
    t1 = t1 / t1.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    t2 = torch.cross(n, t1, dim=-1)
    return t1, t2


def friction_cone_wrenches(
    points: Tensor,
    inward_normals: Tensor,
    *,
    friction: float,
    cone_edges: int = 8,
    scale: Tensor | None = None,
    center=None,
    torque_radius: float = 1.0,
    wrench_space: str = "force",
) -> Tensor:
    """Friction-cone edge wrenches of contacts.

    points (B,C,3) m, inward_normals (B,C,3) unit (direction of the normal force on the object),
    scale (B,C) per-contact factor -> (B, C*cone_edges, 3) forces (``wrench_space="force"``) or
    (B, C*cone_edges, 6) [force, torque / torque_radius] about ``center`` (``"full"``).
    Edge j: ``f = n + friction (cos(2 pi j/E) t1 + sin(2 pi j/E) t2)``.
    """
    t1, t2 = tangent_basis(inward_normals)
    th = torch.arange(cone_edges, dtype=points.dtype, device=points.device) * (2 * math.pi / cone_edges)
    f = inward_normals[..., None, :] + friction * (
        torch.cos(th)[:, None] * t1[..., None, :] + torch.sin(th)[:, None] * t2[..., None, :]
    )  # (B,C,E,3)
    if scale is not None:
        f = f * scale[..., None, None]
    B, C = points.shape[:2]
    if wrench_space == "force":
        return f.reshape(B, C * cone_edges, 3)
    if wrench_space != "full":
        raise ValueError(
            f"unknown wrench_space {wrench_space!r}: use 'force' (GraspIt's potential quality) or 'full'"
        )
    c = (
        torch.zeros(3, dtype=points.dtype, device=points.device)
        if center is None
        else torch.as_tensor(center, dtype=points.dtype, device=points.device)
    )
    r = (points - c)[..., None, :].expand_as(f)
    tau = torch.cross(r, f, dim=-1) / torque_radius
    return torch.cat([f, tau], dim=-1).reshape(B, C * cone_edges, 6)


def hull_epsilon(wrenches: np.ndarray) -> float:
    """Epsilon of one wrench set (W, D): distance from the origin to the nearest facet of the
    convex hull, or -1 when the origin is not strictly inside or the hull is degenerate."""
    W, D = wrenches.shape
    if W <= D:
        return -1.0
    try:
        eq = ConvexHull(wrenches).equations  # rows [unit normal, offset], inside: n.x + offset <= 0
    except (QhullError, ValueError):
        return -1.0
    off = eq[:, -1]
    if not np.all(off < -1e-12):
        return -1.0
    return float(-off.max())


def hull_epsilon_batch(wrenches: Tensor, valid: Tensor) -> Tensor:
    """(B, W, D) wrenches with (B, W) valid mask -> (B,) float64 epsilon (-1 when not force-closure).

    qhull runs once per chain that has more than D valid wrenches (a loop over those chains only).
    """
    B, W, D = wrenches.shape
    out = torch.full((B,), -1.0, dtype=torch.float64)
    counts = valid.sum(-1).cpu()
    w = wrenches.detach().to("cpu", torch.float64).numpy()
    v = valid.cpu().numpy()
    for b in torch.nonzero(counts > D).flatten().tolist():
        out[b] = hull_epsilon(w[b][v[b]])
    return out.to(wrenches.device)


def _grasp_epsilon_batch(
    points: Tensor,
    outward_normals: Tensor,
    mask: Tensor,
    *,
    friction: float,
    torque_radius: float,
    center,
    cone_edges: int,
) -> Tensor:
    # serial and epsilon-only is what pays inside an annealing step
    eps, _ = epsilon_quality_batch(
        points.detach().cpu(),
        outward_normals.detach().cpu(),
        mask=mask,
        friction=friction,
        torque_radius=torque_radius,
        center=center,
        cone_edges=cone_edges,
        n_jobs=1,
        volume="none",
    )
    eps = torch.as_tensor(np.asarray(eps), dtype=torch.float64, device=points.device)
    # GraspIt's convention for this energy: -1 for anything that is not force-closure.
    return torch.where(eps > 0, eps, torch.full_like(eps, -1.0))


def potential_quality_energy(
    hand,
    obj,
    pose: Tensor,
    q: Tensor,
    *,
    friction: float = 1.0,
    max_distance: float = 0.05,
    min_cos: float = 0.7,
    active_factor: float = 0.25,
    min_contacts: int = 3,
    cone_edges: int = 8,
    wrench_space: str = "force",
    backend: str = "planner",
    collision: dict | None = None,
    epsilon_fn: Callable | None = None,
) -> dict[str, Tensor]:
    """GraspIt "Potential Quality": ``-gq`` (gq = epsilon of the scaled wrenches, -1 if not FC).

    pose (B,4,4), q (B,7) -> dict of (B,): total (``-gq`` + collision penalty), epsilon (gq),
    n_active (active contacts), scaling (mean factor over contacts), penetration_mm, penalty,
    legal.  ``epsilon_fn(wrenches (B,W,D), valid (B,W)) -> (B,)`` overrides the hull routine
    (tests); max_distance in metres.
    """
    pts, nrm = hand.virtual_contacts(pose, q)
    geo = contact_geometry(obj, pts, nrm)
    dist_mm = geo["distance"].abs() * 1000.0
    sf = potential_scaling(dist_mm, geo["cos"], max_distance_mm=max_distance * 1000.0, min_cos=min_cos)
    active = sf > active_factor
    n_active = active.sum(-1)
    enough = n_active >= min_contacts
    B, V = active.shape
    center = object_center(obj).to(dtype=pts.dtype, device=pts.device)
    radius = float(obj.max_radius)
    gq = torch.full((B,), -1.0, dtype=torch.float64, device=pts.device)
    if bool(enough.any()):
        sel = torch.nonzero(enough).flatten()
        if backend == "planner":
            w = friction_cone_wrenches(
                geo["surface"][sel],
                -geo["gradient"][sel],
                friction=friction,
                cone_edges=cone_edges,
                scale=sf[sel],
                center=center,
                torque_radius=radius,
                wrench_space=wrench_space,
            )
            valid = active[sel][..., None].expand(-1, -1, cone_edges).reshape(len(sel), V * cone_edges)
            gq[sel] = (epsilon_fn or hull_epsilon_batch)(w, valid).to(gq)
        elif backend == "grasp":
            gq[sel] = _grasp_epsilon_batch(
                geo["surface"][sel],
                geo["gradient"][sel],
                active[sel],
                friction=friction,
                torque_radius=radius,
                center=center,
                cone_edges=cone_edges,
            ).to(gq)
        else:
            raise ValueError(f"unknown potential quality backend {backend!r}: use 'planner' or 'grasp'")
    col = collision_terms(hand, obj, pose, q, contact_points=pts, **(collision or {}))
    base = (-gq).to(pose.dtype)
    return dict(
        total=base + col["penalty"],
        quality_energy=base,
        epsilon=gq.to(pose.dtype),
        n_active=n_active.to(pose.dtype),
        scaling=sf.mean(-1),
        **col,
    )


# --------------------------------------------------------------------------- factory


ENERGIES = {"hand_contacts": hand_contacts_energy, "potential_quality": potential_quality_energy}


def make_energy(name: str, hand, obj, **params) -> Callable[[Tensor, Tensor], dict]:
    """energy name ("hand_contacts" | "potential_quality") + keyword parameters ->
    ``fn(pose (B,4,4), q (B,7)) -> dict`` for `fingan.baseline.annealing.anneal`."""
    if name not in ENERGIES:
        raise ValueError(
            f"unknown annealing energy {name!r}: use one of {sorted(ENERGIES)} (baseline.energy)"
        )
    fn = ENERGIES[name]

    def energy(pose: Tensor, q: Tensor) -> dict:
        return fn(hand, obj, pose, q, **params)

    return energy
