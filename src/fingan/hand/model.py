"""`HandModel`: batched, differentiable kinematics and geometry samples of a multi-finger hand.

Built from a URDF (the project's own BH8-280 by default, any URDF by config) and a hand config
(`conf/hand/*.yaml`) that maps the URDF's joints to the 7-DoF vector
q = [spread, prox1, prox2, prox3, dist1, dist2, dist3] (docs/conventions.md).

Shapes: B = batch, L = links with geometry (`link_names`), N = surface samples, M = interior samples,
V = virtual contacts.  Everything is in metres; poses are T_object_palm (B, 4, 4) or (t, r).

Forward kinematics is pytorch-kinematics' batched tree FK (`Chain.forward_kinematics_tensor`,
level-by-level matmuls); this class adds the joint map, the hand pose and the geometry.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import torch
import trimesh
from omegaconf import DictConfig, OmegaConf

from ..geometry import pose_matrix
from ..runtime import to_plain as _to_plain
from ..winding import inside_mesh
from ..paths import CONF_DIR, resolve
from ..schemas import HandConfig, group_config, settings
from .bh280 import bh280_urdf_path
from .urdf import build_chain, clean_urdf_text, link_geometry, resolve_mesh_path, union_meshes

Tensor = torch.Tensor
Pose = Tensor | tuple[Tensor, Tensor]


@dataclass
class Finger:
    """One finger: its q indices, its links, and boolean masks over the sample sets.

    `surface_mask` (N,) / `interior_mask` (M,) / `contact_mask` (V,) select this finger's moving
    samples (knuckle, proximal and distal links); `*_proximal` / `*_distal` masks the ones that move
    with the proximal joint (proximal + distal link) and with the distal joint (distal link only),
    which is what a close-hand primitive sweeps.
    """

    name: str
    proximal_q: int
    distal_q: int
    knuckle_link: str | None
    proximal_link: str
    distal_link: str
    links: tuple[str, ...]
    surface_mask: Tensor
    surface_mask_proximal: Tensor
    surface_mask_distal: Tensor
    interior_mask: Tensor
    interior_mask_proximal: Tensor
    interior_mask_distal: Tensor
    contact_mask: Tensor


def resolve_urdf(urdf: str | None) -> Path:
    """The URDF file a hand config names: None -> the project's BH8-280; a path by
    `fingan.paths.resolve` (working dir, repository, shared data folder)."""
    if urdf is None:
        return bh280_urdf_path()
    try:
        return resolve(urdf, what="hand URDF")
    except FileNotFoundError as exc:
        raise FileNotFoundError(
            f"{exc}; set hand.urdf to an existing file, or FINGAN_SHARED to the shared data folder"
        ) from None


def _farthest_point_subsample(pts: np.ndarray, k: int) -> np.ndarray:
    """Indices of k points chosen by greedy farthest-point sampling (deterministic start at index 0)."""
    k = min(k, len(pts))
    idx = np.zeros(k, dtype=np.int64)
    d = np.full(len(pts), np.inf)
    cur = 0
    for i in range(k):
        idx[i] = cur
        d = np.minimum(d, ((pts - pts[cur]) ** 2).sum(1))
        cur = int(d.argmax())
    return idx


def _allocate(weights: np.ndarray, total: int, multiple: int, minimum: int) -> np.ndarray:
    """Split `total` samples over groups proportionally to `weights`, each a multiple of `multiple`."""
    raw = weights / weights.sum() * total
    n = np.maximum(minimum, np.round(raw / multiple).astype(int) * multiple)
    return n


def sample_surface(mesh: trimesh.Trimesh, n: int, seed: int, oversample: int = 8):
    """n well-spread surface samples of a mesh: uniform random candidates thinned by farthest-point
    sampling. Returns points (n, 3), outward face normals (n, 3)."""
    cand, face = trimesh.sample.sample_surface(mesh, n * oversample, seed=seed)
    keep = _farthest_point_subsample(np.asarray(cand), n)
    return np.asarray(cand)[keep], np.asarray(mesh.face_normals)[face[keep]]


def sample_interior(mesh: trimesh.Trimesh, n: int) -> np.ndarray:
    """About n points on a regular grid (cell centres) inside a watertight mesh -> (m, 3), m >= 1.

    A grid is deterministic and covers the volume evenly; the spacing is chosen so that m ~ n.
    """
    vol = float(mesh.volume)
    lo, hi = mesh.bounds
    h = (vol / max(n, 1)) ** (1.0 / 3.0)
    for _ in range(6):  # adjust the spacing until the count is within ~15 % of the target
        axes = [np.arange(lo[i] + h / 2, hi[i], h) for i in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        inside = grid[inside_mesh(mesh.vertices, mesh.faces, grid)] if len(grid) else grid
        m = len(inside)
        if m and abs(m - n) <= 0.15 * n:
            break
        h *= (max(m, 1) / n) ** (1.0 / 3.0)
    if len(inside) == 0:
        inside = np.asarray(mesh.center_mass)[None]
    return inside


# Feature samples (`HandModel.feature_points`): the link solids' vertices and points this far apart (m)
# along their sharp edges (dihedral angle above FEATURE_ANGLE). Area samples ~5 mm apart miss the
# corners and rims of the links, where a hand pressed onto an object reaches deepest into it.
FEATURE_SPACING = 2.5e-3
FEATURE_ANGLE = np.radians(20.0)


def sample_feature_edges(mesh: trimesh.Trimesh, spacing: float = FEATURE_SPACING) -> np.ndarray:
    """(F, 3): the vertices of `mesh` and points every <= `spacing` m along its sharp edges (the
    edges whose two faces meet at more than FEATURE_ANGLE), in the mesh's frame."""
    edges = mesh.face_adjacency_edges[mesh.face_adjacency_angles > FEATURE_ANGLE]
    a, b = mesh.vertices[edges[:, 0]], mesh.vertices[edges[:, 1]]
    n = np.ceil(np.linalg.norm(b - a, axis=1) / float(spacing)).astype(int)  # segments per edge
    inner = np.maximum(n - 1, 0)  # points strictly between the two end vertices
    e = np.repeat(np.arange(len(edges)), inner)
    k = np.arange(len(e)) - np.repeat(np.cumsum(inner) - inner, inner) + 1
    pts = a[e] + (k / n[e])[:, None] * (b - a)[e]
    return np.concatenate([np.asarray(mesh.vertices, dtype=np.float64), pts])


