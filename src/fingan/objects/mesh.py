"""Mesh loading, unit handling and repair into a watertight, outward-wound mesh in metres.

Repair ladder (the method taken is recorded in `RepairReport.method`):
1. `merge`     merge vertices by position only (UV seams split vertices in textured OBJs);
2. `clean`     drop zero-area faces and cancel duplicated faces (a face and its reversed twin
               form a zero-volume fin, as in several YCB scans), drop unreferenced vertices;
3. `fill_holes` trimesh's hole filling for small boundary loops;
4. `voxel_remesh` the documented fallback for what is still not watertight (non-manifold edges,
               large holes, self-overlaps): voxelise the surface at `remesh_pitch`, fill the
               enclosed cells, and extract the 0-level set of the (smoothed) signed distance of
               that solid with manifold3d's marching tetrahedra -> a manifold mesh. It closes
               gaps up to about a voxel and rounds details finer than a voxel.
Every successful path ends with consistent outward winding (`fix_normals`, positive volume).
"""

from __future__ import annotations

import logging
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import manifold3d
import numpy as np
import trimesh
from scipy import ndimage
from trimesh.grouping import group_rows

from ..schemas import DatasetConfig

log = logging.getLogger(__name__)

# A max extent above this many metres makes `units: auto` assume millimetres.
AUTO_MM_THRESHOLD = 2.0
# (min, max) plausible max extent of a graspable object, metres: the defaults of dataset.min_extent /
# dataset.max_extent (fingan.schemas.DatasetConfig).
DEFAULT_EXTENT_RANGE = (DatasetConfig.min_extent, DatasetConfig.max_extent)
MIN_VOLUME = 1e-9  # m^3 (1 mm^3): anything smaller is "zero volume"


class ObjectLoadError(Exception):
    """An object that cannot be used (unreadable, NaN vertices, zero volume, not repairable)."""


@dataclass
class RepairReport:
    """What repair did. watertight_before: after the position merge, before any repair."""

    method: str = "merge"
    watertight_before: bool = False
    watertight_after: bool = False
    steps: list[str] = field(default_factory=list)
    removed_faces: int = 0


