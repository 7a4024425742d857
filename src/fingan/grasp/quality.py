"""Wrench-space grasp quality: Ferrari–Canny L1 epsilon and hull volume, as GraspIt computes them.

The grasp wrench space (GWS, L1 norm, GraspIt ``L1GWS`` / ``QualEpsilon`` / ``QualVolume``):

* every contact i has a point ``p_i`` (m, object frame) and the object's OUTWARD unit surface
  normal ``n_i`` there; the finger pushes along the inward normal ``n_in = -n_i``;
* its friction cone is linearised by ``E`` (default 8) edges with a UNIT normal component,
  ``f_ik = n_in + mu (cos(theta_k) t1 + sin(theta_k) t2)``, ``theta_k = 2 pi k / E``;
* each edge gives the wrench ``w_ik = (f_ik, (p_i - center) x f_ik / torque_radius)`` (6,);
* the GWS is the convex hull of all ``w_ik``.  Because every edge carries unit normal force,
  a convex combination of them is a wrench produced by contact forces whose normal
  components SUM to 1 (the L1 bound on the grasp's total normal force);
* ``epsilon`` = distance from the origin to the nearest facet of that hull = the radius of the
  largest wrench ball the grasp can resist in every direction with unit total normal force;
  0 when the origin is not strictly inside (not force-closure) or the hull is degenerate;
* ``volume`` = the 6-D volume of the hull (GraspIt reports it whether or not the grasp is
  force-closure; 0 only for a degenerate hull).

Units: forces are in units of the total normal force (dimensionless), torques are divided by
``torque_radius`` (m; GraspIt uses the object's max radius) so they are forces too; epsilon is
therefore dimensionless and the volume is in (dimensionless)^6.  ``friction`` is the Coulomb
coefficient mu (GraspIt: rubber on plastic 1.0, dex-net 0.5): always report it with epsilon.

The hull is computed with qhull (``scipy.spatial.ConvexHull``) with the ``Q0`` option (no
facet merging; a precision error falls back to ``QJ``, joggling the input by ~1e-11, which moves
epsilon by ~1e-10).  A wrench set of affine rank < 6, or any qhull failure, gives (0, 0), never
an exception.

Epsilon alone does not need the whole hull (a 6-D hull of ~45 wrenches has ~2000 facets, and
only the nearest one matters).  :func:`nearest_facet_epsilon` grows the hull of a subset S of the
wrenches: conv(S) lies inside conv(W), so its nearest facet is no farther than W's
(``eps_S <= eps_W``); and if no wrench of W lies beyond that facet's plane, the plane supports
conv(W) too, so ``eps_W <= eps_S``: the two are equal.  Otherwise the wrenches farthest beyond
the nearest few facets join S and the hull is extended.  When the origin is outside conv(S), the
same test on the most violated facet either certifies it outside conv(W) (epsilon 0) or adds
wrenches.  It ends with qhull's own facet distance, typically after 3-5 rounds on half the
wrenches, 3-4x faster than the full hull.

The legacy metric of the released Multi-FinGAN evaluation (NOT this epsilon) lives in
:mod:`fingan.grasp.legacy`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from joblib.externals.loky import ProcessPoolExecutor
from scipy.spatial import ConvexHull, QhullError

try:  # scipy's private incremental qhull (see _GrowingHull); absent or changed in some scipy versions
    from scipy.spatial._qhull import _Qhull
except ImportError:  # pragma: no cover - the public ConvexHull then does the work
    _Qhull = None

from ..runtime import exit_with_parent

__all__ = [
    "DEFAULT_CONE_EDGES",
    "DEFAULT_FRICTION",
    "EPSILON_TOL",
    "contact_wrenches",
    "epsilon_quality",
    "epsilon_quality_batch",
    "friction_cone_tangents",
    "hull_quality",
    "nearest_facet_epsilon",
    "volume_quality",
    "wrench_space_quality",
]

DEFAULT_FRICTION = 0.5
DEFAULT_CONE_EDGES = 8
#: epsilon at or below this counts as "origin on the hull boundary" -> not force-closure (0).
#: Wrenches have norm ~1, so this sits well above qhull's joggle (~1e-11) and rounding.
EPSILON_TOL = 1e-9
#: affine extent ratio (smallest / largest singular value of the centred wrenches) below
#: which the wrench set is treated as lying in a hyperplane (degenerate hull).
RANK_TOL = 1e-10
#: qhull options: "Q0" (no pre-merging, simplicial facets) is ~1.7x faster than joggling and
#: agrees with it to 1e-11 on planner grasps; a precision error falls back to "QJ" (joggle),
#: which always succeeds on full-rank input.
_QHULL_OPTIONS = "Q0"
_QHULL_FALLBACK = "QJ"
# Measured on this project's 2-core CPU: one 6-D qhull call costs about 2.5 us * K^2 for K
# wrenches; used only to decide whether process parallelism pays.
_QHULL_US_PER_K2 = 2.5
# Worker processes pay from this much estimated serial hull work once a worker is running
# (submitting to a warm one costs ~10 ms), and from the larger figure while none is, since
# starting one costs ~2 s (a fresh interpreter importing numpy, scipy and torch).
_PARALLEL_MIN_SERIAL_S = 0.1
_PARALLEL_COLD_MIN_SERIAL_S = 2.0
_POOL: dict = {"warmup": None}
#: measured cost of `nearest_facet_epsilon` relative to the full hull on planner grasps
_FACET_SEARCH_SHARE = 0.3
#: a wrench counts as beyond a facet's plane only by more than this (wrench norms are ~1)
_BEYOND_TOL = 1e-12


# ----------------------------------------------------------------------------- helpers
def _as_numpy(x: Any, name: str) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    a = np.asarray(x, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf; drop or fix those contacts before scoring")
    return a


def _unit(v: np.ndarray, name: str) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise ValueError(
            f"{name} has a zero-length vector; normals must be non-zero (they are normalised here)"
        )
    return v / n


def friction_cone_tangents(inward_normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tangent frame (t1, t2) of each contact, GraspIt's virtual-contact rule.

    inward_normals (..., 3) unit -> t1, t2 (..., 3) with (t1, t2, n_in) right-handed orthonormal.
    ``t1 = normalise(y_hat x n_in)`` (GraspIt ``VirtualContact::computeWrenches``); when n_in is
    within ~8 degrees of y the reference axis switches to x so t1 stays well conditioned.
    The linearised cone's orientation about the normal follows from this choice, so epsilon is
    exactly invariant only to rotations that keep the reference axis (pass ``tangents`` to
    :func:`contact_wrenches` for a frame of your own).
    """
    n = inward_normals
    ref = np.zeros_like(n)
    near_y = np.abs(n[..., 1]) > 0.99
    ref[..., 1] = np.where(near_y, 0.0, 1.0)
    ref[..., 0] = np.where(near_y, 1.0, 0.0)
    t1 = np.cross(ref, n)
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    t2 = np.cross(n, t1)
    return t1, t2