@functools.lru_cache(maxsize=8)
def _geometry(
    urdf_path: str,
    link_names: tuple[str, ...] | None,
    solid_source: str,
    surface_source: str,
    n_surface: int,
    n_interior: int,
    chunk: int,
    seed: int,
):
    """Per-link meshes and samples (numpy, link frames); cached per process (building is ~1 s)."""
    solid_parts = link_geometry(urdf_path, solid_source, convex_meshes=True)
    if not solid_parts:
        raise ValueError(f"URDF {urdf_path} has no {solid_source} geometry: set hand.solid_source")
    names = list(link_names) if link_names else list(solid_parts)
    missing = [n for n in names if n not in solid_parts]
    if missing:
        raise ValueError(f"links {missing} have no {solid_source} geometry in {urdf_path}")
    solids = {n: union_meshes(solid_parts[n]) for n in names}
    if surface_source == solid_source:
        surf_meshes = solids
    else:
        vis = link_geometry(urdf_path, surface_source, convex_meshes=False)
        surf_meshes = {n: trimesh.util.concatenate(vis[n]) if n in vis else solids[n] for n in names}
    areas = np.array([surf_meshes[n].area for n in names])
    vols = np.array([solids[n].volume for n in names])
    n_s = _allocate(areas, n_surface, chunk, 2 * chunk)
    n_i = np.maximum(8, np.round(vols / vols.sum() * n_interior).astype(int))
    sp, sn, sa, sl, ip, iv, il, fp, fl = [], [], [], [], [], [], [], [], []
    for li, name in enumerate(names):
        p, nrm = sample_surface(surf_meshes[name], int(n_s[li]), seed=seed + li)
        sp.append(p)
        sn.append(nrm)
        sl.append(np.full(len(p), li))
        sa.append(np.full(len(p), surf_meshes[name].area / len(p)))
        q = sample_interior(solids[name], int(n_i[li]))
        ip.append(q)
        il.append(np.full(len(q), li))
        iv.append(np.full(len(q), solids[name].volume / len(q)))
        f = sample_feature_edges(solids[name])
        fp.append(f)
        fl.append(np.full(len(f), li))
    cat = np.concatenate
    return (
        names,
        solids,
        surf_meshes,
        cat(sp),
        cat(sn),
        cat(sa),
        cat(sl),
        cat(ip),
        cat(iv),
        cat(il),
        cat(fp),
        cat(fl),
    )


