"""What a simulation worker needs of the hand and of an object, in small picklable form.

`HandSpec` is read from a hand config (`conf/hand/*.yaml`, the same keys `fingan.hand.HandModel`
reads: URDF, joint map, fingers, approach) without building the sample sets, so worker processes
start in milliseconds. `SimObject` holds an object's mesh (metres, object frame) and its mass
properties per unit density.

Collision geometry: `collision_parts(obj, settings)` is the object's convex decomposition (CoACD by
default, pybullet.vhacd, or the single convex hull; `sim.collision`), a list of convex triangle meshes
in the object frame, made once and cached on disk by mesh hash + settings (`collision_file`, an OBJ
with one `o` group per part, as PyBullet's GEOM_MESH reads), every part thinned to the vertices that
keep it within `sim.hull_tolerance` of its full hull (`thin_hull`: contact cost grows with vertices).
`collision_bulge(obj, parts)` measures how far that geometry stands outside the true mesh and how much
of the mesh it misses.
"""

from __future__ import annotations

import dataclasses

import contextlib
import hashlib
import json
import logging
import multiprocessing
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import coacd
import igl
import numpy as np
import pybullet
import trimesh
from scipy.spatial import ConvexHull, QhullError

from ..hand import resolve_urdf
from ..hand.model import hand_config
from ..paths import cache_dir, resolve
from ..runtime import atomic_path, cache_write_failed, process_temp_dir
from ..schemas import HandConfig, SimSettings, settings
from ..winding import inside_mesh

log = logging.getLogger(__name__)

# Bump when the way decompositions are made or written changes (invalidates the cache).
COLLISION_VERSION = 1


@dataclass(frozen=True)
class HandSpec:
    """The hand as PyBullet sees it.

    `joint_map`: per URDF joint (name, q index, multiplier, offset): URDF value = mult * q[i] + offset.
    `fingers`: per finger (proximal q index, distal q index). `joint_lower`/`joint_upper` (dof,) rad.
    `approach`: the palm-frame approach direction (unit, (3,)); `base_link` must be the URDF's root.
    `finger_links`: per finger (proximal link, distal link) URDF names, in `fingers` order."""

    urdf_path: str
    joint_names: tuple[str, ...]
    joint_lower: tuple[float, ...]
    joint_upper: tuple[float, ...]
    joint_map: tuple[tuple[str, int, float, float], ...]
    fingers: tuple[tuple[int, int], ...]
    approach: tuple[float, float, float]
    base_link: str = "bh_palm"
    finger_links: tuple[tuple[str, str], ...] = ()

    @property
    def dof(self) -> int:
        return len(self.joint_names)

    @property
    def spread_indices(self) -> tuple[int, ...]:
        """q indices that are neither a proximal nor a distal finger joint (the BH8-280: the spread)."""
        used = {i for f in self.fingers for i in f}
        return tuple(i for i in range(self.dof) if i not in used)

    @classmethod
    def from_cfg(cls, cfg_hand: Mapping | str) -> "HandSpec":
        """From a hand config (`cfg.hand`) or the name of one in `conf/hand/`."""
        if isinstance(cfg_hand, str):
            cfg_hand = hand_config(cfg_hand)
        c = settings(HandConfig, cfg_hand)
        urdf = resolve_urdf(c.urdf)
        jm = tuple(
            (str(e[0]), int(e[1]), float(e[2]), float(e[3]) if len(e) > 3 else 0.0) for e in c.joint_map
        )
        fingers = tuple((f.proximal_q, f.distal_q) for f in c.fingers)
        a = np.asarray(c.approach, dtype=float)
        return cls(
            urdf_path=str(urdf),
            joint_names=tuple(c.joint_names),
            joint_lower=tuple(c.joint_lower),
            joint_upper=tuple(c.joint_upper),
            joint_map=jm,
            fingers=fingers,
            approach=tuple((a / np.linalg.norm(a)).tolist()),
            base_link=c.base_link,
            finger_links=tuple((str(f.proximal), str(f.distal)) for f in c.fingers),
        )

    @classmethod
    def from_model(cls, hand: Any) -> "HandSpec":
        """From a built `fingan.hand.HandModel` (same result as `from_cfg(hand.cfg)`)."""
        return cls.from_cfg(hand.cfg)


@dataclass(frozen=True)
class Table:
    """A static table for the pick test: a box `size` (x, y) m by `thickness` m, centred on the world
    z axis, its top face at world z = `top_z`; `friction` its Coulomb coefficient."""

    top_z: float = 0.0
    size: tuple[float, float] = (1.0, 1.0)
    thickness: float = 0.04
    friction: float = 0.8

    @property
    def half_extents(self) -> tuple[float, float, float]:
        return (float(self.size[0]) / 2, float(self.size[1]) / 2, float(self.thickness) / 2)

    @property
    def center(self) -> tuple[float, float, float]:
        return (0.0, 0.0, float(self.top_z) - float(self.thickness) / 2)