def read_mesh_arrays(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float64 and faces (F, 3) int64 of a mesh file, as stored (no processing).

    Multi-part files (scenes) are concatenated. Raises ObjectLoadError for unreadable/empty files.
    """
    path = Path(path)
    if not path.is_file():
        raise ObjectLoadError(f"mesh file not found: {path}")
    if path.stat().st_size == 0:
        raise ObjectLoadError(f"empty mesh file: {path}")
    try:
        # process=False: keep the file's vertices; we merge by position ourselves (ignoring UVs).
        loaded = trimesh.load(str(path), process=False, force="mesh", skip_materials=True)
    except Exception as exc:
        raise ObjectLoadError(f"unreadable mesh file {path}: {type(exc).__name__}: {exc}") from exc
    vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64)
    if len(vertices) == 0 or len(faces) == 0:
        raise ObjectLoadError(f"mesh file has no triangles: {path}")
    return vertices.reshape(-1, 3), faces.reshape(-1, 3)


def resolve_units(
    vertices: np.ndarray,
    units: str,
    scale: float,
    label: str,
    extent_range: tuple[float, float] | None = DEFAULT_EXTENT_RANGE,
) -> tuple[float, str]:
    """The factor that brings `vertices * scale` to metres, and the unit it assumed.

    units: "m", "mm" or "auto" (auto: a max extent above AUTO_MM_THRESHOLD metres means
    millimetres, with a warning). The object's max extent in metres must then lie in
    `extent_range` (min, max) m (None: no check); outside it ObjectLoadError names the object,
    its extent and the units that would fit (a mesh in mm declared as m would otherwise be
    planned on as a 100 m object).
    """
    raw = float((vertices.max(0) - vertices.min(0)).max())
    ext = raw * scale
    units = str(units).lower()
    if units == "mm":
        factor, unit = scale * 1e-3, "mm"
    elif units == "m":
        factor, unit = scale, "m"
    elif units == "auto":
        if ext > AUTO_MM_THRESHOLD:
            warnings.warn(
                f"{label}: max extent {ext:.1f} > {AUTO_MM_THRESHOLD} m, assuming "
                f"millimetres (declare units=mm or units=m to silence this)"
            )
            factor, unit = scale * 1e-3, "mm"
        else:
            factor, unit = scale, "m"
    else:
        raise ValueError(f"units must be 'auto', 'm' or 'mm', got {units!r}")
    if extent_range is not None:
        check_extent(raw * factor, extent_range, label=label, units=units, unit=unit, scale=scale)
    return factor, unit


def check_extent(
    extent: float,
    extent_range: tuple[float, float],
    *,
    label: str,
    units: str = "m",
    unit: str = "m",
    scale: float = 1.0,
) -> None:
    """ObjectLoadError when the max extent `extent` (m) lies outside `extent_range` (min, max) m,
    with the unit hint (units=mm / units=m, or the dataset.scale factor that would fit)."""
    lo, hi = (float(x) for x in extent_range)
    if lo <= extent <= hi or extent == 0.0:  # zero extent has its own error in build_object
        return
    if unit == "m" and lo <= extent * 1e-3 <= hi:
        hint = "if the mesh is in millimetres, set dataset.units=mm"
    elif unit == "mm" and lo <= extent * 1e3 <= hi:
        hint = "if the mesh is in metres, set dataset.units=m"
    else:
        factor = 10.0 ** round(math.log10(0.1 / extent))  # to about 10 cm
        hint = f"check its units; dataset.scale={scale * factor:g} would make it {extent * factor:.3g} m"
    raise ObjectLoadError(
        f"{label}: max extent {extent:.4g} m (units={units}, read as {unit}, scale={scale:g}) is "
        f"outside the plausible range [{lo:g}, {hi:g}] m (dataset.min_extent, dataset.max_extent); "
        f"{hint}"
    )


def merge_by_position(vertices: np.ndarray, faces: np.ndarray):
    """A trimesh whose vertices are merged by position only (UV/normal splits ignored)."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    # No visuals are attached, so this merges purely on (rounded) position.
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    return mesh


def _clean(mesh) -> int:
    """Drop degenerate faces, cancel face/reversed-face fins, dedupe; return faces removed."""
    n0 = len(mesh.faces)
    mesh.update_faces(mesh.nondegenerate_faces())
    faces = mesh.faces
    groups = group_rows(np.sort(faces, axis=1), require_count=None)
    drop = np.zeros(len(faces), dtype=bool)
    for g in groups:
        if len(g) < 2:
            continue
        # Orientation relative to the first face: an even permutation keeps the winding.
        ref = faces[g[0]]
        same = np.array([_same_winding(ref, faces[i]) for i in g])
        net = int(same.sum()) - int((~same).sum())
        drop[g] = True
        if net > 0:  # keep one face with the majority winding
            drop[g[np.flatnonzero(same)[0]]] = False
        elif net < 0:
            drop[g[np.flatnonzero(~same)[0]]] = False
    if drop.any():
        mesh.update_faces(~drop)
    mesh.remove_unreferenced_vertices()
    return n0 - len(mesh.faces)


def _same_winding(a: np.ndarray, b: np.ndarray) -> bool:
    k = int(np.flatnonzero(b == a[0])[0])
    return bool(b[(k + 1) % 3] == a[1])


def _ok(mesh) -> bool:
    return bool(mesh.is_watertight and mesh.is_winding_consistent)


def voxel_remesh(mesh, pitch: float):
    """Watertight manifold approximation of any triangle soup (see module docstring)."""
    vox = mesh.voxelized(pitch)  # surface voxels (subdivision-based)
    surf = np.pad(vox.matrix, 3)
    # Close one-voxel gaps, fill enclosed cells, then undo the dilation.
    solid = ndimage.binary_fill_holes(ndimage.binary_dilation(surf, iterations=1))
    solid = ndimage.binary_erosion(solid, iterations=1, border_value=0) | surf
    if solid.sum() == 0:
        raise ObjectLoadError("voxel remesh produced an empty solid")
    sdf = ndimage.distance_transform_edt(solid) - ndimage.distance_transform_edt(~solid)
    sdf = ndimage.gaussian_filter(sdf.astype(np.float64), 0.7)  # positive inside (manifold3d)
    # Voxel (i, j, k) centre in the mesh frame (trimesh's transform maps indices -> points).
    tf = np.asarray(vox.transform)
    # level 0.5 voxel: the surface voxels straddle the true surface, so the solid is ~half a
    # voxel too fat; inset by that much.
    return grid_level_set(sdf, tf[:3, 3] - 3 * pitch, pitch, level=0.5)


# Kuhn's subdivision of the unit cube into 6 tetrahedra along its (0,0,0)-(1,1,1) diagonal, one per
# axis order (p0, p1, p2): (0, e_p0, e_p0 + e_p1, 1). Neighbouring cubes split their shared face along
# the same diagonal, so the tetrahedra tile the grid conformingly and the surface has no cracks.
_KUHN_TETS = [
    [
        (0, 0, 0),
        tuple(np.eye(3, dtype=int)[p[0]]),
        tuple(np.eye(3, dtype=int)[p[0]] + np.eye(3, dtype=int)[p[1]]),
        (1, 1, 1),
    ]
    for p in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0))
]