def _transform_grouped(
    T: Tensor, pts: Tensor, slices: Sequence[tuple[int, int, int]], rotate_only=False
) -> Tensor:
    """Apply per-link transforms to link-sorted points.

    T (B, L, 4, 4); pts (N, 3) sorted by link; slices [(link, start, stop)] -> (B, N, 3).

    One GEMM per link: (n_l, 4) homogeneous points times the stacked (4, B*3) transforms.  The result
    is computed point-major, (N, B, 3), and returned as its (B, N, 3) transpose: a strided view, as
    writing a batch-major copy costs more than the FK and the transform together (use `.reshape`, not
    `.view`, or `.contiguous()` where a flat layout is needed).
    """
    B, L = T.shape[:2]
    M = T[:, :, :3, :3] if rotate_only else T[:, :, :3, :]  # (B, L, 3, k)
    M = M.permute(1, 3, 0, 2).reshape(L, M.shape[-1], B * 3)  # (L, k, B*3)
    if not rotate_only:
        pts = torch.cat([pts, torch.ones_like(pts[:, :1])], dim=1)
    outs = [pts[a:b] @ M[li] for li, a, b in slices]  # (n_l, B*3) each
    out = outs[0] if len(outs) == 1 else torch.cat(outs, dim=0)
    return out.view(-1, B, 3).transpose(0, 1)


