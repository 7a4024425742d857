"""Signed-distance grids: build from a watertight mesh, cache on disk, query in torch.

Convention: signed distance in metres, negative inside the object, positive outside.

Grid layout: values live on the nodes `origin + pitch * (i, j, k)`, `0 <= i < nx` etc., stored
as one packed float32 array `(nx*ny*nz, 4)` = (distance, d/dx, d/dy, d/dz) in C order (x major),
so one query gathers 8 corners x 4 channels with flat indices.

Build (`build_sdf`):
1. exact point-triangle distances for every node within `band` voxels of the surface: each
   triangle is paired with the nodes of its (band-padded) bounding box, all pairs are evaluated
   in batched torch and reduced with a scatter-min (no Python loop over points);
2. every other node takes the exact distance to the closest *triangle* of its nearest band node
   (`scipy.ndimage.distance_transform_edt` with indices): an upper bound, exact when the true
   closest point lies on that triangle and very close otherwise;
3. sign: inside where the generalised winding number of the node exceeds 0.5
   (`fingan.winding`, libigl's fast winding number) at every node: deterministic, exact for
   closed meshes, robust for slightly open ones;
4. gradient channels: central differences of the distance grid, optionally Gaussian-smoothed.

Query (`SDFGrid.query`): trilinear interpolation of all four channels, so the returned gradient
is the smooth, interpolated gradient field (good normals); autograd back-propagates the exact
derivative of the returned distance (custom autograd function, computed in the same pass from
the 8 corner values), or optionally the smooth field. Points outside the
grid box are clamped onto it: distance = boundary value + distance to the box, gradient = the
in-box gradient in the unclamped axes + the outward unit vector, i.e. the exact derivative of
that extension, so it stays positive and keeps growing with distance.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy import ndimage

from ..paths import cache_dir as default_cache_dir
from ..runtime import atomic_path, cache_write_failed, remove_stale_temporaries
from ..winding import inside_mesh, winding_number_exact, INSIDE_THRESHOLD
from ..schemas import SDFSettings  # noqa: F401  (the dataset schema's `sdf` node)
from .native import native_distance

log = logging.getLogger(__name__)

# Bump when the build algorithm changes so stale cache files are not reused.
SDF_VERSION = 3


# --------------------------------------------------------------------------------------------
# Query kernel


def _trilinear_kernel(
    points: torch.Tensor, packed: torch.Tensor, meta: torch.Tensor, strides: torch.Tensor, exact: bool = False
):
    """Distance, gradient field (and optionally the exact derivative) at points (P, 3).

    packed (N, 4): (distance, gradient xyz) per node; meta (7,) float: origin (3), 1/pitch,
    nx-1, ny-1, nz-1; strides (3,) long. Everything is a tensor so one compiled graph serves
    every grid shape. exact=True also returns d(distance)/d(points) of this very function
    (trilinear derivative inside the box, outward unit vector outside), else None.
    """
    origin = meta[0:3]
    inv_pitch = meta[3]
    nmax = meta[4:7]
    u = (points - origin) * inv_pitch  # node coordinates (P, 3)
    uc = torch.minimum(torch.clamp(u, min=0.0), nmax)  # clamped onto the grid box
    i0 = torch.minimum(uc.floor(), (nmax - 1.0).clamp(min=0.0))
    f = uc - i0
    base = (i0.long() * strides).sum(-1)
    fx, fy, fz = f[:, 0:1], f[:, 1:2], f[:, 2:3]
    gx, gy, gz = 1.0 - fx, 1.0 - fy, 1.0 - fz
    sx, sy, sz = strides[0], strides[1], strides[2]
    c000, c001 = packed[base], packed[base + sz]
    c010, c011 = packed[base + sy], packed[base + sy + sz]
    c100, c101 = packed[base + sx], packed[base + sx + sz]
    c110, c111 = packed[base + sx + sy], packed[base + sx + sy + sz]
    # interpolate along z, then y, then x (all four channels at once)
    c00 = c000 * gz + c001 * fz
    c01 = c010 * gz + c011 * fz
    c10 = c100 * gz + c101 * fz
    c11 = c110 * gz + c111 * fz
    c0 = c00 * gy + c01 * fy
    c1 = c10 * gy + c11 * fy
    out = c0 * gx + c1 * fx
    off = (u - uc) / inv_pitch  # (P, 3) metres outside the box
    d_out = off.norm(dim=-1)
    unit_out = off / d_out.clamp(min=1e-30)[:, None]  # zero inside the box
    inside_axis = off == 0
    zero = torch.zeros_like(off)
    grad = torch.where(inside_axis, out[:, 1:4], zero) + unit_out
    exact_grad = None
    if exact:
        # Fresh scalar loads of the distance channel (rather than reusing the 4-channel corner
        # tensors) keep this a single fused loop under torch.compile.
        v = packed[:, 0]
        v000, v001, v010, v011 = v[base], v[base + sz], v[base + sy], v[base + sy + sz]
        v100, v101 = v[base + sx], v[base + sx + sz]
        v110, v111 = v[base + sx + sy], v[base + sx + sy + sz]
        ax, ay, az = fx[:, 0], fy[:, 0], fz[:, 0]
        bx, by, bz = 1.0 - ax, 1.0 - ay, 1.0 - az
        ddx = (
            (v100 - v000) * by * bz
            + (v101 - v001) * by * az
            + (v110 - v010) * ay * bz
            + (v111 - v011) * ay * az
        )
        ddy = (
            (v010 - v000) * bx * bz
            + (v011 - v001) * bx * az
            + (v110 - v100) * ax * bz
            + (v111 - v101) * ax * az
        )
        ddz = (
            (v001 - v000) * bx * by
            + (v011 - v010) * bx * ay
            + (v101 - v100) * ax * by
            + (v111 - v110) * ax * ay
        )
        tri = torch.stack([ddx, ddy, ddz], -1) * inv_pitch
        exact_grad = torch.where(inside_axis, tri, zero) + unit_out
    return out[:, 0] + d_out, grad, exact_grad


def _trilinear_distance(
    points: torch.Tensor, values: torch.Tensor, meta: torch.Tensor, strides: torch.Tensor
) -> torch.Tensor:
    """Distance only (P,) at points (P, 3): `_trilinear_kernel`'s first output from the distance
    channel `values` (N,) alone, ~4x cheaper in eager torch (8 scalar gathers, no gradient)."""
    origin, inv_pitch, nmax = meta[0:3], meta[3], meta[4:7]
    u = (points - origin) * inv_pitch
    uc = torch.minimum(torch.clamp(u, min=0.0), nmax)
    i0 = torch.minimum(uc.floor(), (nmax - 1.0).clamp(min=0.0))
    f = uc - i0
    fx, fy, fz = f[:, 0], f[:, 1], f[:, 2]
    gx, gy, gz = 1.0 - fx, 1.0 - fy, 1.0 - fz
    base = (i0.long() * strides).sum(-1)
    sx, sy, sz = strides.tolist()
    v = values
    # the same operations in the same order as `_trilinear_kernel`: bitwise the same distance
    c00 = v[base] * gz + v[base + sz] * fz
    c01 = v[base + sy] * gz + v[base + sy + sz] * fz
    c10 = v[base + sx] * gz + v[base + sx + sz] * fz
    c11 = v[base + sx + sy] * gz + v[base + sx + sy + sz] * fz
    inside = (c00 * gy + c01 * fy) * gx + (c10 * gy + c11 * fy) * fx
    return inside + ((u - uc) / inv_pitch).norm(dim=-1)


_COMPILED: dict[str, Any] = {"fn": None, "failed": False}


def _compiled_kernel():
    """torch.compile'd kernel (fused C++ loop: ~10x faster than eager for 1e6 points), or None."""
    if _COMPILED["failed"] or os.environ.get("FINGAN_SDF_COMPILE", "1") == "0":
        return None
    if _COMPILED["fn"] is None:
        try:
            _COMPILED["fn"] = torch.compile(_trilinear_kernel, dynamic=True)
        except Exception as exc:  # no compiler on this machine: stay eager
            warnings.warn(f"SDF query: torch.compile unavailable ({exc}); using eager torch")
            _COMPILED["failed"] = True
            return None
    return _COMPILED["fn"]


