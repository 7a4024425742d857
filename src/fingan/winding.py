"""Inside/outside by the generalised winding number (Jacobson et al. 2013): the one inside rule.

`w(p) = (1 / 4π) Σ_faces Ω_f(p)`, the solid angles Ω_f the mesh's triangles subtend at p. For a
closed, consistently outward-oriented mesh w is exactly 1 inside and 0 outside; for a slightly
open scan it varies smoothly near the holes and stays near 0/1 elsewhere. A point is inside when
`w > 0.5` (docs/conventions.md). Unlike ray parity (trimesh's `contains`, whose embree backend
answers differently on repeated calls for the same points), it is deterministic and robust to
small holes.

- `winding_number`: libigl's fast winding number (Barnes–Hut: exact near field, dipole
  expansion far away), deterministic; what the SDF build and the hand's interior samples use.
- `winding_number_exact`: libigl's exact direct sum (C++), the reference tests and
  `python -m fingan.objects` check against.
- `winding_number_reference`: the same direct sum in plain torch (float64), the naive reference
  the two libigl calls are tested against.
"""

from __future__ import annotations

import math

import igl
import numpy as np
import torch

INSIDE_THRESHOLD = 0.5


def _mesh_arrays(vertices, faces, points):
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    p = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(
            f"winding number: vertices (V, 3) and faces (F, 3) expected, got {v.shape} and {f.shape}"
        )
    return v, f, p


def winding_number(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Fast generalised winding number of points (..., 3) w.r.t. the mesh -> (P,) float64.

    vertices (V, 3), faces (F, 3), points in the mesh's units. Deterministic (same input, same
    bits). Approximation error is far below the 0.5 threshold except within float noise of the
    surface, where the near field is summed exactly.
    """
    v, f, p = _mesh_arrays(vertices, faces, points)
    if len(p) == 0:
        return np.zeros(0)
    return np.asarray(igl.fast_winding_number(v, f, p), dtype=np.float64)


def winding_number_exact(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Exact generalised winding number (direct sum over every face) -> (P,) float64."""
    v, f, p = _mesh_arrays(vertices, faces, points)
    if len(p) == 0:
        return np.zeros(0)
    return np.asarray(igl.winding_number(v, f, p), dtype=np.float64)


def winding_number_reference(
    vertices: torch.Tensor, faces: torch.Tensor, points: torch.Tensor, chunk: int = 4096
) -> torch.Tensor:
    """Exact winding number in torch: (P,) for points (P, 3), vertices (V, 3), faces (F, 3) long.

    Van Oosterom–Strackee: tan(Ω/2) = a·(b×c) / (|a||b||c| + (a·b)|c| + (b·c)|a| + (c·a)|b|)
    with a, b, c the triangle's corners relative to the point. O(P·F); chunks of `chunk` points.
    """
    V = torch.as_tensor(vertices, dtype=torch.float64)
    F = torch.as_tensor(faces, dtype=torch.long)
    P = torch.as_tensor(points, dtype=torch.float64).reshape(-1, 3)
    tri = V[F]  # (F, 3, 3)
    out = torch.empty(len(P), dtype=torch.float64)
    for s in range(0, len(P), chunk):
        rel = tri[None] - P[s : s + chunk, None, None, :]  # (p, F, 3, 3)
        a, b, c = rel[:, :, 0], rel[:, :, 1], rel[:, :, 2]
        la, lb, lc = a.norm(dim=-1), b.norm(dim=-1), c.norm(dim=-1)
        num = (a * torch.cross(b, c, dim=-1)).sum(-1)
        den = la * lb * lc + (a * b).sum(-1) * lc + (b * c).sum(-1) * la + (c * a).sum(-1) * lb
        out[s : s + chunk] = (2.0 * torch.atan2(num, den)).sum(-1) / (4.0 * math.pi)
    return out


def inside_mesh(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(P,) bool: winding number > 0.5 (fast winding number)."""
    return winding_number(vertices, faces, points) > INSIDE_THRESHOLD
