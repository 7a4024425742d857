"""Shape completion of one segmented view: `complete(view, method)` -> a watertight mesh in the world.

A completer maps a `PartialView` (the object's cloud, the depth image, the predicted mask, the camera,
the table plane) and the shared camera-aligned `VoxelGrid` to an (R, R, R) occupancy; `complete`
places the grid, calls it and extracts the surface (`occupancy_to_mesh`). Register new ones (the 3D
CNN: its input is `voxelize(view.cloud, grid)`) with `@register_completer("name")`.

Baselines:
- `none`: the partial cloud voxelised, plus every voxel the camera has not seen (behind the observed
  surface along its pixel's ray, inside the object mask, above the table) counted as occupied, i.e.
  the space the object may fill, as a collision model would treat it (bounded by the grid);
- `mirror`: Bohg et al. 2011, "Mind the gap": the cloud mirrored about a plane perpendicular to the
  table near the cloud's centroid; the plane's orientation and offset are searched to minimise the
  mirrored points that fall in space the camera saw empty (in front of the observed depth, or below
  the table), plus a small penalty on how far the points move; the solid is the convex hull of cloud
  and mirror less the space the camera saw empty.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from scipy.spatial import ConvexHull, QhullError
import trimesh
from scipy import ndimage

from ..objects import GraspObject, build_object
from ..schemas import CompletionConfig, settings
from .camera import CameraView
from .grid import VoxelGrid, occupancy_to_mesh, voxelize


@dataclass
class PartialView:
    """The input of every completer. cloud (P, 3) the object's points, camera frame, m; depth (H, W)
    the observed depth, m (0 = no return); mask (H, W) bool the predicted object pixels; camera;
    plane (4,) the table plane (n, d) in the camera frame, n . x + d > 0 above the table."""

    cloud: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    camera: CameraView
    plane: np.ndarray


@dataclass
class Completion:
    """method; mesh: watertight trimesh, world frame; occupancy (R, R, R) bool; grid; time_s (grid,
    completer and surface); info: method-specific (the mirror plane, ...)."""

    method: str
    mesh: trimesh.Trimesh
    occupancy: np.ndarray
    grid: VoxelGrid
    time_s: float
    info: dict[str, Any] = field(default_factory=dict)


Completer = Callable[[PartialView, VoxelGrid, CompletionConfig], tuple[np.ndarray, dict]]
COMPLETERS: dict[str, Completer] = {}


def register_completer(name: str) -> Callable[[Completer], Completer]:
    """Decorator: `fn(view, grid, cfg) -> (occupancy (R, R, R) bool or [0, 1], info dict)`."""

    def deco(fn: Completer) -> Completer:
        COMPLETERS[name] = fn
        return fn

    return deco


def complete(
    view: PartialView, method: str, cfg: CompletionConfig | dict | None = None, grid: VoxelGrid | None = None
) -> Completion:
    """Complete the view's object with `method` (a key of COMPLETERS); grid None: `VoxelGrid.from_cloud`."""
    c = settings(CompletionConfig, cfg)
    if method not in COMPLETERS:
        raise ValueError(f"unknown completion method {method!r}; known: {', '.join(sorted(COMPLETERS))}")
    t0 = time.perf_counter()
    grid = VoxelGrid.from_cloud(view.cloud, c) if grid is None else grid
    occ, info = COMPLETERS[method](view, grid, c)
    mesh = occupancy_to_mesh(occ, grid, view.camera, smooth=c.smooth)
    if c.surface_offset_voxels:
        mesh = offset_surface(mesh, c.surface_offset_voxels * grid.pitch)
    occ = np.asarray(occ) > 0.5
    return Completion(method, mesh, occ, grid, time.perf_counter() - t0, info)


def offset_surface(mesh: trimesh.Trimesh, distance: float) -> trimesh.Trimesh:
    """The mesh with every vertex moved `distance` m along its (area-weighted) vertex normal:
    outward for distance > 0, inward for < 0; the connectivity is kept, so a watertight mesh stays
    watertight."""
    out = mesh.copy()
    out.vertices = np.asarray(mesh.vertices) + float(distance) * np.asarray(mesh.vertex_normals)
    return out