def contact_wrenches(
    points: Any,
    normals: Any,
    *,
    friction: float | Any = DEFAULT_FRICTION,
    torque_radius: float | Any,
    center: Any = (0.0, 0.0, 0.0),
    cone_edges: int = DEFAULT_CONE_EDGES,
    tangents: Any | None = None,
) -> np.ndarray:
    """Primitive contact wrenches of the linearised friction cones, batched.

    points (..., C, 3) m and OUTWARD normals (..., C, 3) (normalised here); friction mu scalar
    or (...,); torque_radius m, scalar or (...,); center (3,) or (..., 3) m; tangents optional
    (..., C, 3) first tangent t1 per contact (projected onto the tangent plane here).
    Returns float64 (..., C, cone_edges, 6) = (force, torque / torque_radius); every edge has
    unit normal force along the inward normal.
    """
    p = _as_numpy(points, "points")
    n = _as_numpy(normals, "normals")
    if p.shape != n.shape or p.ndim < 2 or p.shape[-1] != 3:
        raise ValueError(f"points and normals must both be (..., C, 3); got {p.shape} and {n.shape}")
    if int(cone_edges) != cone_edges or cone_edges < 3:
        raise ValueError(f"cone_edges must be an integer >= 3 (GraspIt uses 8); got {cone_edges}")
    batch = p.shape[:-2]
    mu = _as_numpy(friction, "friction")
    rho = _as_numpy(torque_radius, "torque_radius")
    c = _as_numpy(center, "center")
    if np.any(mu < 0):
        raise ValueError(f"friction must be >= 0; got {mu}")
    if np.any(rho <= 0):
        raise ValueError(f"torque_radius must be > 0 m (use the object's max radius); got {rho}")
    try:
        mu = np.broadcast_to(mu, batch)[..., None, None, None]
        rho = np.broadcast_to(rho, batch)[..., None, None, None]
        c = np.broadcast_to(c, batch + (3,))[..., None, :]
    except ValueError as e:
        raise ValueError(
            f"friction/torque_radius must be scalars or shaped like the batch {batch}, center (3,) or {batch + (3,)}"
        ) from e
    n_in = -_unit(n, "normals")
    if tangents is None:
        t1, t2 = friction_cone_tangents(n_in)
    else:
        t = _as_numpy(tangents, "tangents")
        t = t - (t * n_in).sum(-1, keepdims=True) * n_in
        t1 = _unit(t, "tangents (after projection onto the tangent plane)")
        t2 = np.cross(n_in, t1)
    theta = 2.0 * math.pi * np.arange(int(cone_edges)) / int(cone_edges)
    cos, sin = np.cos(theta)[:, None], np.sin(theta)[:, None]
    f = n_in[..., None, :] + mu * (cos * t1[..., None, :] + sin * t2[..., None, :])  # (..., C, E, 3)
    r = (p - c)[..., None, :]
    tau = np.cross(np.broadcast_to(r, f.shape), f) / rho
    return np.concatenate([f, tau], axis=-1)