@dataclass
class SimObject:
    """An object for the simulator: `vertices` (V, 3) m and `faces` (F, 3) in the object frame;
        `volume` m^3; `center_of_mass` (3,) m; `inertia` (3, 3) kg m^2 per unit density (kg/m^3) about the
        COM in object axes; `mesh_hash` identifies the geometry (cache key); `mass_kg`: the object's mass
    when known (`GraspObject.mass`: measured, or the dataset's density x volume), else None (then the
    simulation's `sim.density` gives it)."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    volume: float
    center_of_mass: np.ndarray
    inertia: np.ndarray
    mesh_hash: str
    dataset: str = ""
    mass_kg: float | None = None

    @classmethod
    def from_mesh(
        cls,
        mesh: trimesh.Trimesh,
        name: str = "object",
        dataset: str = "",
        volume: float | None = None,
        center_of_mass: Sequence[float] | None = None,
        mass: float | None = None,
    ) -> "SimObject":
        """From a trimesh in metres. A mesh that does not bound a volume gets the mass properties of
        its convex hull (the only volume it defines)."""
        v = np.asarray(mesh.vertices, dtype=np.float64)
        f = np.asarray(mesh.faces, dtype=np.int64)
        if len(v) < 4 or not np.isfinite(v).all():
            raise ValueError(f"object {name!r}: the mesh has {len(v)} vertices or non-finite coordinates")
        solid = mesh if mesh.is_volume else mesh.convex_hull
        vol = float(volume) if volume is not None else float(solid.volume)
        com = np.asarray(
            center_of_mass if center_of_mass is not None else solid.center_mass, dtype=np.float64
        )
        inertia = np.asarray(solid.moment_inertia, dtype=np.float64) / max(float(solid.density), 1e-12)
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(v).tobytes())
        h.update(np.ascontiguousarray(f).tobytes())
        return cls(
            name=name,
            vertices=v,
            faces=f,
            volume=vol,
            center_of_mass=com,
            inertia=inertia,
            mesh_hash=h.hexdigest(),
            dataset=dataset,
            mass_kg=float(mass) if mass is not None and np.isfinite(mass) else None,
        )

    @classmethod
    def from_grasp_object(cls, obj: Any) -> "SimObject":
        """From a `fingan.objects.GraspObject` (mesh in metres, volume, center_of_mass, name, dataset)."""
        com = getattr(obj, "center_of_mass", None)
        if com is not None and hasattr(com, "detach"):
            com = com.detach().cpu().numpy()
        vol = getattr(obj, "volume", None)
        return cls.from_mesh(
            obj.mesh,
            name=str(getattr(obj, "name", "object")),
            dataset=str(getattr(obj, "dataset", "") or ""),
            volume=float(vol) if vol is not None else None,
            center_of_mass=com,
            mass=getattr(obj, "mass", None),
        )

    def mass(self, density: float, mass_min: float, mass_max: float) -> float:
        """kg, simulated: `mass_kg` when known, else `density` x volume; clamped to [mass_min,
        mass_max] either way. The solver cannot hold an object much lighter than the finger links
        (33-58 g): YCB's sponge (6.2 g) drops from a grasp that holds it at 10 g, and a heavier
        object is only a stricter load. The grasp metrics (`required_force_n`) keep the real mass."""
        m = float(self.mass_kg) if self.mass_kg is not None else float(self.volume * density)
        return float(np.clip(m, mass_min, mass_max))

    @property
    def trimesh(self) -> trimesh.Trimesh:
        return trimesh.Trimesh(self.vertices, self.faces, process=False)


def write_obj(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray) -> None:
    """A plain Wavefront OBJ (positions and triangles only)."""
    with open(path, "w") as fh:
        np.savetxt(fh, np.asarray(vertices, dtype=np.float64), fmt="v %.9g %.9g %.9g")
        np.savetxt(fh, np.asarray(faces, dtype=np.int64) + 1, fmt="f %d %d %d")


@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level stdout (VHACD prints its progress there) for the duration of the block."""
    try:
        fd = os.dup(1)
    except OSError:  # no stdout at all
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            try:
                yield
            finally:
                os.dup2(fd, 1)
    finally:
        os.close(fd)


COLLISION_METHODS = ("coacd", "vhacd", "hull")
# Parts thinner than this volume (m^3) are flat slivers: no contact can use them, and MuJoCo rejects
# meshes without volume, so they are dropped when a decomposition is written.
MIN_PART_VOLUME = 1e-12