class HandModel:
    """A hand with batched FK and per-link geometry samples (see module docstring for shapes)."""

    def __init__(self, cfg: Mapping, device=None, dtype=torch.float32):
        self.cfg = cfg = _to_plain(cfg)
        s = settings(HandConfig, cfg)
        self.name = s.name
        self.dtype = dtype
        self.device = torch.device(device or "cpu")
        self.urdf_path = resolve_urdf(s.urdf)
        self.chain = build_chain(self.urdf_path, dtype=dtype, device=self.device)
        self.base_link = s.base_link

        # ---- joints ------------------------------------------------------------------------
        self.joint_names = list(s.joint_names)
        self.dof = len(self.joint_names)
        kw = dict(dtype=dtype, device=self.device)
        self.joint_lower = torch.tensor(s.joint_lower, **kw)
        self.joint_upper = torch.tensor(s.joint_upper, **kw)
        if self.joint_lower.shape != (self.dof,) or self.joint_upper.shape != (self.dof,):
            raise ValueError(
                f"hand.joint_lower/joint_upper must have {self.dof} entries (one per joint_names)"
            )
        urdf_joints = self.chain.get_joint_parameter_names()
        A = torch.zeros(len(urdf_joints), self.dof, dtype=torch.float64)
        off = torch.zeros(len(urdf_joints), dtype=torch.float64)
        for entry in s.joint_map:
            jname, qi, mult = entry[0], int(entry[1]), float(entry[2])
            if jname not in urdf_joints:
                raise ValueError(
                    f"hand.joint_map names {jname!r}, which is not a movable joint of "
                    f"{self.urdf_path.name} (joints: {urdf_joints})"
                )
            if not 0 <= qi < self.dof:
                raise ValueError(f"hand.joint_map entry {entry}: q index must be in [0, {self.dof})")
            A[urdf_joints.index(jname), qi] = mult
            off[urdf_joints.index(jname)] = float(entry[3]) if len(entry) > 3 else 0.0
        self.urdf_joint_names = urdf_joints
        self.joint_map_matrix = A.to(**kw)  # (J, dof): urdf joint values = q @ A^T + offset
        self.joint_map_offset = off.to(**kw)  # (J,)

        # ---- geometry ----------------------------------------------------------------------
        solid_source = s.solid_source
        surface_source = s.surface_source or solid_source
        geo = _geometry(
            str(self.urdf_path),
            tuple(s.links) if s.links else None,
            solid_source,
            surface_source,
            s.n_surface_points,
            s.n_interior_points,
            s.surface_chunk,
            s.seed,
        )
        names, solids, surf_meshes, sp, sn, sa, sl, ip, iv, il, fp, fl = geo
        self.link_names = list(names)
        self.link_meshes: dict[str, trimesh.Trimesh] = {n: solids[n] for n in names}
        self.surface_meshes: dict[str, trimesh.Trimesh] = {n: surf_meshes[n] for n in names}
        frame_names = self.chain.get_frame_names(exclude_fixed=False)
        for n in names + [self.base_link]:
            if n not in frame_names:
                raise ValueError(f"link {n!r} is not a frame of {self.urdf_path.name}")
        self._frame_names = frame_names
        self._all_frame_idx = torch.tensor([self.chain.frame_to_idx[n] for n in frame_names])
        self._link_frame_idx = torch.tensor([self.chain.frame_to_idx[n] for n in names])
        t = lambda a: torch.as_tensor(np.asarray(a), dtype=dtype, device=self.device)  # noqa: E731
        self._surf_local = t(sp)
        self._surf_normal_local = t(sn)
        self.surface_area = t(sa)
        self.surface_link = torch.as_tensor(sl, dtype=torch.long, device=self.device)
        self._int_local = t(ip)
        self.interior_volume = t(iv)
        self.interior_link = torch.as_tensor(il, dtype=torch.long, device=self.device)
        self._feat_local = t(fp)
        self.feature_link = torch.as_tensor(fl, dtype=torch.long, device=self.device)
        self._surf_slices = self._slices(sl)
        self._int_slices = self._slices(il)
        self._feat_slices = self._slices(fl)
        # surface, interior and feature samples together, link-sorted: what the penetration depth
        # looks up in the object's field (one grouped transform instead of three)
        dl = np.concatenate([sl, il, fl])
        order = np.argsort(dl, kind="stable")
        self._solid_local = torch.cat([self._surf_local, self._int_local, self._feat_local])[
            torch.as_tensor(order)
        ]
        self.solid_sample_link = torch.as_tensor(dl[order], dtype=torch.long, device=self.device)
        self._solid_slices = self._slices(dl[order])

        self.palm_center_local = t(s.palm_center)
        a = t(s.approach)
        self.approach_local = a / a.norm()

        # ---- fingers, fingertips, virtual contacts ----------------------------------------------
        self._fingers_cfg = [dataclasses.asdict(f) for f in s.fingers]
        self._build_virtual_contacts(s.virtual_contacts)
        self.fingers: list[Finger] = []
        tips = []
        tip_cfg = s.fingertip
        for f in self._fingers_cfg:
            f = dict(f)
            kn = f.get("knuckle")
            links = tuple(x for x in (kn, f["proximal"], f["distal"]) if x)
            idx = lambda ls: [self.link_names.index(x) for x in ls]  # noqa: E731
            lm = lambda lab, ls: torch.isin(lab, torch.tensor(idx(ls), device=self.device))  # noqa: E731
            self.fingers.append(
                Finger(
                    name=str(f["name"]),
                    proximal_q=int(f["proximal_q"]),
                    distal_q=int(f["distal_q"]),
                    knuckle_link=kn,
                    proximal_link=f["proximal"],
                    distal_link=f["distal"],
                    links=links,
                    surface_mask=lm(self.surface_link, links),
                    surface_mask_proximal=lm(self.surface_link, (f["proximal"], f["distal"])),
                    surface_mask_distal=lm(self.surface_link, (f["distal"],)),
                    interior_mask=lm(self.interior_link, links),
                    interior_mask_proximal=lm(self.interior_link, (f["proximal"], f["distal"])),
                    interior_mask_distal=lm(self.interior_link, (f["distal"],)),
                    contact_mask=lm(self.virtual_contact_link, links),
                )
            )
            tips.append(self._fingertip_local(f["distal"], tip_cfg))
        self._tip_local = torch.stack(tips)  # (F, 3) in distal frames
        # the finger joints (proximal and distal of every finger), indices into q
        self.finger_joints = [i for f in self.fingers for i in (f.proximal_q, f.distal_q)]
        self._tip_link = [self.link_names.index(f.distal_link) for f in self.fingers]

    # ---- construction helpers -----------------------------------------------------------------
    @staticmethod
    def _slices(labels: np.ndarray) -> list[tuple[int, int, int]]:
        out, start = [], 0
        for li in range(int(labels.max()) + 1 if len(labels) else 0):
            n = int((labels == li).sum())
            if np.any(labels[start : start + n] != li):
                raise AssertionError("samples must be sorted by link")
            if n:
                out.append((li, start, start + n))
            start += n
        return out

    def _fingertip_local(self, distal: str, tip_cfg) -> Tensor:
        """Fingertip in the distal link frame: `hand.fingertip` if given, else the point of the distal
        solid farthest from the distal joint axis' origin in the joint plane, at the link's mid height."""
        if tip_cfg is not None:
            return torch.tensor(tip_cfg, dtype=self.dtype, device=self.device)
        v = np.asarray(self.link_meshes[distal].vertices)
        i = np.linalg.norm(v[:, :2], axis=1).argmax()
        lo, hi = self.link_meshes[distal].bounds
        return torch.tensor([v[i, 0], v[i, 1], (lo[2] + hi[2]) / 2], dtype=self.dtype, device=self.device)

    def _build_virtual_contacts(self, spec: Mapping) -> None:
        """Virtual contacts from rays: each spec row [x, y, z, dx, dy, dz] (link frame) is cast from
        (x, y, z) + 0.2 (dx, dy, dz) back along -(dx, dy, dz); the first hit on the link solid is the
        contact, its face normal the contact normal (pointing out of the grasping surface).

        `spec` maps a link name, or a role `palm` / `proximal` / `distal` (applied to every finger's
        link of that role), to its rows."""
        spec = _to_plain(spec) or {}
        fingers = [dict(f) for f in self._fingers_cfg]
        targets: list[tuple[str, list]] = []
        for key, rows in spec.items():
            if key == "palm":
                targets.append((self.base_link, rows))
            elif key in ("proximal", "distal", "knuckle"):
                targets += [(f[key], rows) for f in fingers if f.get(key)]
            else:
                targets.append((key, rows))
        pts, nrm, lab = [], [], []
        for link, rows in targets:
            if link not in self.link_meshes:
                raise ValueError(f"virtual contact link {link!r} has no geometry")
            mesh = self.link_meshes[link]
            rows = np.asarray(rows, dtype=float).reshape(-1, 6)
            d = rows[:, 3:] / np.linalg.norm(rows[:, 3:], axis=1, keepdims=True)
            origins = rows[:, :3] + 0.2 * d
            loc, ray_idx, tri = mesh.ray.intersects_location(origins, -d, multiple_hits=False)
            if len(set(ray_idx.tolist())) != len(rows):
                raise ValueError(
                    f"a virtual contact ray of link {link!r} misses the link: check hand.virtual_contacts"
                )
            order = np.argsort(ray_idx)
            pts.append(loc[order])
            nrm.append(mesh.face_normals[tri[order]])
            lab.append(np.full(len(rows), self.link_names.index(link)))
        if pts:
            P, Nn, Lb = np.concatenate(pts), np.concatenate(nrm), np.concatenate(lab)
            o = np.argsort(Lb, kind="stable")  # link-sorted, for the grouped transform
            P, Nn, Lb = P[o], Nn[o], Lb[o]
        else:
            P, Nn, Lb = np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
        self._vc_local = torch.as_tensor(P, dtype=self.dtype, device=self.device)
        self._vc_normal_local = torch.as_tensor(Nn, dtype=self.dtype, device=self.device)
        self.virtual_contact_link = torch.as_tensor(Lb, dtype=torch.long, device=self.device)
        self._vc_slices = self._slices(Lb) if len(Lb) else []

    # ---- joints ---------------------------------------------------------------------------------
    def clamp_joints(self, q: Tensor) -> Tensor:
        """q (..., dof) -> q clamped into [joint_lower, joint_upper] (gradient passes inside the limits)."""
        return torch.maximum(torch.minimum(q, self.joint_upper), self.joint_lower)

    def open_fingers(self, q: Tensor) -> Tensor:
        """q (B, dof) -> the open hand of those grasps (B, dof): the spread kept, every finger joint
        at its lower limit (how a hand arrives before it closes), within the limits."""
        out = self.clamp_joints(q.to(self.dtype)).clone()
        out[:, self.finger_joints] = self.joint_lower[self.finger_joints]
        return out

    def urdf_joint_values(self, q: Tensor) -> Tensor:
        """q (B, dof) -> the URDF's joint values (B, J) in `urdf_joint_names` order via the joint map."""
        return q @ self.joint_map_matrix.T + self.joint_map_offset

    # ---- kinematics -----------------------------------------------------------------------------
    def pose_matrix(self, pose: Pose) -> Tensor:
        """(B, 4, 4), or (t (B, 3), r (B, 3) axis-angle), or (B, 6) [t, r] -> (B, 4, 4)."""
        if isinstance(pose, (tuple, list)):
            return pose_matrix(pose[0], pose[1])
        if pose.shape[-1] == 6 and pose.dim() == 2:
            return pose_matrix(pose[:, :3], pose[:, 3:])
        if pose.shape[-2:] != (4, 4):
            raise ValueError(f"pose must be (B, 4, 4), (t, r) or (B, 6); got shape {tuple(pose.shape)}")
        return pose

    def _frames_local(self, q: Tensor) -> Tensor:
        """All chain frames in the palm (base) frame: (F, B, 4, 4), pytorch-kinematics order."""
        if q.dim() != 2 or q.shape[-1] != self.dof:
            raise ValueError(f"q must be (B, {self.dof}); got {tuple(q.shape)}")
        return self.chain.forward_kinematics_tensor(self.urdf_joint_values(q))

    def link_transforms_local(self, q: Tensor) -> Tensor:
        """q (B, dof) -> T_palm_link (B, L, 4, 4) for `link_names`."""
        return self._frames_local(q)[self._link_frame_idx].transpose(0, 1)

    def link_transforms(self, pose: Pose, q: Tensor) -> Tensor:
        """T_object_link (B, L, 4, 4) for `link_names`: pose (B,4,4) or (t, r), q (B, dof)."""
        return self.pose_matrix(pose)[:, None] @ self.link_transforms_local(q)

    def forward_kinematics(self, pose: Pose, q: Tensor) -> dict[str, Tensor]:
        """dict frame name -> T_object_frame (B, 4, 4) for every frame of the URDF."""
        T = self.pose_matrix(pose)
        F = self._frames_local(q)
        return {n: T @ F[i] for n, i in zip(self._frame_names, self._all_frame_idx.tolist())}

    # ---- geometry -------------------------------------------------------------------------------
    def surface_points(self, pose: Pose, q: Tensor) -> tuple[Tensor, Tensor]:
        """Surface samples in the object frame: points (B, N, 3) m, outward unit normals (B, N, 3).

        Per-sample area weights are `surface_area` (N,) m^2, link indices `surface_link` (N,)."""
        T = self.link_transforms(pose, q)
        return (
            _transform_grouped(T, self._surf_local, self._surf_slices),
            _transform_grouped(T, self._surf_normal_local, self._surf_slices, rotate_only=True),
        )

    def surface_positions(self, pose: Pose, q: Tensor, T_links: Tensor | None = None) -> Tensor:
        """Surface sample positions only, (B, N, 3) m (half the work of `surface_points`);
        T_links (B, L, 4, 4) from `link_transforms(pose, q)` saves a caller that has them the FK."""
        T = self.link_transforms(pose, q) if T_links is None else T_links
        return _transform_grouped(T, self._surf_local, self._surf_slices)

    def interior_points(self, pose: Pose, q: Tensor) -> Tensor:
        """Interior samples (B, M, 3) m; `interior_volume` (M,) m^3 each (sums to each link's volume)."""
        return _transform_grouped(self.link_transforms(pose, q), self._int_local, self._int_slices)

    def feature_points(self, pose: Pose, q: Tensor, T_links: Tensor | None = None) -> Tensor:
        """Feature samples (B, F, 3) m: the link solids' vertices and their sharp edges every
        FEATURE_SPACING (`sample_feature_edges`); links `feature_link` (F,). T_links as in
        `surface_positions`."""
        T = self.link_transforms(pose, q) if T_links is None else T_links
        return _transform_grouped(T, self._feat_local, self._feat_slices)

    def solid_samples(self, T_links: Tensor) -> Tensor:
        """Every sample of the link solids (B, N+M+F, 3) m: the surface, interior and feature
        samples, link-sorted (links `solid_sample_link`), placed by T_links (B, L, 4, 4)
        (`link_transforms`), so that a caller with the transforms pays no second FK."""
        return _transform_grouped(T_links, self._solid_local, self._solid_slices)

    def virtual_contacts(self, pose: Pose, q: Tensor) -> tuple[Tensor, Tensor]:
        """GraspIt-style virtual contacts on the grasping faces: points (B, V, 3), outward normals (B, V, 3);
        their links are `virtual_contact_link` (V,)."""
        T = self.link_transforms(pose, q)
        return (
            _transform_grouped(T, self._vc_local, self._vc_slices),
            _transform_grouped(T, self._vc_normal_local, self._vc_slices, rotate_only=True),
        )

    def approach_direction(self, pose: Pose) -> Tensor:
        """Palm normal (approach direction) in the object frame (B, 3), unit."""
        return self.pose_matrix(pose)[:, :3, :3] @ self.approach_local

    def palm_center(self, pose: Pose) -> Tensor:
        """Centre of the palm surface in the object frame (B, 3) m."""
        T = self.pose_matrix(pose)
        return T[:, :3, :3] @ self.palm_center_local + T[:, :3, 3]

    def fingertips(self, pose: Pose, q: Tensor) -> Tensor:
        """Fingertip points (B, F=3, 3) m in finger order (`fingers`)."""
        T = self.link_transforms(pose, q)[:, self._tip_link]  # (B, F, 4, 4)
        return (T[..., :3, :3] @ self._tip_local[..., None]).squeeze(-1) + T[..., :3, 3]

    def link_masks(self) -> dict[str, Tensor]:
        """Per link, the boolean mask (N,) of its surface samples."""
        return {n: self.surface_link == i for i, n in enumerate(self.link_names)}

    @property
    def total_volume(self) -> float:
        return float(sum(m.volume for m in self.link_meshes.values()))

    def __repr__(self) -> str:
        return (
            f"HandModel({self.name!r}, urdf={self.urdf_path.name}, dof={self.dof}, links={len(self.link_names)}, "
            f"surface={len(self.surface_area)}, interior={len(self.interior_volume)}, "
            f"contacts={len(self.virtual_contact_link)}, dtype={self.dtype})"
        )