def _run_kernel(points, packed, meta, strides, backend: str, exact: bool):
    if backend == "auto":
        backend = "compiled" if points.shape[0] >= SDFGrid.compile_threshold else "eager"
    if backend == "compiled":
        fn = _compiled_kernel()
        if fn is not None:
            try:
                return fn(points, packed, meta, strides, exact)
            except Exception as exc:
                warnings.warn(
                    f"SDF query: compiled kernel failed ({type(exc).__name__}: {exc}); "
                    "falling back to eager torch (set FINGAN_SDF_COMPILE=0 to skip)"
                )
                _COMPILED["failed"] = True
    elif backend != "eager":
        raise ValueError(f"SDFGrid.query: backend must be 'auto', 'eager' or 'compiled', got {backend!r}")
    return _trilinear_kernel(points, packed, meta, strides, exact)


class _SDFQueryFn(torch.autograd.Function):
    """Backward: grad_points = grad_distance * (exact derivative, or the gradient field)."""

    @staticmethod
    def forward(ctx, points, packed, meta, strides, backend, exact):
        dist, grad, exact_grad = _run_kernel(points, packed, meta, strides, backend, exact)
        ctx.save_for_backward(exact_grad if exact else grad)
        ctx.mark_non_differentiable(grad)
        return dist, grad

    @staticmethod
    def backward(ctx, g_dist, g_grad):
        (dd,) = ctx.saved_tensors
        return g_dist[:, None] * dd, None, None, None, None, None