def marching_tetrahedra(values: np.ndarray, origin: np.ndarray, pitch: float, level: float = 0.0):
    """A closed, manifold trimesh of {x : f(x) > level} on the node grid of `values`, vectorised.

    values (I, J, K) float, larger inside, sampled at origin + pitch * (i, j, k) (origin (3,) m); the
    grid's border must be outside (pad it). Every cube is cut into Kuhn's 6 tetrahedra; in each, the
    level set of the linear interpolant is a triangle (one node inside or outside) or a quad (two and
    two), its corners on the tetrahedron's edges, shared through a global edge index, so the mesh is
    watertight; faces are turned to point from the inside nodes to the outside ones. Nodes exactly at
    `level` count as outside, a hair below it. The same role as
    `grid_level_set` without its per-node Python callback (~0.3 s on a 44^3 grid). Raises
    ObjectLoadError when the level set is empty."""
    g = np.asarray(values, dtype=np.float64) - float(level)
    g[g == 0] = -1e-12  # exactly at the level: outside, a hair off the node (no zero-length cut)
    if g.ndim != 3 or min(g.shape) < 2:
        raise ObjectLoadError(
            f"marching_tetrahedra: values must be (I, J, K) with every side >= 2, got {g.shape}"
        )
    I, J, K = g.shape
    inside = g > 0
    # cubes with a sign change only (the rest gives nothing)
    corner = [
        inside[a : I - 1 + a, b : J - 1 + b, c : K - 1 + c] for a in (0, 1) for b in (0, 1) for c in (0, 1)
    ]
    any_in = np.logical_or.reduce(corner)
    all_in = np.logical_and.reduce(corner)
    cubes = np.argwhere(any_in & ~all_in)  # (C, 3)
    if len(cubes) == 0:
        raise ObjectLoadError("the level set is empty: no triangles (marching tetrahedra)")
    flat_g, flat_in = g.ravel(), inside.ravel()
    strides = np.array([J * K, K, 1])
    tris_edges = []  # (T, 3, 2) node pairs (inside node, outside node) of each triangle corner
    for tet in _KUHN_TETS:
        nodes = np.stack([(cubes + np.array(v)) @ strides for v in tet], axis=1)  # (C, 4)
        ins = flat_in[nodes]  # (C, 4)
        n_in = ins.sum(axis=1)
        for k in (1, 3):  # one node alone on its side: one triangle around it
            rows = np.flatnonzero(n_in == k)
            if not len(rows):
                continue
            lone_side = ins[rows] if k == 1 else ~ins[rows]
            lone = np.argmax(lone_side, axis=1)
            others = np.array([[j for j in range(4) if j != i] for i in range(4)])[lone]  # (R, 3)
            a = nodes[rows, lone][:, None].repeat(3, axis=1)
            b = np.take_along_axis(nodes[rows], others, axis=1)
            pair = np.stack([a, b], axis=-1) if k == 1 else np.stack([b, a], axis=-1)  # (inside, outside)
            tris_edges.append(pair)
        rows = np.flatnonzero(n_in == 2)  # two and two: a quad, split into two triangles
        if len(rows):
            order = np.argsort(~ins[rows], axis=1, kind="stable")  # the two inside nodes first
            nd = np.take_along_axis(nodes[rows], order, axis=1)
            p, q, r, s = nd[:, 0], nd[:, 1], nd[:, 2], nd[:, 3]  # p, q inside; r, s outside
            # the quad's corners in cyclic order: pr, ps, qs, qr
            pr, ps, qs, qr = (np.stack(e, axis=-1) for e in ((p, r), (p, s), (q, s), (q, r)))
            tris_edges.append(np.stack([pr, ps, qs], axis=1))
            tris_edges.append(np.stack([pr, qs, qr], axis=1))
    E = np.concatenate(tris_edges)  # (T, 3, 2)
    keys = E[..., 0] * (I * J * K) + E[..., 1]  # a directed edge (inside, outside) is unique
    uniq, inverse = np.unique(keys.ravel(), return_inverse=True)
    a_node, b_node = uniq // (I * J * K), uniq % (I * J * K)
    ga, gb = flat_g[a_node], flat_g[b_node]
    t = ga / (ga - gb)  # ga > 0 >= gb: in (0, 1]
    ijk = lambda n: np.stack(np.unravel_index(n, (I, J, K)), axis=1).astype(np.float64)  # noqa: E731
    pa, pb = ijk(a_node), ijk(b_node)
    verts = np.asarray(origin, dtype=np.float64) + float(pitch) * (pa + t[:, None] * (pb - pa))
    faces = inverse.reshape(-1, 3)
    # Outward: the normal points from the triangle's inside ends to its outside ends. Judged on the
    # triangle through the edge midpoints, which is never degenerate (a corner cut near a node can
    # be) and, moving each corner along its edge, never flips on the way to the real one.
    ends_in, ends_out = ijk(E[..., 0].ravel()).reshape(-1, 3, 3), ijk(E[..., 1].ravel()).reshape(-1, 3, 3)
    mid = 0.5 * (ends_in + ends_out)
    n = np.cross(mid[:, 1] - mid[:, 0], mid[:, 2] - mid[:, 0])
    out_dir = (ends_out - ends_in).sum(axis=1)
    flip = (n * out_dir).sum(axis=1) < 0
    faces[flip] = faces[flip][:, ::-1]
    # process=False: merging (near-)coincident corners could glue two sheets into a non-manifold edge
    return trimesh.Trimesh(verts, faces, process=False)