# Samples closer than this (m) to the mesh are on its surface (a part's face on a mesh face): the
# winding number's inside/outside is float noise there.
ON_SURFACE = 1e-6
Part = tuple[np.ndarray, np.ndarray]  # (V (n, 3) float64 m, F (m, 3) int64): one closed convex mesh


def _decomposition_settings(s: SimSettings) -> dict[str, Any]:
    """The settings that shape `s.collision`'s geometry: with the mesh hash, the cache key."""
    if s.collision == "coacd":
        return {
            "threshold": float(s.coacd_threshold),
            "preprocess": str(s.coacd_preprocess),
            "resolution": int(s.coacd_resolution),
            "mcts_iterations": int(s.coacd_mcts_iterations),
            "mcts_nodes": int(s.coacd_mcts_nodes),
            "max_hulls": int(s.coacd_max_hulls),
            "seed": int(s.coacd_seed),
        }
    if s.collision == "vhacd":
        return {
            "resolution": int(s.vhacd_resolution),
            "depth": int(s.vhacd_max_hulls),
            "concavity": float(s.vhacd_concavity),
        }
    if s.collision == "hull":
        return {"max_vertices": int(s.hull_max_vertices)} if int(s.hull_max_vertices) > 0 else {}
    raise ValueError(f"sim.collision={s.collision!r}: use one of {COLLISION_METHODS}")


def collision_key(obj: SimObject, settings: SimSettings | None = None) -> str:
    """`<method>-<32 hex>`: the cache name of `obj`'s collision geometry under `settings`."""
    s = settings or SimSettings()
    h = hashlib.sha256()
    h.update(obj.mesh_hash.encode())
    h.update(
        json.dumps(
            {"v": COLLISION_VERSION, "method": s.collision, **_decomposition_settings(s)}, sort_keys=True
        ).encode()
    )
    return f"{s.collision}-{h.hexdigest()[:32]}"


def write_parts(path: str | os.PathLike, parts: Sequence[Part]) -> None:
    """An OBJ with one `o part_<k>` group per convex part (global 1-based vertex indices): PyBullet's
    GEOM_MESH makes one convex child shape per group."""
    with open(path, "w") as fh:
        base = 1
        for k, (v, f) in enumerate(parts):
            fh.write(f"o part_{k}\n")
            np.savetxt(fh, np.asarray(v, dtype=np.float64), fmt="v %.17g %.17g %.17g")
            np.savetxt(fh, np.asarray(f, dtype=np.int64) + base, fmt="f %d %d %d")
            base += len(v)


def read_parts(path: str | os.PathLike) -> list[Part]:
    """The parts of an OBJ written by `write_parts` or pybullet.vhacd (triangles; `o` or `g` groups;
    faces before any group form one part), each with its own vertices -> list of (V (n, 3), F (m, 3))."""
    lines = Path(path).read_text().splitlines()
    tag = np.array([ln.split(" ", 1)[0] for ln in lines])
    is_v, is_f = tag == "v", tag == "f"
    group = np.cumsum((tag == "o") | (tag == "g"))  # group number of every line
    if not is_v.any() or not is_f.any():
        raise ValueError(f"{path}: no vertices or no faces")
    verts = np.array(" ".join(ln[2:] for ln, m in zip(lines, is_v) if m).split(), dtype=np.float64)
    verts = verts.reshape(-1, 3)
    # "f a/b/c ..." -> a: keep each token's first index
    ftok = " ".join(ln[2:] for ln, m in zip(lines, is_f) if m).split()
    faces = np.array([t.split("/", 1)[0] for t in ftok], dtype=np.int64)
    if len(faces) % 3:
        raise ValueError(f"{path}: faces are not all triangles")
    faces = faces.reshape(-1, 3) - 1
    fgroup = group[is_f]
    parts = []
    for g in np.unique(fgroup):
        fg = faces[fgroup == g]
        used, local = np.unique(fg, return_inverse=True)
        parts.append((verts[used], local.reshape(-1, 3).astype(np.int64)))
    return parts


def _coacd_parts(obj: SimObject, s: SimSettings) -> list[Part]:

    coacd.set_log_level("error")
    mesh = coacd.Mesh(np.ascontiguousarray(obj.vertices), np.ascontiguousarray(obj.faces, dtype=np.int32))
    with _quiet_stdout():
        res = coacd.run_coacd(
            mesh,
            threshold=float(s.coacd_threshold),
            max_convex_hull=int(s.coacd_max_hulls),
            preprocess_mode=str(s.coacd_preprocess),
            resolution=int(s.coacd_resolution),
            mcts_nodes=int(s.coacd_mcts_nodes),
            mcts_iterations=int(s.coacd_mcts_iterations),
            seed=int(s.coacd_seed),
        )
    return [(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)) for v, f in res]