def _as_points(points, what: str) -> torch.Tensor:
    """points (..., 3) as a floating tensor (integers become float32), or a clear error."""
    points = torch.as_tensor(points)
    if not points.is_floating_point():
        points = points.to(torch.float32)
    if points.shape[-1] != 3:
        raise ValueError(f"SDFGrid.{what}: points must be (..., 3), got {tuple(points.shape)}")
    return points


class SDFGrid:
    """A dense signed-distance grid (metres, negative inside) with trilinear queries.

    Attributes: `origin` (3,) numpy, metres (node (0,0,0)); `pitch` float, metres; `shape`
    (nx, ny, nz); `packed` torch (nx*ny*nz, 4) float32 = (distance, gradient xyz); `key` the
    cache key (hash of mesh content + settings); `settings`; `build_info` (timings, method).
    """

    # Point count from which `query(backend="auto")` uses the torch.compile'd kernel.
    compile_threshold: int = 262_144

    def __init__(
        self,
        values: np.ndarray,
        gradient: np.ndarray,
        origin: np.ndarray,
        pitch: float,
        key: str = "",
        settings: SDFSettings | None = None,
        build_info: dict[str, Any] | None = None,
    ):
        values = np.asarray(values, dtype=np.float32)
        gradient = np.asarray(gradient, dtype=np.float32)
        if values.ndim != 3 or gradient.shape != values.shape + (3,) or min(values.shape) < 2:
            raise ValueError(
                f"SDFGrid: values (nx,ny,nz>=2) and gradient (nx,ny,nz,3) expected, "
                f"got {values.shape} and {gradient.shape}"
            )
        self.shape = tuple(int(s) for s in values.shape)
        self.origin = np.asarray(origin, dtype=np.float64).reshape(3)
        self.pitch = float(pitch)
        self.key = key
        self.settings = settings or SDFSettings()
        self.build_info = dict(build_info or {})
        packed = np.concatenate([values[..., None], gradient], axis=-1).reshape(-1, 4)
        self.packed = torch.from_numpy(np.ascontiguousarray(packed))
        nx, ny, nz = self.shape
        self._strides = torch.tensor([ny * nz, nz, 1], dtype=torch.long)
        self._cache: dict[tuple, tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = {}

    # -- views --------------------------------------------------------------------------------
    @property
    def values(self) -> np.ndarray:
        """(nx, ny, nz) float32 signed distances at the nodes."""
        return self.packed[:, 0].numpy().reshape(self.shape)

    @property
    def gradient(self) -> np.ndarray:
        """(nx, ny, nz, 3) float32 gradient channels at the nodes."""
        return self.packed[:, 1:].numpy().reshape(self.shape + (3,))

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) metres: the grid box (first and last node)."""
        return np.stack([self.origin, self.origin + self.pitch * (np.array(self.shape) - 1)])

    def inside_bounds(self) -> np.ndarray:
        """(2, 3) metres: a box outside which the interpolated distance is >= 0, so no point outside
        it is inside the object (a cull for depth queries; cached).

        A cell's trilinear value is a convex combination of its 8 corners, so only cells with a
        negative corner can be negative: the box spans the negative nodes plus one pitch each side.
        Outside the grid the distance is the boundary value plus the distance to the box, so a side
        whose boundary nodes are negative is open (+-inf). No negative node gives an empty box."""
        if getattr(self, "_inside_bounds", None) is None:
            neg = np.argwhere(self.values < 0)
            if not len(neg):
                box = np.array([[np.inf] * 3, [-np.inf] * 3])
            else:
                n = np.array(self.shape)
                i_lo, i_hi = neg.min(0), neg.max(0)
                lo = np.where(i_lo == 0, -np.inf, self.origin + self.pitch * (i_lo - 1))
                hi = np.where(i_hi == n - 1, np.inf, self.origin + self.pitch * (i_hi + 1))
                box = np.stack([lo, hi])
            self._inside_bounds = box
        return self._inside_bounds

    def nodes(self) -> np.ndarray:
        """(nx, ny, nz, 3) float64 node positions, metres."""
        axes = [self.origin[i] + self.pitch * np.arange(self.shape[i]) for i in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def _tensors(self, dtype: torch.dtype, device: torch.device):
        k = (dtype, device)
        if k not in self._cache:
            meta = torch.tensor(
                [*self.origin, 1.0 / self.pitch, *(np.array(self.shape) - 1.0)], dtype=dtype, device=device
            )
            self._cache[k] = (self.packed.to(device=device, dtype=dtype), meta, self._strides.to(device))
        return self._cache[k]

    # -- queries ------------------------------------------------------------------------------
    def query(
        self, points: torch.Tensor, backend: str = "auto", autograd: str = "exact"
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Signed distance and gradient at `points`.

        points: (..., 3) metres in the object frame, float32 or float64, any device.
        Returns distance (...) metres (negative inside) and gradient (..., 3): the interpolated
        (smooth) gradient field, ~unit, outward; use it as the surface normal.
        Differentiable w.r.t. points (the gradient output carries no graph): autograd="exact"
        back-propagates the exact derivative of the returned distance (matches finite
        differences), "field" the smooth gradient field instead. backend: "auto" (compiled
        kernel from `compile_threshold` points, else eager), "eager" or "compiled".
        """
        if autograd not in ("exact", "field"):
            raise ValueError(f"SDFGrid.query: autograd must be 'exact' or 'field', got {autograd!r}")
        points = _as_points(points, "query")
        lead = points.shape[:-1]
        flat = points.reshape(-1, 3)
        if not bool(torch.isfinite(flat).all()):  # NaN would index outside the grid, not clamp onto it
            bad = (~torch.isfinite(flat).all(-1)).nonzero().squeeze(-1)  # only on the error path
            raise ValueError(
                f"SDFGrid.query: {bad.numel()} of {flat.shape[0]} points are NaN or infinite (the first at "
                f"index {int(bad[0])}): the poses or joint angles that made them are not finite (a diverged "
                "training run: lower train.lr, or check the inputs for NaNs)"
            )
        packed, meta, strides = self._tensors(flat.dtype, flat.device)
        if flat.requires_grad and torch.is_grad_enabled():
            dist, grad = _SDFQueryFn.apply(flat, packed, meta, strides, backend, autograd == "exact")
        else:
            with torch.no_grad():
                dist, grad, _ = _run_kernel(flat.detach(), packed, meta, strides, backend, False)
        return dist.reshape(lead), grad.reshape(lead + (3,))

    def distance(self, points: torch.Tensor, backend: str = "auto") -> torch.Tensor:
        """Signed distance only, (...) metres: `query(points)[0]`, cheaper where no gradient is
        needed.  backend "auto": the native kernel (`native.py`) for CPU float points, else the
        compiled kernel from `compile_threshold` points, else eager torch; "native", "eager"
        (the distance-channel torch kernel) or "compiled" force one ("native" falls back to
        eager where it cannot serve).  Differentiable like `query` when points require grad."""
        if backend not in ("auto", "eager", "compiled", "native"):
            raise ValueError(
                f"SDFGrid.distance: backend must be 'auto', 'native', 'eager' or 'compiled', got {backend!r}"
            )
        points = _as_points(points, "distance")
        if (points.requires_grad and torch.is_grad_enabled()) or backend == "compiled":
            return self.query(points, backend="auto" if backend == "native" else backend)[0]
        flat = points.reshape(-1, 3).detach()
        packed, meta, strides = self._tensors(flat.dtype, flat.device)
        values = self._values(flat.dtype, flat.device, packed)
        out = native_distance(flat, values, meta, strides) if backend in ("auto", "native") else None
        if out is None:
            if (
                backend == "auto"
                and flat.shape[0] >= self.compile_threshold
                and _compiled_kernel() is not None
            ):
                return self.query(points, backend="compiled")[0]
            with torch.no_grad():
                out = _trilinear_distance(flat, values, meta, strides)
        return out.reshape(points.shape[:-1])

    def _values(self, dtype, device, packed) -> torch.Tensor:
        k = ("values", dtype, device)
        if k not in self._cache:
            self._cache[k] = packed[:, 0].contiguous()
        return self._cache[k]

    def to(self, device: str | torch.device) -> "SDFGrid":
        """Warm the tensors for `device` (queries move them lazily anyway); returns self."""
        self._tensors(torch.float32, torch.device(device))
        return self

    def __repr__(self) -> str:
        return (
            f"SDFGrid(shape={self.shape}, pitch={self.pitch * 1000:.2f} mm, "
            f"origin={np.round(self.origin, 4).tolist()})"
        )

    # -- persistence --------------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Write atomically to `path` (.npz)."""
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(
                    fh,
                    values=self.values,
                    gradient=self.gradient,
                    origin=self.origin,
                    pitch=np.float64(self.pitch),
                    key=np.array(self.key),
                    settings=np.array(json.dumps(self.settings.to_dict())),
                    build_info=np.array(json.dumps(self.build_info, default=str)),
                    version=np.int64(SDF_VERSION),
                )

    @classmethod
    def load(cls, path: str | os.PathLike, expect_key: str | None = None) -> "SDFGrid":
        """Read a grid written by `save`; raises ValueError when it is corrupt or stale."""
        try:
            with np.load(path, allow_pickle=False) as z:
                if int(z["version"]) != SDF_VERSION:
                    raise ValueError(f"version {int(z['version'])} != {SDF_VERSION}")
                key = str(z["key"])
                if expect_key is not None and key != expect_key:
                    raise ValueError("key mismatch")
                values, gradient = z["values"], z["gradient"]
                if not (np.isfinite(values).all() and np.isfinite(gradient).all()):
                    raise ValueError("non-finite values")
                settings = SDFSettings(**json.loads(str(z["settings"])))
                grid = cls(
                    values,
                    gradient,
                    z["origin"],
                    float(z["pitch"]),
                    key=key,
                    settings=settings,
                    build_info=json.loads(str(z["build_info"])),
                )
        except ValueError as exc:
            raise ValueError(f"corrupt or stale SDF cache file {path}: {exc}") from exc
        except Exception as exc:  # zip/pickle/key errors of a truncated or foreign file
            raise ValueError(f"corrupt SDF cache file {path}: {type(exc).__name__}: {exc}") from exc
        grid.build_info["cache"] = "hit"
        return grid