def completed_object(
    mesh: trimesh.Trimesh, *, name: str, dataset: str, mass: float | None = None
) -> GraspObject:
    """The grasp object (SDF, surface samples, centre) of a completed mesh (metres, world frame kept):
    no SDF cache (a completion is seen once) and no extent check (the completion's own size);
    `mass` (kg) the object's when known (else the dataset density's default)."""
    return build_object(
        mesh.vertices,
        mesh.faces,
        name=name,
        dataset=dataset,
        units="m",
        cache=False,
        extent_range=None,
        mass=mass,
    )


# --------------------------------------------------------------------------------------------
# what the camera saw


def _voxel_pixels(view: PartialView, grid: VoxelGrid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat (R^3,) voxel centres' pixel index (-1 outside the image), depth z and height above the table."""
    pc = grid.centres().reshape(-1, 3)
    uv, z = view.camera.project_camera(pc)
    return view.camera.pixel_index(uv, z), z, pc @ view.plane[:3] + view.plane[3]


def seen_free(
    view: PartialView, pix: np.ndarray, z: np.ndarray, height: np.ndarray, tol: float
) -> np.ndarray:
    """(N,) bool: points the camera saw to be empty: in front of the observed surface of their pixel
    (by more than `tol` m), or below the table plane."""
    d = view.depth.reshape(-1)
    obs = np.where(pix >= 0, d[np.maximum(pix, 0)], 0.0)
    return ((obs > 0) & (z < obs - tol)) | (height < -tol)


def _closed_mask(mask: np.ndarray) -> np.ndarray:
    """The mask with one- and two-pixel dropout holes closed (the sensor's holes are not background)."""
    return ndimage.binary_closing(mask, iterations=2) | mask


@register_completer("none")
def complete_none(view: PartialView, grid: VoxelGrid, c: CompletionConfig) -> tuple[np.ndarray, dict]:
    pix, z, height = _voxel_pixels(view, grid)
    in_mask = np.where(pix >= 0, _closed_mask(view.mask).reshape(-1)[np.maximum(pix, 0)], False)
    unseen = in_mask & ~seen_free(view, pix, z, height, c.depth_tolerance) & (height > 0)
    R = grid.resolution
    occ = voxelize(view.cloud, grid) | unseen.reshape(R, R, R)
    return occ, {}


def _table_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the table plane (perpendicular to `normal` and to each other)."""
    a = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(normal, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(normal, e1)


def _plane_scores(
    view: PartialView, S: np.ndarray, m: np.ndarray, h: np.ndarray, side: float, c: CompletionConfig
) -> tuple[np.ndarray, np.ndarray]:
    """(violation fraction (C,), score (C,)) of the C planes m . x = h (m (C, 3) unit, h (C,)) for the
    sample points S (N, 3), all candidates at once."""
    disp = 2.0 * (S @ m.T - h).T  # (C, N): the reflection moves each point by disp along -m
    X = S[None] - disp[..., None] * m[:, None, :]  # (C, N, 3)
    uv, z = view.camera.project_camera(X)
    pix = view.camera.pixel_index(uv, z)
    height = X @ view.plane[:3] + view.plane[3]
    bad = seen_free(view, pix.reshape(-1), z.reshape(-1), height.reshape(-1), c.depth_tolerance)
    viol = bad.reshape(pix.shape).mean(axis=-1)
    return viol, viol + c.mirror_distance_weight * np.abs(disp).mean(axis=-1) / side


def mirror_search(view: PartialView, side: float, c: CompletionConfig, rng: np.random.Generator) -> dict:
    """The symmetry plane (Bohg et al. 2011): perpendicular to the table, normal m(theta) in the table
    plane, through centroid + offset * m, theta in [0, 180) deg and offset in +-side / 4.

    Score = fraction of mirrored points in seen-empty space + weight * mean mirror displacement / side.
    A grid of `mirror_angles` x `mirror_offsets` candidates is scored at once, then a second, finer grid
    around the best (one coarse step either side): the reflection doubles any offset error, so the
    coarse step alone is too blunt. Returns {normal (3,), point (3,), theta_deg, offset_m, violations, score}.
    """
    P = view.cloud
    S = P if len(P) <= c.mirror_points else P[rng.choice(len(P), size=int(c.mirror_points), replace=False)]
    e1, e2 = _table_basis(view.plane[:3])
    centroid = P.mean(axis=0)
    A, O = int(c.mirror_angles), int(c.mirror_offsets)
    if A < 1 or O < 1:
        raise ValueError(f"completion.mirror_angles and mirror_offsets must be >= 1, got {A}, {O}")
    d_theta, d_off = math.pi / A, (0.5 * side / (O - 1) if O > 1 else 0.0)
    theta = np.arange(A) * d_theta
    offsets = np.linspace(-0.25, 0.25, O) * side
    best = None
    for _ in range(2):
        tt, oo = (g.reshape(-1) for g in np.meshgrid(theta, offsets, indexing="ij"))
        m = np.cos(tt)[:, None] * e1 + np.sin(tt)[:, None] * e2
        viol, score = _plane_scores(view, S, m, m @ centroid + oo, side, c)
        k = int(np.argmin(score))
        best = (tt[k], oo[k], m[k], viol[k], score[k])
        theta = tt[k] + np.linspace(-d_theta, d_theta, A)
        offsets = oo[k] + np.linspace(-d_off, d_off, O)
    t, o, m, v, sc = best
    return {
        "normal": m,
        "point": centroid + o * m,
        "theta_deg": float(np.degrees(t) % 180.0),
        "offset_m": float(o),
        "violations": float(v),
        "score": float(sc),
    }


def mirror_points(points: np.ndarray, normal: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Reflect points (N, 3) about the plane through `point` with unit `normal`."""
    return points - 2.0 * ((points - point) @ normal)[:, None] * normal


def inside_convex_hull(points: np.ndarray, query: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """(Q,) bool: query points (Q, 3) inside the convex hull of points (N, 3) (within `tol` m of its
    facets); all False when the points span no volume."""
    try:
        eq = ConvexHull(np.asarray(points, np.float64)).equations  # (F, 4): n . x + b <= 0 inside
    except (QhullError, ValueError):
        return np.zeros(len(query), dtype=bool)
    return (np.asarray(query, np.float64) @ eq[:, :3].T + eq[:, 3] <= tol).all(axis=1)


@register_completer("mirror")
def complete_mirror(view: PartialView, grid: VoxelGrid, c: CompletionConfig) -> tuple[np.ndarray, dict]:
    rng = np.random.default_rng(0)
    plane = mirror_search(view, grid.side, c, rng)
    union = np.concatenate([view.cloud, mirror_points(view.cloud, plane["normal"], plane["point"])])
    # The surface of cloud + mirror: their convex hull, less what the camera saw empty (concavities
    # open to the camera, the table) -- one mirror plane leaves faces of the object without points
    # (a box seen on a corner keeps one hidden side unseen), which the hull closes.
    pix, z, height = _voxel_pixels(view, grid)
    centres = grid.centres().reshape(-1, 3)
    solid = ~seen_free(view, pix, z, height, c.depth_tolerance) & (height > 0)
    cand = np.flatnonzero(solid)  # the hull test (voxels x facets) only where the camera allows
    # the hull of a subsample: round shapes give thousands of facets otherwise (the tolerance of half
    # a voxel covers the few millimetres the subsample's hull lies inside the full one)
    hp = (
        union
        if len(union) <= c.mirror_points
        else union[rng.choice(len(union), c.mirror_points, replace=False)]
    )
    solid[cand] = inside_convex_hull(hp, centres[cand], tol=0.5 * grid.pitch)
    R = grid.resolution
    occ = voxelize(union, grid) | solid.reshape(R, R, R)
    info = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in plane.items()}
    return occ, info