def _vhacd_parts(obj: SimObject, s: SimSettings) -> list[Part]:

    with tempfile.TemporaryDirectory(prefix="fingan-vhacd-") as tmp:
        src, dst, log = Path(tmp) / "in.obj", Path(tmp) / "out.obj", Path(tmp) / "log.txt"
        write_obj(src, obj.vertices, obj.faces)
        with _quiet_stdout():
            pybullet.vhacd(
                str(src),
                str(dst),
                str(log),
                resolution=int(s.vhacd_resolution),
                depth=int(s.vhacd_max_hulls),
                concavity=float(s.vhacd_concavity),
            )
        if not dst.is_file() or dst.stat().st_size == 0:
            return []
        return read_parts(dst)


def farthest_points(points: np.ndarray, k: int) -> np.ndarray:
    """(k,) indices of a farthest-point subsample of points (N, 3), starting from the point farthest
    from their centroid (deterministic)."""
    P = np.asarray(points, dtype=np.float64)
    chosen = [int(np.argmax(((P - P.mean(axis=0)) ** 2).sum(axis=1)))]
    d = ((P - P[chosen[0]]) ** 2).sum(axis=1)
    for _ in range(1, min(int(k), len(P))):  # k iterations over N points, once per object
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, ((P - P[i]) ** 2).sum(axis=1))
    return np.asarray(chosen, dtype=np.int64)


# Seed directions of `thin_hull`: the extreme vertices along these and their opposites.
_SEED_DIRECTIONS = np.array(
    [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 0], [1, 0, 1], [1, 0, -1]]
    + [[0, 1, 1], [0, 1, -1], [1, 1, 1], [1, 1, -1], [1, -1, 1], [-1, 1, 1]],
    dtype=np.float64,
)


def thin_hull(points: np.ndarray, tolerance: float) -> Part:
    """The convex hull of a subset of `points` (N, 3) (m) that no point lies farther than `tolerance`
    (m, Euclidean) outside: a Hausdorff approximation of their hull from inside, with far fewer
    vertices where the surface is smooth (the YCB racquetball's 8085-vertex hull: 285 at 0.5 mm).

    Why: PyBullet's convex-convex contact costs grow with the hull's vertex count; a fruit's hull made a
    grasp take 3-8 s. The result never bulges beyond the full hull (its vertices are a subset), and it
    cuts into it by at most `tolerance` (distance to a convex set is convex, so the worst point is a
    vertex of the full hull, and every one is checked). Greedy, as Quickhull with a tolerance: from the
    extreme vertices along 13 directions, each round adds, per face of the current hull, the farthest
    vertex beyond it, until every vertex is within `tolerance`. Returns (V (n, 3), F (m, 3)) with
    outward-oriented faces; `tolerance` <= 0 gives the full hull."""
    full = trimesh.Trimesh(np.asarray(points, dtype=np.float64), process=False).convex_hull
    P = np.asarray(full.vertices, dtype=np.float64)
    if tolerance <= 0 or len(P) <= 2 * len(_SEED_DIRECTIONS):
        return P, np.asarray(full.faces, dtype=np.int64)
    proj = P @ _SEED_DIRECTIONS.T
    keep = np.unique(np.concatenate([proj.argmax(axis=0), proj.argmin(axis=0)]))
    while True:
        try:
            eq = ConvexHull(P[keep]).equations  # (F, 4): n.x + d, positive outside
        except QhullError:  # the seeds are coplanar (a flat part): add the vertex farthest off their plane
            c = P[keep].mean(axis=0)
            normal = np.linalg.svd(P[keep] - c)[2][-1]
            keep = np.union1d(keep, [int(np.argmax(np.abs((P - c) @ normal)))])
            continue
        D = P @ eq[:, :3].T + eq[:, 3]
        beyond, face = D.max(axis=1), D.argmax(axis=1)
        out = np.flatnonzero(beyond > tolerance)  # a plane distance lower-bounds the true one
        if len(out) == 0:  # then check the Euclidean distance of every vertex still outside
            outside = np.flatnonzero(beyond > 0)
            thin = trimesh.Trimesh(P[keep], process=False).convex_hull  # outward faces: the result
            V, F = np.asarray(thin.vertices, dtype=np.float64), np.asarray(thin.faces, dtype=np.int64)
            d = np.sqrt(igl.point_mesh_squared_distance(P[outside], V, F)[0]) if len(outside) else np.zeros(0)
            if not (d > tolerance).any():
                return V, F
            keep = np.union1d(keep, outside[d > tolerance])
            continue
        o = out[np.lexsort((-beyond[out], face[out]))]  # grouped by face, farthest first
        first = np.r_[True, face[o][1:] != face[o][:-1]]
        keep = np.union1d(keep, o[first])