def grid_level_set(values: np.ndarray, origin: np.ndarray, pitch: float, level: float = 0.0):
    """A closed, manifold trimesh of {x : f(x) > level}, f the trilinear interpolation of `values`.

    values (I, J, K) float, larger inside, sampled at origin + pitch * (i, j, k) (origin (3,) the
    centre of node (0, 0, 0), metres); outside the grid f = -1 (so the grid's border must be outside).
    manifold3d's marching tetrahedra on a body-centred grid of spacing `pitch`: watertight by
    construction. Raises ObjectLoadError when the level set is empty.
    """
    shape = np.array(values.shape)
    flat = np.asarray(values, dtype=np.float64).ravel().tolist()
    sy, sz = int(shape[1] * shape[2]), int(shape[2])
    nx1, ny1, nz1 = (shape - 1).tolist()
    origin = np.asarray(origin, dtype=np.float64)
    ox, oy, oz = origin.tolist()
    inv = 1.0 / pitch

    def f(x: float, y: float, z: float) -> float:  # trilinear lookup, called from C++
        u, v, w = (x - ox) * inv, (y - oy) * inv, (z - oz) * inv
        if u < 0 or v < 0 or w < 0 or u > nx1 or v > ny1 or w > nz1:
            return -1.0
        i, j, k = min(int(u), nx1 - 1), min(int(v), ny1 - 1), min(int(w), nz1 - 1)
        a, b, c = u - i, v - j, w - k
        o = i * sy + j * sz + k
        c00 = flat[o] * (1 - c) + flat[o + 1] * c
        c01 = flat[o + sz] * (1 - c) + flat[o + sz + 1] * c
        c10 = flat[o + sy] * (1 - c) + flat[o + sy + 1] * c
        c11 = flat[o + sy + sz] * (1 - c) + flat[o + sy + sz + 1] * c
        return (c00 * (1 - b) + c01 * b) * (1 - a) + (c10 * (1 - b) + c11 * b) * a

    lo = origin
    hi = origin + pitch * (shape - 1)
    man = manifold3d.Manifold.level_set(f, [*lo.tolist(), *hi.tolist()], pitch, level=level)
    out = man.to_mesh()
    verts = np.asarray(out.vert_properties)[:, :3].astype(np.float64)
    faces = np.asarray(out.tri_verts).astype(np.int64)
    if len(faces) == 0:
        raise ObjectLoadError("the level set is empty: no triangles (voxel remesh, completion)")
    result = trimesh.Trimesh(verts, faces, process=True)
    return result