def hand_config(name: str):
    """The composed `conf/hand/<name>.yaml` (its defaults list applied: bh280_reference inherits bh280)."""
    if not (CONF_DIR / "hand" / f"{name}.yaml").exists():
        raise FileNotFoundError(
            f"no hand config {CONF_DIR / 'hand' / f'{name}.yaml'}; available: "
            f"{sorted(p.stem for p in (CONF_DIR / 'hand').glob('*.yaml'))}"
        )
    return group_config("hand", name)


def load_hand(cfg_hand: Mapping | str, device=None, dtype=torch.float32) -> HandModel:
    """Build the HandModel of a hand config (`cfg.hand`), or of `conf/hand/<name>.yaml` when given a name."""
    if isinstance(cfg_hand, str):
        cfg_hand = hand_config(cfg_hand)
    return HandModel(cfg_hand, device=device, dtype=dtype)


def hand_description_sha256(cfg_hand: Mapping) -> str:
    """Hex sha256 of everything a hand is built from: its config, its URDF file's bytes and those
    of every mesh file the URDF names (in document order), so an edited URDF or link mesh changes it
    although the config does not (the generated-dataset cache key, docs/conventions.md)."""
    plain = dict(_to_plain(cfg_hand))
    h = hashlib.sha256(json.dumps(plain, sort_keys=True, default=str).encode())
    urdf = resolve_urdf(plain.get("urdf"))
    text = urdf.read_bytes()
    h.update(text)
    for el in ET.fromstring(clean_urdf_text(text.decode())).iter("mesh"):
        if el.get("filename"):
            h.update(resolve_mesh_path(el.get("filename"), urdf.parent).read_bytes())
    return h.hexdigest()


_HANDS: dict[str, HandModel] = {}


def cached_hand(cfg_hand: Any) -> HandModel:
    """`load_hand(cfg_hand)`, one instance per distinct config in this process: the grasp analysis
    caches its per-hand geometry (finger sweep samples, contact samples, cell tables) by hand
    instance, so reusing it saves seconds per run in sweeps and tests."""
    plain = OmegaConf.to_container(cfg_hand, resolve=True) if isinstance(cfg_hand, DictConfig) else cfg_hand
    key = json.dumps(plain, sort_keys=True, default=str)
    if key not in _HANDS:
        _HANDS[key] = load_hand(cfg_hand)
    return _HANDS[key]