def _hull_parts(obj: SimObject, s: SimSettings | None = None) -> list[Part]:
    """The convex hull; with `sim.hull_max_vertices` > 0, the hull of a farthest-point subsample of its
    vertices (inside the full hull, so it never bulges more; PyBullet's convex collision slows with the
    vertex count: a fruit's 4000-vertex hull took seconds per grasp)."""
    hull = obj.trimesh.convex_hull
    cap = int((s or SimSettings()).hull_max_vertices)
    if cap > 0 and len(hull.vertices) > cap:
        keep = np.asarray(hull.vertices)[farthest_points(np.asarray(hull.vertices), cap)]
        hull = trimesh.Trimesh(keep, process=False).convex_hull
    return [(np.asarray(hull.vertices, dtype=np.float64), np.asarray(hull.faces, dtype=np.int64))]


def _child_decomposition(fn, obj: SimObject, s: SimSettings, conn) -> None:
    """Run in a forked child: the parts, or the exception text, sent back over `conn`."""
    try:
        conn.send(("ok", fn(obj, s)))
    except BaseException as exc:  # noqa: BLE001 - everything goes back to the parent
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def _isolated(fn, obj: SimObject, s: SimSettings) -> list[Part]:
    """`fn(obj, s)` in a forked child process: CoACD and VHACD are native code that can crash
    (CoACD segfaults on some meshes), and a crash must fail this object only, not the simulation
    worker and every object queued behind it; neither may a mesh CoACD searches for ever
    (`sim.decomposition_timeout`). Raises RuntimeError naming the object and the signal or time."""
    ctx = multiprocessing.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_child_decomposition, args=(fn, obj, s, send), daemon=True)
    child.start()
    send.close()
    try:
        if not recv.poll(float(s.decomposition_timeout)):
            child.kill()
            child.join()
            raise RuntimeError(
                f"the {s.collision} decomposition of object {obj.name!r} took over "
                f"{s.decomposition_timeout:g} s (sim.decomposition_timeout); use sim.collision=vhacd or "
                "sim.collision=hull for this mesh, or allow more time"
            )
        status, value = recv.recv()  # EOFError when the child died without an answer
    except EOFError:
        child.join()
        raise RuntimeError(
            f"the {s.collision} decomposition crashed on object {obj.name!r} (exit {child.exitcode}); "
            "use sim.collision=vhacd or sim.collision=hull for this mesh"
        ) from None
    finally:
        recv.close()
    child.join()
    if status != "ok":
        raise RuntimeError(f"the {s.collision} decomposition failed on object {obj.name!r}: {value}")
    return value


def decompose(obj: SimObject, settings: SimSettings | None = None) -> list[Part]:
    """`obj`'s convex parts by `settings.collision`, computed now (no cache; `collision_parts` caches).
    Flat slivers (volume below `MIN_PART_VOLUME`) are dropped; an empty result is an error. CoACD and
    VHACD run in a child process (`_isolated`): a crash is a RuntimeError for this object."""
    s = settings or SimSettings()
    _decomposition_settings(s)  # validates the method
    if s.collision == "coacd":
        parts = _isolated(_coacd_parts, obj, s)
    elif s.collision == "vhacd":
        parts = _isolated(_vhacd_parts, obj, s)
    else:
        parts = _hull_parts(obj, s)
    keep = []
    for v, f in parts:
        if len(v) >= 4 and len(f) >= 4:
            vol = trimesh.Trimesh(v, f, process=False).convex_hull.volume
            if vol > MIN_PART_VOLUME:
                keep.append((v, f))
    if not keep:
        raise RuntimeError(
            f"{s.collision} produced no convex part for object {obj.name!r}; use sim.collision=hull for this mesh"
        )
    return keep


HULL_CHECK_SAMPLES = 4000  # surface samples of the hull-first bulge test