def _affine_full_rank(w: np.ndarray) -> bool:
    s = np.linalg.svd(w - w.mean(0), compute_uv=False)
    return s.shape[0] == 6 and s[-1] > RANK_TOL * s[0]


def hull_quality(wrenches: Any, *, check_rank: bool = True) -> tuple[float, float]:
    """(epsilon, volume) of the convex hull of a wrench set, one qhull call.

    wrenches (K, 6) (any float array).  epsilon = min over facets of the origin's distance,
    0 unless the origin is strictly inside (distance > EPSILON_TOL); volume = hull volume.
    Degenerate sets (K < 7, affine rank < 6) or qhull errors give (0.0, 0.0).
    """
    w = np.asarray(wrenches, dtype=np.float64).reshape(-1, 6)
    if w.shape[0] < 7:
        return 0.0, 0.0
    if check_rank and not _affine_full_rank(w):
        return 0.0, 0.0
    try:
        hull = ConvexHull(w, qhull_options=_QHULL_OPTIONS)
    except (QhullError, ValueError):
        try:
            hull = ConvexHull(w, qhull_options=_QHULL_FALLBACK)
        except (QhullError, ValueError):
            return 0.0, 0.0
    # facet equations are [unit normal, offset] with normal . x + offset <= 0 inside the hull,
    # so the origin's distance to facet j is -offset_j (GraspIt: hyperPlanes[i][6]).
    eps = float(-hull.equations[:, -1].max())
    return (eps if eps > EPSILON_TOL else 0.0), float(hull.volume)


class _GrowingHull:
    """An incremental qhull ("Q0") that yields only facet equations.  scipy's public
    `ConvexHull(incremental=True)` also recomputes the volume, area and vertex arrays after every
    `add_points` (~20% of the facet search); its underlying `_Qhull` object does not, and is used
    where this scipy has it, the public class otherwise."""

    def __init__(self, points: np.ndarray):
        pts = np.ascontiguousarray(points, dtype=np.float64)
        if _Qhull is not None:
            try:
                self._raw = _Qhull(
                    b"i", pts, _QHULL_OPTIONS.encode(), required_options=b"Qt", incremental=True
                )
                self._hull = None
                return
            except TypeError:  # another scipy's signature
                pass
        self._raw, self._hull = None, ConvexHull(pts, qhull_options=_QHULL_OPTIONS, incremental=True)

    def equations(self) -> np.ndarray:
        """(F, 7) facet planes: unit outward normal (6) and offset, normal . x + offset <= 0 inside."""
        return self._hull.equations if self._raw is None else self._raw.get_simplex_facet_array()[2]

    def add(self, points: np.ndarray) -> None:
        pts = np.ascontiguousarray(points, dtype=np.float64)
        (self._hull.add_points if self._raw is None else self._raw.add_points)(pts)

    def close(self) -> None:
        (self._hull if self._raw is None else self._raw).close()


