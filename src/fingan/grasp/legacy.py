"""The released Multi-FinGAN evaluation's "epsilon-quality" -- NOT Ferrari–Canny epsilon.

What the released evaluation computes and reports as epsilon-quality is the Euclidean norm of
the minimum-norm point of the convex hull of the (unit) contact normals: no friction cone, no
torques, no contact positions.  It is 0 for a "balanced" grasp (the origin lies in the hull of
the normals) and approaches 1 when all normals point the same way; the paper nevertheless
ranked grasps highest-first by it, i.e. it rewarded one-sided contact sets.  It is kept here,
clearly named, only so reports can show the paper's number beside the true epsilon
(:func:`fingan.grasp.quality.epsilon_quality`).

The sign of the normals does not matter (the norm of the min-norm point of conv(N) and of
conv(-N) are equal), so outward or inward normals give the same value.
"""

from __future__ import annotations

from itertools import combinations
from typing import Any

import numpy as np
import torch
from scipy.optimize import nnls

__all__ = ["legacy_epsilon", "legacy_epsilon_batch", "min_norm_point"]


def _dot(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    # explicit components: torch reductions over a trailing size-3 dim are several times slower
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def min_norm_point(points: Any) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-norm point of conv(points), exactly (active-set NNLS, Lawson–Hanson).

    points (K, d) -> (x (d,), weights (K,) >= 0 summing to 1 with x = weights @ points).
    Uses the identity: for mu >= 0 minimising ||[P^T; 1^T] mu - [0; 1]||^2, the point
    x = P^T mu / sum(mu) is the min-norm point of conv(P) (for fixed x in the hull the best
    scale t = sum(mu) gives t^2||x||^2 + (t - 1)^2 = ||x||^2 / (1 + ||x||^2), increasing in
    ||x||), and sum(mu) = 1 / (1 + ||x||^2) > 0 always.
    """
    P = np.asarray(points.detach().cpu().numpy() if isinstance(points, torch.Tensor) else points, np.float64)
    if P.ndim != 2 or P.shape[0] == 0:
        raise ValueError(f"points must be a non-empty (K, d) array; got shape {P.shape}")
    A = np.vstack([P.T, np.ones((1, P.shape[0]))])
    b = np.zeros(A.shape[0])
    b[-1] = 1.0
    mu, _ = nnls(A, b, maxiter=50 * A.shape[1])
    lam = mu / mu.sum()
    return lam @ P, lam


def legacy_epsilon(normals: Any, points: Any | None = None) -> float:
    """The paper's "epsilon" (released Multi-FinGAN evaluation): NOT Ferrari–Canny.

    normals (C, 3) contact normals (numpy or torch; normalised here, sign irrelevant);
    ``points`` is accepted for call compatibility and ignored (the legacy metric never looked
    at contact positions).  Returns the norm of the min-norm point of conv(unit normals), in
    [0, 1]: 0 when the normals "balance" (origin in their hull), 1 when all are equal.  The
    paper ranked grasps HIGHEST-first by this number.  0 contacts give 0.0.
    """
    del points
    N = np.asarray(
        normals.detach().cpu().numpy() if isinstance(normals, torch.Tensor) else normals, np.float64
    )
    N = N.reshape(-1, 3)
    if N.shape[0] == 0:
        return 0.0
    n = np.linalg.norm(N, axis=1, keepdims=True)
    if np.any(n < 1e-12):
        raise ValueError("normals has a zero-length vector; pass unit (or at least non-zero) contact normals")
    x, _ = min_norm_point(N / n)
    return float(np.linalg.norm(x))


def legacy_epsilon_batch(
    normals: torch.Tensor, mask: torch.Tensor | None = None, *, tol: float = 1e-9
) -> torch.Tensor:
    """Batched, vectorised :func:`legacy_epsilon` in torch (exact, no iterations).

    normals (B, C, 3) contact normals (normalised here), mask (B, C) bool of real contacts ->
    (B,) legacy epsilon in the input's dtype/device.  Exact by enumeration: in 3-D the
    min-norm point of a hull that excludes the origin is the min-norm point of a vertex, edge
    or triangle of the points (Caratheodory on its face), so it is the smallest candidate over
    all 1-, 2- and 3-subsets whose projection falls inside them; the candidate is accepted only
    if it passes the optimality test min_k x . n_k >= ||x||^2 (else the origin is in the hull
    and the value is 0).  Cost O(C^3) per grasp: meant for contact counts up to ~20.
    """
    if not isinstance(normals, torch.Tensor):
        normals = torch.as_tensor(np.asarray(normals), dtype=torch.float64)
    if normals.ndim != 3 or normals.shape[-1] != 3:
        raise ValueError(f"normals must be (B, C, 3); got {tuple(normals.shape)}")
    B, C, _ = normals.shape
    dev, dt = normals.device, normals.dtype
    valid = torch.ones(B, C, dtype=torch.bool, device=dev) if mask is None else mask.to(dev, torch.bool)
    if valid.shape != (B, C):
        raise ValueError(f"mask must be (B, C) = {(B, C)}; got {tuple(valid.shape)}")
    out = torch.zeros(B, dtype=dt, device=dev)
    if C == 0:
        return out
    # real contacts first, then drop the padding columns: the enumeration is O(C^3)
    order = torch.sort((~valid).to(torch.int8), dim=1, stable=True).indices
    normals = normals.gather(1, order[..., None].expand(-1, -1, 3))
    valid = valid.gather(1, order)
    C = int(valid.sum(1).max())
    normals, valid = normals[:, :C], valid[:, :C]
    if C == 0:
        return out
    nrm = normals.norm(dim=-1, keepdim=True)
    if bool(((nrm[..., 0] < 1e-12) & valid).any()):
        raise ValueError("normals has a zero-length vector among the masked-in contacts")
    N = torch.where(valid[..., None], normals / nrm.clamp_min(1e-12), torch.zeros_like(normals))
    inf = torch.tensor(float("inf"), dtype=dt, device=dev)
    best = torch.full((B,), float("inf"), dtype=dt, device=dev)
    best_x = torch.zeros(B, 3, dtype=dt, device=dev)

    def consider(x: torch.Tensor, ok: torch.Tensor) -> None:  # x (B, S, 3), ok (B, S)
        nonlocal best, best_x
        d2 = torch.where(ok, _dot(x, x), inf)
        v, j = d2.min(1)
        better = v < best
        best = torch.where(better, v, best)
        best_x = torch.where(better[:, None], x[torch.arange(B, device=dev), j], best_x)

    # vertices
    consider(N, valid)
    # edges: projection of the origin onto segment [a, b], t in [0, 1]
    if C >= 2:
        ij = torch.tensor(list(combinations(range(C), 2)), device=dev)
        a, b = N[:, ij[:, 0]], N[:, ij[:, 1]]
        ab = b - a
        den = _dot(ab, ab)
        t = (-_dot(a, ab) / den.clamp_min(1e-300)).clamp(0.0, 1.0)
        ok = valid[:, ij[:, 0]] & valid[:, ij[:, 1]] & (den > 1e-24)
        consider(a + t[..., None] * ab, ok)
    # triangles: projection x = a + s e1 + t e2 of the origin onto the plane (2x2 normal
    # equations), kept when s, t >= 0 and s + t <= 1 (inside the triangle)
    if C >= 3:
        ijk = torch.tensor(list(combinations(range(C), 3)), device=dev)
        a = N[:, ijk[:, 0]]
        e1, e2 = N[:, ijk[:, 1]] - a, N[:, ijk[:, 2]] - a
        g11, g12, g22 = _dot(e1, e1), _dot(e1, e2), _dot(e2, e2)
        r1, r2 = -_dot(a, e1), -_dot(a, e2)
        det = g11 * g22 - g12 * g12
        dsafe = torch.where(det > 1e-24, det, torch.ones_like(det))
        s = (g22 * r1 - g12 * r2) / dsafe
        t = (g11 * r2 - g12 * r1) / dsafe
        inside = (s >= -tol) & (t >= -tol) & (s + t <= 1 + tol)
        ok = valid[:, ijk[:, 0]] & valid[:, ijk[:, 1]] & valid[:, ijk[:, 2]] & (det > 1e-24) & inside
        consider(a + s[..., None] * e1 + t[..., None] * e2, ok)
    # optimality: x* is the min-norm point iff x* . n_k >= ||x*||^2 for every point n_k
    proj = torch.where(valid, _dot(N, best_x[:, None]), inf).min(1).values
    optimal = proj >= best - tol
    out = torch.where(optimal & valid.any(1), best.clamp_min(0).sqrt(), out)
    return out