def hull_if_tight(obj: SimObject, s: SimSettings, root: Path) -> Path | None:
    """`sim.coacd_hull_first`: the convex hull's file when its 90th-percentile bulge outside the mesh
    (`collision_bulge`) is within `sim.hull_max_bulge` (balls, fruit, near-convex shapes: one part
    instead of CoACD's hundreds, seconds instead of minutes), else None (then CoACD). The verdict is
    cached beside the CoACD key (`<key>.hull.json`), so the CoACD cache itself is unchanged."""
    hull_s = dataclasses.replace(s, collision="hull")
    verdict = root / f"{collision_key(obj, s)}.hull.json"
    try:
        record = json.loads(verdict.read_text()) if verdict.is_file() else None
    except (OSError, json.JSONDecodeError):
        record = None
    if record is None or float(record.get("max_bulge_m", -1.0)) != float(s.hull_max_bulge):
        hull = _decomposition_file(obj, hull_s)
        b = collision_bulge(obj, read_parts(hull), n_samples=HULL_CHECK_SAMPLES)
        record = {
            "hull": bool(b["bulge_p90_m"] <= s.hull_max_bulge),
            "bulge_p90_m": b["bulge_p90_m"],
            "max_bulge_m": float(s.hull_max_bulge),
        }
        try:
            root.mkdir(parents=True, exist_ok=True)
            with atomic_path(verdict) as dst:
                Path(dst).write_text(json.dumps(record))
        except OSError as exc:  # a read-only cache: decide again next time
            cache_write_failed("hull verdict", root, exc, in_memory=False)
    return _decomposition_file(obj, hull_s) if record["hull"] else None


def _cache_target(root: Path, name: str, what: str) -> Path:
    """Where a cache file `name` goes: `root`, or, when `root` cannot be written (a read-only
    FINGAN_CACHE), a folder of this process."""
    try:
        root.mkdir(parents=True, exist_ok=True)
        if not os.access(root, os.W_OK):
            raise PermissionError(f"no write permission on {root}")
        return root / name
    except OSError as exc:
        cache_write_failed(what, root, exc, in_memory=False)
        return process_temp_dir("collision") / name


def _cached(path: Path) -> bool:
    return path.is_file() and path.stat().st_size > 0


def decomposition_path(obj: SimObject, s: SimSettings) -> Path:
    """Where `s.collision`'s decomposition of `obj` is cached (full hulls, before `thin_hull`):
    `<sim.cache_dir, default fingan.paths.cache_dir()/collision>/<collision_key>.obj`."""
    root = resolve(s.cache_dir, must_exist=False) if s.cache_dir else cache_dir() / "collision"
    return root / f"{collision_key(obj, s)}.obj"


def _decomposition_file(obj: SimObject, s: SimSettings) -> Path:
    """The cached decomposition by `s.collision` (full hulls, before `thin_hull`); see `collision_file`."""
    out = decomposition_path(obj, s)
    root = out.parent
    if s.collision == "coacd" and s.coacd_hull_first:
        hull = hull_if_tight(obj, s, root)
        if hull is not None:
            return hull
    if not _cached(out):
        out = _cache_target(root, out.name, "collision geometry")
    if _cached(out):  # in the cache, or in this process's folder from an earlier call
        return out
    try:
        failed = _FAILED_DECOMPOSITIONS.get(out.name) or _recorded_failure(root, out, s)
        if failed is not None:  # tried before (a timeout costs minutes): fail at once
            raise RuntimeError(failed)
        try:
            parts = decompose(obj, s)
        except RuntimeError as exc:
            _FAILED_DECOMPOSITIONS[out.name] = str(exc)
            _record_failure(root, out, s, str(exc))
            raise
    except RuntimeError as exc:
        # (a coarse entry equal to the failed settings fails at once from the recorded failure)
        rest = [m for m in s.collision_fallback if m != s.collision]
        if not rest:
            raise
        if out.name not in _FALLBACK_WARNED:  # once per object and process, not once per grasp
            _FALLBACK_WARNED.add(out.name)
            log.warning("%s; object %r uses sim.collision_fallback %s instead", exc, obj.name, rest[0])
        return _decomposition_file(obj, _fallback_settings(s, rest[0], rest[1:]))
    with atomic_path(out) as dst:
        write_parts(dst, parts)
    return out


def _fallback_settings(s: SimSettings, method: str, rest: list[str]) -> SimSettings:
    """`s` for the fallback `method` (a `sim.collision_fallback` entry), with `rest` to try after it."""
    if method == "coacd_coarse":
        return dataclasses.replace(
            s,
            collision="coacd",
            coacd_threshold=s.coacd_coarse_threshold,
            coacd_mcts_iterations=s.coacd_coarse_mcts_iterations,
            coacd_mcts_nodes=s.coacd_coarse_mcts_nodes,
            collision_fallback=list(rest),
        )
    return dataclasses.replace(s, collision=method, collision_fallback=list(rest))


def _failure_file(root: Path, out: Path) -> Path:
    return root / f"{Path(out.name).stem}.failed.json"