def nearest_facet_epsilon(
    wrenches: Any, cone_edges: int = DEFAULT_CONE_EDGES, *, per_round: int = 4
) -> float:
    """Epsilon of conv(wrenches) without building the whole hull (exact; module docstring).

    wrenches (K, 6) float, contact-major (K = C * cone_edges: the edges of one cone are
    consecutive), as :func:`contact_wrenches` gives them reshaped.  Starts from two opposite edges
    of every cone (every other edge for 3 contacts); each round adds, for the ``per_round``
    nearest facets of the current hull, the wrench farthest beyond the facet's plane.  Equals ``hull_quality(wrenches)[0]`` up to
    rounding; a degenerate set or any qhull failure gives what :func:`hull_quality` gives.
    """
    w = np.asarray(wrenches, dtype=np.float64).reshape(-1, 6)
    K = w.shape[0]
    if K < 7:
        return 0.0
    E = int(cone_edges)
    k = np.arange(K) % E
    # two opposite edges per cone; with only 3 contacts (6 wrenches, too few for a 6-D
    # simplex) every other edge
    in_s = ((k == 0) | (k == E // 2)) if K // E >= 4 else (k % 2 == 0)
    if in_s.sum() < 7:
        return hull_quality(w, check_rank=False)[0]
    try:
        hull = _GrowingHull(w[in_s])
    except (QhullError, ValueError):  # the starting subset is flat: use every wrench
        return hull_quality(w, check_rank=False)[0]
    try:
        for _ in range(K):
            eq = hull.equations()  # unit normal . x + offset <= 0 inside; origin distance = -offset
            dist = -eq[:, -1]
            r = min(per_round, len(dist))
            near = np.argpartition(dist, r - 1)[:r] if len(dist) > r else np.arange(len(dist))
            near = near[np.argsort(dist[near])]
            support = w @ eq[near, :6].T  # (K, r): how far each wrench reaches along each normal
            far = support.argmax(0)
            beyond = support[far, np.arange(r)] > dist[near] + _BEYOND_TOL
            new = np.unique(far[beyond])
            new = new[~in_s[new]]
            if not beyond[0] or new.size == 0:  # the nearest facet's plane supports conv(W)
                e = float(dist[near[0]])
                return e if e > EPSILON_TOL else 0.0
            in_s[new] = True
            hull.add(w[new])
    except (QhullError, ValueError):  # a precision failure while growing: the whole hull decides
        return hull_quality(w, check_rank=False)[0]
    finally:
        hull.close()
    return hull_quality(w, check_rank=False)[0]


def _one_grasp_wrenches(points, normals, *, friction, torque_radius, center, cone_edges, tangents):
    """Wrenches (C*E, 6) of one grasp's contacts, or None when it has fewer than 3 contacts
    (two point contacts cannot resist torque about the line joining them)."""
    p = _as_numpy(points, "points")
    if p.ndim != 2 or p.shape[-1] != 3:
        raise ValueError(
            f"points must be (C, 3) for one grasp (use epsilon_quality_batch for many); got {p.shape}"
        )
    if p.shape[0] < 3:
        _as_numpy(normals, "normals")
        return None
    w = contact_wrenches(
        p,
        normals,
        friction=friction,
        torque_radius=torque_radius,
        center=center,
        cone_edges=cone_edges,
        tangents=tangents,
    )
    return w.reshape(-1, 6)


def wrench_space_quality(
    points: Any,
    normals: Any,
    *,
    friction: float = DEFAULT_FRICTION,
    torque_radius: float,
    center: Any = (0.0, 0.0, 0.0),
    cone_edges: int = DEFAULT_CONE_EDGES,
    tangents: Any | None = None,
) -> tuple[float, float]:
    """(epsilon, volume) of one grasp from one hull computation.

    points, normals: (C, 3) numpy or torch, metres and OUTWARD object normals.  See the module
    docstring for the definitions and units.  C < 3 gives (0, 0) without building a hull: two
    point contacts cannot resist torque about the line joining them.
    """
    w = _one_grasp_wrenches(
        points,
        normals,
        friction=friction,
        torque_radius=torque_radius,
        center=center,
        cone_edges=cone_edges,
        tangents=tangents,
    )
    return (0.0, 0.0) if w is None else hull_quality(w)


def epsilon_quality(
    points: Any,
    normals: Any,
    *,
    friction: float = DEFAULT_FRICTION,
    torque_radius: float,
    center: Any = (0.0, 0.0, 0.0),
    cone_edges: int = DEFAULT_CONE_EDGES,
    tangents: Any | None = None,
) -> float:
    """Ferrari–Canny L1 epsilon (GraspIt ``QualEpsilon``) of one grasp, dimensionless.

    points (C, 3) contact positions (m), normals (C, 3) the object's OUTWARD surface normals
    there (numpy or torch); friction mu; torque_radius (m, GraspIt: object max radius); center
    (3,) torque reference (m, object centre of mass); cone_edges per friction cone (GraspIt 8).
    Returns the distance from the origin to the nearest facet of the hull of the contact
    wrenches (unit total normal force), 0.0 when not force-closure or degenerate.
    """
    w = _one_grasp_wrenches(
        points,
        normals,
        friction=friction,
        torque_radius=torque_radius,
        center=center,
        cone_edges=cone_edges,
        tangents=tangents,
    )
    # a cheap separation certificate saves the hull for most non-force-closure grasps
    if w is None or _separated(w[None], np.ones((1, len(w)), bool))[0]:
        return 0.0
    if not _affine_full_rank(w):
        return 0.0
    return nearest_facet_epsilon(w, cone_edges)


def volume_quality(
    points: Any,
    normals: Any,
    *,
    friction: float = DEFAULT_FRICTION,
    torque_radius: float,
    center: Any = (0.0, 0.0, 0.0),
    cone_edges: int = DEFAULT_CONE_EDGES,
    tangents: Any | None = None,
) -> float:
    """6-D volume of the grasp wrench space hull (GraspIt ``QualVolume``); 0.0 when degenerate.

    Same arguments as :func:`epsilon_quality`.  Like GraspIt, the volume is reported whether or
    not the grasp is force-closure.
    """
    return wrench_space_quality(
        points,
        normals,
        friction=friction,
        torque_radius=torque_radius,
        center=center,
        cone_edges=cone_edges,
        tangents=tangents,
    )[1]


# ----------------------------------------------------------------------------- batch
def _separated(w: np.ndarray, valid: np.ndarray, iters: int = 64) -> np.ndarray:
    """Certify "origin outside conv(wrenches)" for a padded batch (no false positives).

    w (B, K, 6), valid (B, K) bool -> (B,) bool.  Runs Gilbert's min-norm-point iteration
    (Frank–Wolfe with exact line search) for all grasps at once from the centroid; a grasp is
    certified as soon as its iterate x satisfies min_k x . w_k > 0, i.e. the hyperplane
    orthogonal to x strictly separates the origin from every wrench.  Grasps whose origin is
    inside are never certified; some outside ones may stay uncertified (qhull then decides).
    """
    cnt = valid.sum(1, keepdims=True).clip(min=1)
    x = (w * valid[..., None]).sum(1) / cnt
    big = np.where(valid, 0.0, np.inf)
    sep = np.zeros(w.shape[0], bool)
    for _ in range(iters):
        d = np.einsum("bkd,bd->bk", w, x) + big
        k = d.argmin(1)
        sep |= d[np.arange(len(k)), k] > EPSILON_TOL
        s = w[np.arange(len(k)), k]
        step = x - s
        den = (step * step).sum(1)
        lam = np.clip((x * step).sum(1) / np.where(den > 0, den, 1.0), 0.0, 1.0)
        x = x - lam[:, None] * step
    return sep


def _dedupe(p: np.ndarray, n: np.ndarray, valid: np.ndarray, tol: float) -> np.ndarray:
    """Drop later copies of contacts within ``tol`` in position (m) and unit normal: identical
    wrenches do not change the hull but cost qhull time.  (B, C, 3) x2, (B, C) -> new valid."""
    nu = n / np.linalg.norm(n, axis=-1, keepdims=True).clip(min=1e-300)
    close = (np.linalg.norm(p[:, :, None] - p[:, None], axis=-1) <= tol) & (
        np.linalg.norm(nu[:, :, None] - nu[:, None], axis=-1) <= tol
    )
    close &= valid[:, :, None] & valid[:, None, :]
    earlier = np.tril(close, k=-1).any(2)  # contact j duplicates some i < j
    return valid & ~earlier


def _pad(points: Any, normals: Any, mask: Any | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    is_list = isinstance(points, Sequence) and not isinstance(points, (np.ndarray, torch.Tensor))
    if is_list:
        if mask is not None:
            raise ValueError("mask is only for padded (B, C, 3) input; a list of (C_i, 3) arrays needs none")
        if len(points) != len(normals):
            raise ValueError(f"got {len(points)} point sets but {len(normals)} normal sets")
        ps = [_as_numpy(x, "points").reshape(-1, 3) for x in points]
        ns = [_as_numpy(x, "normals").reshape(-1, 3) for x in normals]
        for i, (a, b) in enumerate(zip(ps, ns)):
            if a.shape != b.shape:
                raise ValueError(f"grasp {i}: points {a.shape} and normals {b.shape} differ")
        B, C = len(ps), max([len(a) for a in ps], default=0)
        P = np.zeros((B, C, 3))
        N = np.zeros((B, C, 3))
        N[..., 2] = 1.0  # padding gets a harmless unit normal; it is masked out
        valid = np.zeros((B, C), bool)
        for i, (a, b) in enumerate(zip(ps, ns)):
            P[i, : len(a)], N[i, : len(a)], valid[i, : len(a)] = a, b, True
        return P, N, valid
    P = _as_numpy(points, "points")
    N = _as_numpy(normals, "normals")
    if P.ndim != 3 or P.shape != N.shape or P.shape[-1] != 3:
        raise ValueError(f"padded input must be points and normals (B, C, 3); got {P.shape} and {N.shape}")
    valid = (
        np.ones(P.shape[:2], bool)
        if mask is None
        else np.asarray(mask.detach().cpu().numpy() if isinstance(mask, torch.Tensor) else mask, bool)
    )
    if valid.shape != P.shape[:2]:
        raise ValueError(f"mask must be (B, C) = {P.shape[:2]}; got {valid.shape}")
    N = N.copy()
    N[~valid] = (0.0, 0.0, 1.0)  # masked rows may hold zeros; keep normalisation finite
    return P, N, valid


def _hull_chunk(wrench_sets: list[np.ndarray], cone_edges: int, full_hull: bool) -> list[tuple[float, float]]:
    if full_hull:
        return [hull_quality(w, check_rank=False) for w in wrench_sets]
    return [(nearest_facet_epsilon(w, cone_edges), math.nan) for w in wrench_sets]


# hull sets are cut into this many chunks per process: the workers take chunks from the front,
# this process from the back (`_PendingHulls.result`), so the shares balance themselves
_CHUNKS_PER_JOB = 4


class _PendingHulls:
    """`_hull_chunk` over `jobs` processes: this one and jobs - 1 reusable loky workers (jobs = 1:
    all in this process, at `result()`). The sets are cut into chunks of about equal estimated
    cost (greedy, largest first) and all submitted; `result()` then computes chunks from the back
    of the queue in this process, each one it can still cancel, and waits for the workers only on
    the chunks they have started. Work this process does between submitting and `result()` (the
    other scores) thus overlaps the workers' hulls with no estimate of either; the results do not
    depend on who computed which chunk."""

    def __init__(self, sets: list[np.ndarray], cost: np.ndarray, jobs: int, cone_edges: int, full_hull: bool):
        self._sets, self._args, self.full_hull = sets, (cone_edges, full_hull), full_hull
        self._futures: list = []
        if jobs <= 1:
            return
        n_chunks = max(1, min(len(sets), _CHUNKS_PER_JOB * jobs))
        loads = np.zeros(n_chunks)
        chunks: list[list[int]] = [[] for _ in range(n_chunks)]
        for i in np.argsort(-cost, kind="stable"):
            j = int(loads.argmin())
            chunks[j].append(int(i))
            loads[j] += cost[i]
        executor = _hull_executor(jobs - 1)
        _start_worker(executor)
        self._futures = [
            (c, executor.submit(_hull_chunk, [sets[i] for i in c], cone_edges, full_hull))
            for c in chunks
            if c
        ]

    def result(self) -> list[tuple[float, float]]:
        if not self._futures:
            return _hull_chunk(self._sets, *self._args)
        res: list = [None] * len(self._sets)
        waiting = []
        for k in range(len(self._futures) - 1, -1, -1):
            c, f = self._futures[k]
            if not f.cancel():  # a worker has it, and every chunk before it
                waiting = self._futures[: k + 1]
                break
            for i, v in zip(c, _hull_chunk([self._sets[i] for i in c], *self._args)):
                res[i] = v
        for c, f in waiting:
            for i, v in zip(c, f.result()):
                res[i] = v
        return res


def _hull_executor(workers: int):
    """This module's own pool of `workers` or more loky processes, kept between calls. Not loky's
    process-wide reusable executor: joblib's `Parallel` (simulation, generation) takes that one over
    and fails on an executor it did not create."""
    ex = _POOL.get("executor")
    if ex is None or _POOL.get("workers", 0) < workers or ex._flags.broken or ex._flags.shutdown:
        if ex is not None:
            ex.shutdown(wait=False)
        ex = ProcessPoolExecutor(max_workers=workers, **_stop_with_this_process())
        _POOL.update(executor=ex, workers=workers, warmup=None)
    return ex


def _stop_with_this_process() -> dict:
    """Executor arguments that end the hull workers when this process dies (even by SIGKILL)."""
    return {"initializer": exit_with_parent, "initargs": (os.getpid(),)}


def _start_worker(executor) -> None:
    """Have the executor's worker import this module (an empty chunk) unless that was done."""
    if _POOL["warmup"] is None:
        _POOL["warmup"] = executor.submit(_hull_chunk, [], DEFAULT_CONE_EDGES, False)


def wait_for_hull_worker() -> None:
    """Block until a hull worker started in the background has booted (benchmarks call this so
    their timed runs do not share the CPU with its start-up); no-op when none was started."""
    if _POOL["warmup"] is not None:
        _POOL["warmup"].result()


def _warm_worker() -> bool:
    """True when the reusable hull worker is running; otherwise start it in the background (it
    boots on the other core while this process goes on) and return False."""
    if _POOL["warmup"] is None:
        _start_worker(_hull_executor(1))
        return False
    w = _POOL["warmup"]
    return w.done() and w.exception() is None


def _resolve_jobs(n_jobs: int | None, est_serial_s: float, n_hulls: int) -> int:
    cpus = os.cpu_count() or 1
    if n_jobs is None:  # auto: processes only when the hull work dwarfs their start-up
        if cpus < 2 or n_hulls < 2 or est_serial_s < _PARALLEL_MIN_SERIAL_S:
            return 1
        if est_serial_s < _PARALLEL_COLD_MIN_SERIAL_S and not _warm_worker():
            return 1  # this batch serially; the next ones find the worker up
        return min(cpus, n_hulls)
    if n_jobs < 0:
        return max(1, min(cpus + 1 + n_jobs, n_hulls))
    return max(1, min(int(n_jobs), n_hulls))


VOLUME_MODES = ("all", "force_closure", "none")


def epsilon_quality_start(
    points: Any,
    normals: Any,
    mask: Any | None = None,
    *,
    friction: float | Any = DEFAULT_FRICTION,
    torque_radius: float | Any,
    center: Any = (0.0, 0.0, 0.0),
    cone_edges: int = DEFAULT_CONE_EDGES,
    n_jobs: int | None = None,
    volume: str = "all",
    dedupe_tol: float = 1e-9,
) -> PendingEpsilon:
    """Epsilon and volume of many grasps, started: `.result()` returns (epsilon (B,), volume (B,))
    float64 numpy. With worker processes their hull shares run from here on, so a caller can
    score something else before asking for the result (`evaluate_grasps` does);
    `epsilon_quality_batch` asks at once.

    points, normals: a list of B (C_i, 3) arrays/tensors, or padded (B, C, 3) with ``mask``
    (B, C) bool marking real contacts (m; OUTWARD object normals).  friction and torque_radius
    (m): scalars or (B,); center (3,) or (B, 3) m.  n_jobs: None = automatic (serial unless the
    estimated hull work makes worker processes pay), 1 = serial, k = k processes, -1 = all CPUs.
    volume: which grasps get the hull volume, which needs each one's whole hull:
      "all" (as GraspIt: every grasp; 0 for fewer than 3 contacts or a degenerate hull);
      "force_closure" (every grasp not certified non-force-closure by a cheap separation test,
      so every force-closure one; NaN for the rest);
      "none" (all NaN; epsilon comes from :func:`nearest_facet_epsilon`, 3-4x faster).
    dedupe_tol: contacts closer than this in position (m) and unit normal are merged.

    Pipeline: wrenches for the whole batch in numpy; grasps with < 3 distinct contacts or an
    affinely rank-deficient wrench set score (0, 0) without qhull; the rest get qhull (qhull
    holds the GIL, so parallelism uses worker processes, this one included: chunks of about equal
    estimated cost, the workers taking them from the front and this process, once it asks for
    the result, from the back: `_PendingHulls`).  Epsilons equal :func:`wrench_space_quality`'s
    per grasp in every mode.
    """
    if volume not in VOLUME_MODES:
        raise ValueError(f"volume must be one of {VOLUME_MODES}; got {volume!r}")
    P, N, valid = _pad(points, normals, mask)
    B = P.shape[0]
    eps = np.zeros(B)
    vol = np.zeros(B) if volume == "all" else np.full(B, np.nan)
    if B == 0 or P.shape[1] == 0:
        return PendingEpsilon(eps, vol)
    valid = _dedupe(P, N, valid, dedupe_tol)
    W = contact_wrenches(
        P, N, friction=friction, torque_radius=torque_radius, center=center, cone_edges=cone_edges
    )  # (B, C, E, 6)
    E = W.shape[2]
    W = W.reshape(B, -1, 6)
    wvalid = np.repeat(valid, E, axis=1)
    todo = valid.sum(1) >= 3
    if volume != "all":
        todo &= ~_separated(W, wvalid)
    idx = np.flatnonzero(todo)
    if idx.size:
        # affine rank test for all candidates at once: padded rows are set to the grasp's
        # centroid so they vanish after centring and leave the singular values unchanged
        Wc = W[idx]
        m = wvalid[idx][..., None]
        mean = (Wc * m).sum(1, keepdims=True) / m.sum(1, keepdims=True)
        s = np.linalg.svd(np.where(m, Wc - mean, 0.0), compute_uv=False)
        idx = idx[s[:, -1] > RANK_TOL * s[:, 0]]
    if idx.size == 0:
        return PendingEpsilon(eps, vol)
    sets = [W[b][wvalid[b]] for b in idx]
    cost = np.array([len(w) ** 2 for w in sets], float)
    full_hull = volume != "none"
    est_s = cost.sum() * _QHULL_US_PER_K2 * 1e-6 * (1.0 if full_hull else _FACET_SEARCH_SHARE)
    jobs = _resolve_jobs(n_jobs, est_s, len(sets))
    return PendingEpsilon(eps, vol, idx, _PendingHulls(sets, cost, jobs, E, full_hull))


class PendingEpsilon:
    """What `epsilon_quality_start` returns: `result()` -> (epsilon (B,), volume (B,)) float64
    numpy, computing this process's hulls then (a serial run does them all there)."""

    def __init__(self, eps: np.ndarray, vol: np.ndarray, idx=None, hulls: _PendingHulls | None = None):
        self._eps, self._vol, self._idx, self._hulls = eps, vol, idx, hulls

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        if self._hulls is not None:
            e, v = np.array(self._hulls.result(), float).reshape(-1, 2).T
            self._eps[self._idx] = e
            if self._hulls.full_hull:
                self._vol[self._idx] = v
            self._hulls = None
        return self._eps, self._vol


def epsilon_quality_batch(
    points: Any, normals: Any, mask: Any | None = None, **kwargs: Any
) -> tuple[np.ndarray, np.ndarray]:
    """Epsilon and volume of many grasps now: `epsilon_quality_start(...).result()` (its arguments)."""
    return epsilon_quality_start(points, normals, mask, **kwargs).result()