# --------------------------------------------------------------------------------------------
# Exact point-triangle distances (batched)


def closest_point_on_triangles(
    p: torch.Tensor, a: torch.Tensor, b: torch.Tensor, c: torch.Tensor
) -> torch.Tensor:
    """Closest point to p on triangle (a, b, c), row-wise; all (N, 3) -> (N, 3).

    Ericson, Real-Time Collision Detection 5.1.5 (Voronoi regions), vectorised with torch.where;
    regions are applied from lowest to highest priority so the result matches the branchy code.
    """
    ab, ac = b - a, c - a
    ap, bp, cp = p - a, p - b, p - c
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    tiny = torch.finfo(p.dtype).tiny
    denom = va + vb + vc
    denom = torch.where(denom.abs() > tiny, denom, torch.full_like(denom, tiny))
    v, w = vb / denom, vc / denom
    res = a + ab * v[:, None] + ac * w[:, None]  # face interior

    def _safe_div(n, d):
        return n / torch.where(d.abs() > tiny, d, torch.full_like(d, tiny))

    e43, e56 = d4 - d3, d5 - d6
    m = (va <= 0) & (e43 >= 0) & (e56 >= 0)  # edge BC
    t = _safe_div(e43, e43 + e56).clamp(0, 1)
    res = torch.where(m[:, None], b + (c - b) * t[:, None], res)
    m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)  # edge AC
    t = _safe_div(d2, d2 - d6).clamp(0, 1)
    res = torch.where(m[:, None], a + ac * t[:, None], res)
    m = (d6 >= 0) & (d5 <= d6)  # vertex C
    res = torch.where(m[:, None], c, res)
    m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)  # edge AB
    t = _safe_div(d1, d1 - d3).clamp(0, 1)
    res = torch.where(m[:, None], a + ab * t[:, None], res)
    m = (d3 >= 0) & (d4 <= d3)  # vertex B
    res = torch.where(m[:, None], b, res)
    m = (d1 <= 0) & (d2 <= 0)  # vertex A
    res = torch.where(m[:, None], a, res)
    return res