def _recorded_failure(root: Path, out: Path, s: SimSettings) -> str | None:
    """The message of an earlier process's failed decomposition (`<key>.failed.json`) that would fail
    again: a crash, or a timeout no shorter than this `sim.decomposition_timeout` (longer: try again)."""
    try:
        record = json.loads(_failure_file(root, out).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    timeout = record.get("timeout_s")
    if timeout is not None and float(timeout) < float(s.decomposition_timeout):
        return None
    return str(record.get("error", "an earlier decomposition failed"))


def _record_failure(root: Path, out: Path, s: SimSettings, error: str) -> None:
    timed_out = "sim.decomposition_timeout" in error
    record = {"error": error, "timeout_s": float(s.decomposition_timeout) if timed_out else None}
    try:
        root.mkdir(parents=True, exist_ok=True)
        with atomic_path(_failure_file(root, out)) as dst:
            Path(dst).write_text(json.dumps(record))
    except OSError as exc:  # a read-only cache: only this process remembers
        cache_write_failed("decomposition failure record", _failure_file(root, out), exc)


def collision_file(obj: SimObject, settings: SimSettings | None = None) -> Path:
    """The cached collision geometry of `obj` under `settings` (`sim.collision`, its `coacd_*` /
    `vhacd_*` keys, `sim.hull_tolerance`, `sim.cache_dir`): an OBJ with one `o` group per convex part,
    object frame, metres. A miss runs `decompose` (cached as `<collision_key>.obj`: mesh hash + the
    settings that shape the decomposition + `COLLISION_VERSION`), then `thin_hull` on every part at
    `sim.hull_tolerance` (cached beside it as `<key>.thin<µm>um.obj`, so changing the tolerance never
    reruns a decomposition). Files appear atomically, so concurrent workers never read a half-written
    one (at worst both compute it). A read-only cache folder falls back to a folder of this process."""
    s = settings or SimSettings()
    src = _decomposition_file(obj, s)
    tol = float(s.hull_tolerance)
    if tol <= 0:
        return src
    out = src.with_name(f"{src.stem}.thin{round(tol * 1e6)}um.obj")
    if not _cached(out):
        out = _cache_target(src.parent, out.name, "thinned collision geometry")
    if _cached(out):
        return out
    parts = [thin_hull(v, tol) for v, _ in read_parts(src)]
    with atomic_path(out) as dst:
        write_parts(dst, parts)
    return out


def collision_method(obj: SimObject, settings: SimSettings | None = None) -> str:
    """Which geometry `collision_file` gives `obj`: "coacd", "hull" (`sim.coacd_hull_first` found the
    hull tight, or `sim.collision=hull`), or, after a failed decomposition (`sim.collision_fallback`),
    "coacd_coarse" or "vhacd" (also when asked for)."""
    s = settings or SimSettings()
    name = collision_file(obj, s).name
    method = name.split("-", 1)[0]
    if method == "coacd" and not name.startswith(collision_key(obj, s)):
        return "coacd_coarse"  # a CoACD file under other settings than the configured ones
    return method


# Decompositions that failed or timed out in this process, by cache file name: every later grasp of
# the object fails with the same message instead of waiting for the same timeout again.
_FAILED_DECOMPOSITIONS: dict[str, str] = {}
_FALLBACK_WARNED: set[str] = set()


def collision_parts(obj: SimObject, settings: SimSettings | None = None) -> list[Part]:
    """The convex parts PyBullet collides with for `obj` (and MuJoCo: one mesh geom per part).

    obj: a `SimObject` (mesh in metres, object frame). settings: `SimSettings` (`sim.collision` =
    coacd | vhacd | hull and its keys; default `SimSettings()`). Returns a list of K >= 1 parts, each
    `(V, F)`: V (n, 3) float64 vertex positions in metres in the object frame, F (m, 3) int64 triangle
    indices into that part's V; every part is a closed convex mesh (the convex hull of its vertices).
    Read from the cache file `collision_file` (computed there on the first call), so two calls give
    identical arrays. Parts overlap along their cut faces; their union is the collision geometry."""
    return read_parts(collision_file(obj, settings))


def _part_planes(parts: Sequence[Part]) -> list[np.ndarray]:
    """Per part its hull's face planes (k, 4): n.x + d <= 0 inside (unit outward n)."""

    planes = []
    for v, _ in parts:
        try:
            planes.append(ConvexHull(v).equations)
        except (QhullError, ValueError):  # flat part: contains nothing
            planes.append(np.zeros((0, 4)))
    return planes


def _inside_parts(points: np.ndarray, planes: Sequence[np.ndarray], tol: float) -> np.ndarray:
    """(P, K) bool: point inside part k or within `tol` (m) of its boundary."""
    out = np.zeros((len(points), len(planes)), dtype=bool)
    for k, eq in enumerate(planes):  # a loop over parts, batched over points
        if len(eq):
            out[:, k] = (points @ eq[:, :3].T + eq[:, 3]).max(axis=1) <= tol
    return out


def _stats(d: np.ndarray, prefix: str) -> dict[str, float]:
    if len(d) == 0:
        return {f"{prefix}_median_m": 0.0, f"{prefix}_p90_m": 0.0, f"{prefix}_max_m": 0.0}
    return {
        f"{prefix}_median_m": float(np.median(d)),
        f"{prefix}_p90_m": float(np.percentile(d, 90)),
        f"{prefix}_max_m": float(d.max()),
    }


def collision_bulge(
    obj: SimObject,
    parts: Sequence[Part],
    *,
    n_samples: int = 20000,
    miss_distance: float = 0.002,
    seed: int = 0,
) -> dict[str, float]:
    """How the convex parts' union stands against the true mesh of `obj` (all distances in metres).

    - bulge: `n_samples` points on the parts' surfaces (area-weighted), minus those on or inside
      another part (cut faces, overlaps: not the union's outside surface), are tested against the
      mesh by the winding number; of the ones outside it (by more than `ON_SURFACE`), the distance to the mesh (libigl's exact
      point-triangle distance): `bulge_median_m`, `bulge_p90_m`, `bulge_max_m` (0 when none is
      outside), `outside_fraction` (share of the union's surface samples outside the mesh), and
      `surface_p90_m`, the 90th percentile over all of the union's surface samples (0 on or inside
      the mesh);
    - `covered_fraction`: share of uniform samples of the mesh's interior inside some part;
    - miss: `n_samples` points on the mesh surface; those outside every part farther than
      `miss_distance` from the parts: `missed_fraction`, and `miss_max_m` the largest such distance.
    Also `n_parts`, `n_part_vertices`. Seeded: the same inputs give the same numbers."""
    if not len(parts):
        raise ValueError(f"object {obj.name!r}: no collision parts to measure")
    V, F = obj.vertices, obj.faces
    rng = np.random.default_rng(seed)
    meshes = [trimesh.Trimesh(v, f, process=False) for v, f in parts]
    union = trimesh.util.concatenate(meshes)
    planes = _part_planes(parts)
    tol = ON_SURFACE  # a point this close to another part's face is on a shared cut face

    # bulge: the union's outside surface against the mesh
    pts, face_idx = trimesh.sample.sample_surface(union, int(n_samples), seed=seed)
    part_of_face = np.repeat(np.arange(len(parts)), [len(m.faces) for m in meshes])
    inside = _inside_parts(pts, planes, tol)
    inside[np.arange(len(pts)), part_of_face[face_idx]] = False  # a point is on its own part
    outer = pts[~inside.any(axis=1)]
    d_outer = np.sqrt(igl.point_mesh_squared_distance(outer, V, F)[0]) if len(outer) else np.zeros(0)
    out = ~inside_mesh(V, F, outer) & (d_outer > ON_SURFACE)
    d_out = d_outer[out]
    surface = np.where(out, d_outer, 0.0)  # the whole outside surface, points on or inside the mesh at 0

    # coverage: the mesh's interior inside the parts
    lo, hi = V.min(axis=0), V.max(axis=0)
    box = rng.uniform(lo, hi, size=(int(n_samples), 3))
    interior = box[inside_mesh(V, F, box)]
    covered = float(_inside_parts(interior, planes, tol).any(axis=1).mean()) if len(interior) else 1.0

    # miss: the mesh surface away from every part
    surf, _ = trimesh.sample.sample_surface(obj.trimesh, int(n_samples), seed=seed + 1)
    free = ~_inside_parts(surf, planes, tol).any(axis=1)
    d_miss = np.zeros(len(surf))
    if free.any():
        uv = np.asarray(union.vertices, dtype=np.float64)
        uf = np.asarray(union.faces, dtype=np.int64)
        d_miss[free] = np.sqrt(igl.point_mesh_squared_distance(surf[free], uv, uf)[0])
    return {
        "n_parts": len(parts),
        "n_part_vertices": int(sum(len(v) for v, _ in parts)),
        **_stats(d_out, "bulge"),
        "surface_p90_m": float(np.percentile(surface, 90)) if len(surface) else 0.0,
        "outside_fraction": float(out.mean()) if len(out) else 0.0,
        "covered_fraction": covered,
        "missed_fraction": float((d_miss > miss_distance).mean()),  # mesh surface share
        "miss_max_m": float(d_miss.max()),
    }