def make_watertight(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    remesh_pitch: float = 0.002,
    allow_remesh: bool = True,
    label: str = "",
):
    """(mesh, RepairReport): a watertight, outward-wound trimesh from raw arrays (metres).

    Raises ObjectLoadError when nothing in the repair ladder yields a closed mesh.
    """
    mesh = merge_by_position(vertices, faces)
    rep = RepairReport(watertight_before=bool(mesh.is_watertight))
    if not _ok(mesh):
        removed = _clean(mesh)
        rep.removed_faces += removed
        if removed:
            rep.steps.append(f"clean(-{removed} faces)")
            rep.method = "clean"
    if not _ok(mesh) and len(mesh.faces):
        trimesh.repair.fill_holes(mesh)
        rep.steps.append("fill_holes")
        if mesh.is_watertight:
            rep.method = "fill_holes"
    if mesh.is_watertight:
        trimesh.repair.fix_normals(mesh)
        if not mesh.is_winding_consistent:
            trimesh.repair.fix_winding(mesh)
    if not _ok(mesh):
        if not allow_remesh:
            raise ObjectLoadError(
                f"{label}: not watertight after merge/clean/fill_holes and voxel remeshing is disabled"
            )
        try:
            mesh = voxel_remesh(merge_by_position(vertices, faces), remesh_pitch)
        except ObjectLoadError:
            raise
        except Exception as exc:
            raise ObjectLoadError(f"{label}: voxel remesh failed: {type(exc).__name__}: {exc}") from exc
        trimesh.repair.fix_normals(mesh)
        rep.method = "voxel_remesh"
        rep.steps.append(f"voxel_remesh(pitch={remesh_pitch})")
        if not _ok(mesh):
            raise ObjectLoadError(f"{label}: could not be made watertight (voxel remesh not closed)")
    if mesh.volume < 0:  # fix_normals orients outward for closed meshes; guard anyway
        mesh.invert()
    rep.watertight_after = bool(mesh.is_watertight)
    return mesh, rep