def _grid_for(mesh_bounds: np.ndarray, s: SDFSettings) -> tuple[np.ndarray, float, tuple[int, int, int]]:
    """Origin, pitch and shape of the padded grid around `mesh_bounds` (2, 3)."""
    lo = mesh_bounds[0] - s.margin
    hi = mesh_bounds[1] + s.margin
    ext = hi - lo
    pitch = float(ext.max() / (s.resolution - 1)) if s.resolution else float(s.pitch)
    while True:
        shape = tuple(int(np.ceil(e / pitch - 1e-9)) + 1 for e in ext)
        if int(np.prod(shape)) <= s.max_nodes:
            break
        pitch *= 1.05
    # Centre the (slightly larger) node box on the padded box.
    span = pitch * (np.array(shape) - 1)
    origin = lo - (span - ext) / 2
    return origin, pitch, shape  # type: ignore[return-value]


def mesh_hash(vertices: np.ndarray, faces: np.ndarray) -> str:
    """sha256 of the mesh content (float64 vertices + int64 faces bytes)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def sdf_cache_key(vertices: np.ndarray, faces: np.ndarray, settings: SDFSettings) -> str:
    h = hashlib.sha256()
    h.update(mesh_hash(vertices, faces).encode())
    h.update(json.dumps({"v": SDF_VERSION, **settings.to_dict()}, sort_keys=True).encode())
    return h.hexdigest()[:32]


def _band_distances(
    verts: np.ndarray,
    faces: np.ndarray,
    origin: np.ndarray,
    pitch: float,
    shape: tuple[int, int, int],
    band: float,
    max_pairs: int = 1_000_000,
):
    """Exact unsigned squared distance and closest surface point for the nodes near the surface.

    Every node within `band * pitch` of a triangle lies in that triangle's padded bounding box.
    Triangles are grouped by bbox size so each group's (triangle, node) pairs are a dense
    broadcast (no gathers); cheap plane-slab and bounding-sphere tests drop most pairs before
    the exact closest-point test; a scatter-min reduces over triangles. Chunks of `max_pairs`
    bound memory. Returns best_d2 (N,) float64 (inf where no candidate), closest (N, 3) float64
    (metres) and closest_tri (N,) int64 (-1 where no candidate).
    """
    n = np.array(shape)
    N = int(np.prod(n))
    r = band * pitch
    # float32 relative to the grid origin: ~3e-8 m resolution over a 0.5 m grid, 2x faster.
    tri = verts[faces] - origin  # (T, 3, 3)
    lo = np.clip(np.floor((tri.min(1) - r) / pitch), 0, n - 1).astype(np.int64)
    hi = np.clip(np.ceil((tri.max(1) + r) / pitch), 0, n - 1).astype(np.int64)
    size = hi - lo + 1  # (T, 3) nodes per axis
    cen = tri.mean(1)
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    rad = np.linalg.norm(tri - cen[:, None], axis=-1).max(1)

    f32 = torch.float32
    best = torch.full((N,), float("inf"), dtype=f32)
    closest = torch.zeros((N, 3), dtype=f32)
    closest_tri = torch.full((N,), -1, dtype=torch.long)
    strides = torch.tensor([shape[1] * shape[2], shape[2], 1], dtype=torch.long)
    tri_t, lo_t = torch.from_numpy(tri).to(f32), torch.from_numpy(lo)
    cen_t, nrm_t = torch.from_numpy(cen).to(f32), torch.from_numpy(nrm).to(f32)
    rad_t = torch.from_numpy(rad).to(f32)
    keys, inv = np.unique(size, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    order = np.argsort(inv, kind="stable")
    edges = np.searchsorted(inv[order], np.arange(len(keys) + 1))
    for g, sz in enumerate(keys):
        ids = torch.from_numpy(order[edges[g] : edges[g + 1]])
        off = torch.from_numpy(
            np.stack(np.meshgrid(*[np.arange(k) for k in sz], indexing="ij"), -1).reshape(-1, 3)
        )
        off_m = off.to(f32) * pitch
        step = max(1, max_pairs // len(off))
        for s0 in range(0, len(ids), step):
            tid = ids[s0 : s0 + step]
            rel = (pitch * lo_t[tid].to(f32) - cen_t[tid])[:, None, :] + off_m
            keep = (rel * nrm_t[tid][:, None, :]).sum(-1).abs() <= r
            keep &= (rel * rel).sum(-1) <= ((rad_t[tid] + r) ** 2)[:, None]
            ti, ki = keep.nonzero(as_tuple=True)
            if len(ti) == 0:
                continue
            tt = tid[ti]
            ijk = lo_t[tt] + off[ki]
            p = pitch * ijk.to(f32)
            t3 = tri_t[tt]
            q = closest_point_on_triangles(p, t3[:, 0], t3[:, 1], t3[:, 2])
            d2 = ((p - q) ** 2).sum(-1)
            flat = (ijk * strides).sum(-1)
            best.scatter_reduce_(0, flat, d2, reduce="amin")
            # The chunk that sets the final minimum writes its closest point (later, larger d2 don't).
            win = d2 <= best[flat]
            closest[flat[win]] = q[win]
            closest_tri[flat[win]] = tt[win]
    return (best.numpy().astype(np.float64), closest.numpy().astype(np.float64) + origin, closest_tri.numpy())


def build_sdf(vertices: np.ndarray, faces: np.ndarray, settings: SDFSettings | None = None) -> SDFGrid:
    """Build the signed-distance grid of a watertight mesh (metres). See the module docstring.

    vertices (V, 3) float, faces (F, 3) int. Deterministic: two builds of the same mesh and settings are bitwise equal.
    """
    s = settings or SDFSettings()
    t_start = time.perf_counter()
    verts = np.ascontiguousarray(vertices, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    origin, pitch, shape = _grid_for(np.stack([verts.min(0), verts.max(0)]), s)
    best, closest, closest_tri = _band_distances(verts, faces, origin, pitch, shape, s.band)
    t_band = time.perf_counter()

    band = best <= (s.band * pitch) ** 2
    if not band.any():
        raise ValueError("SDF build: no grid node near the surface (empty or degenerate mesh)")
    axes = [origin[i] + pitch * np.arange(shape[i]) for i in range(3)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    band3 = band.reshape(shape)
    # Far nodes: closest surface point of the nearest band node (and the bbox candidates' best).
    idx = ndimage.distance_transform_edt(~band3, return_distances=False, return_indices=True)
    near = np.ravel_multi_index(tuple(i.reshape(-1) for i in idx), shape)
    dist = np.sqrt(best)
    far = np.flatnonzero(~band)
    # Exact distance to the nearest band node's closest *triangle*: exact wherever the true
    # closest point is on that triangle, and never worse than its closest point.
    tri = torch.from_numpy((verts[faces] - origin).astype(np.float32))
    for c0 in range(0, len(far), 1_000_000):
        sel = far[c0 : c0 + 1_000_000]
        t3 = tri[torch.from_numpy(closest_tri[near[sel]])]
        p = torch.from_numpy((nodes[sel] - origin).astype(np.float32))
        q = closest_point_on_triangles(p, t3[:, 0], t3[:, 1], t3[:, 2])
        dist[sel] = np.minimum(dist[sel], (p - q).norm(dim=-1).numpy())
    t_far = time.perf_counter()

    # Sign: the winding number at every node (inside where w > 0.5; fingan.winding). Exact and
    # deterministic for closed meshes, robust for slightly open scans (ray parity was neither).
    inside = inside_mesh(verts, faces, nodes)
    values = np.where(inside, -dist, dist).reshape(shape)
    t_sign = time.perf_counter()

    grad = np.stack(np.gradient(values, pitch), axis=-1)
    if s.smooth_gradient > 0:
        grad = np.stack(
            [ndimage.gaussian_filter(grad[..., i], s.smooth_gradient, mode="nearest") for i in range(3)],
            axis=-1,
        )
    t1 = time.perf_counter()
    info = {
        "nodes": int(np.prod(shape)),
        "band_nodes": int(band.sum()),
        "sign": "winding_number",
        "time_band_s": t_band - t_start,
        "time_far_s": t_far - t_band,
        "time_sign_s": t_sign - t_far,
        "time_total_s": t1 - t_start,
        "cache": "built",
    }
    return SDFGrid(
        values, grad, origin, pitch, key=sdf_cache_key(verts, faces, s), settings=s, build_info=info
    )


def get_sdf(
    vertices: np.ndarray,
    faces: np.ndarray,
    settings: SDFSettings | None = None,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
    label: str = "",
) -> SDFGrid:
    """The mesh's SDF grid from the disk cache, building (and caching) it when missing or corrupt.

    Cache file: `<cache_dir or fingan.paths.cache_dir()/sdf>/<key>.npz`, key = hash of the mesh
    content and the settings. A corrupt file is reported, rebuilt and overwritten.
    """
    s = settings or SDFSettings()
    key = sdf_cache_key(vertices, faces, s)
    path = None
    if use_cache:
        root = Path(cache_dir) if cache_dir else default_cache_dir() / "sdf"
        path = root / f"{key}.npz"
        remove_stale_temporaries(root, min_age_s=3600)  # once per process; the cache is shared
        if path.exists():
            try:
                return SDFGrid.load(path, expect_key=key)
            except ValueError as exc:
                warnings.warn(f"{exc} ({label or 'mesh'}); rebuilding it")
    grid = build_sdf(vertices, faces, s)
    if path is not None:
        try:
            grid.save(path)
        except OSError as exc:  # a read-only cache must not stop the run: the grid stays in memory
            cache_write_failed("SDF", path, exc)
    return grid


def sign_check(
    grid: SDFGrid, vertices: np.ndarray, faces: np.ndarray, within: float = 0.003, on_surface: float = 1e-6
) -> dict[str, int]:
    """Check the grid's signs against the exact winding number near the surface.

    Nodes with `on_surface` <= |distance| < `within` (metres) are compared with
    `winding_number_exact > 0.5`; nodes closer than `on_surface` lie on the surface itself, where
    the sign is a convention and changes the value by under a micrometre.
    Returns `near_nodes`, `sign_flips` (grid sign disagrees with the exact winding number) and
    `sign_uncertain` (exact winding number within 0.25 of the threshold: open parts of a scan,
    where inside/outside is ill-defined). A closed mesh has 0 of both.
    """
    values = grid.values.reshape(-1)
    near = np.flatnonzero((np.abs(values) < within) & (np.abs(values) >= on_surface))
    w = winding_number_exact(vertices, faces, grid.nodes().reshape(-1, 3)[near])
    flips = (values[near] < 0) != (w > INSIDE_THRESHOLD)
    return {
        "near_nodes": int(len(near)),
        "sign_flips": int(flips.sum()),
        "sign_uncertain": int((np.abs(w - INSIDE_THRESHOLD) < 0.25).sum()),
    }
