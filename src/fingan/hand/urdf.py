"""Reading URDF files: tolerant text clean-up, per-link geometry as trimesh, kinematic chains.

The reference URDF carries `<drake:declare_convex/>` tags without a namespace declaration, which a
strict XML parser rejects; `clean_urdf_text` removes every prefixed (namespaced) tag first.
"""

from __future__ import annotations

import contextlib
import io
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytorch_kinematics as pk
import torch
import trimesh

_PREFIXED_TAG = re.compile(r"<\s*/?\s*[A-Za-z_][\w.-]*:[^>]*>")


def clean_urdf_text(text: str) -> str:
    """Drop namespaced tags such as `<drake:declare_convex/>` (open, close or empty) from URDF text."""
    return _PREFIXED_TAG.sub("", text)


def rpy_matrix(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes X, Y, Z) -> (3, 3) rotation R = Rz(y) Ry(p) Rx(r)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def origin_matrix(xyz, rpy) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy_matrix(rpy)
    T[:3, 3] = [float(v) for v in xyz]
    return T


def part_mesh(
    kind: str, xyz, rpy, *, size=None, radius=None, length=None, sections: int = 48
) -> trimesh.Trimesh:
    """A watertight primitive ('box', 'cylinder', 'sphere') placed by URDF origin (xyz, rpy)."""
    if kind == "box":
        m = trimesh.creation.box(extents=[float(s) for s in size])
    elif kind == "cylinder":
        m = trimesh.creation.cylinder(radius=float(radius), height=float(length), sections=sections)
    elif kind == "sphere":
        m = trimesh.creation.icosphere(subdivisions=3, radius=float(radius))
    else:
        raise ValueError(f"unknown primitive {kind!r}")
    m.apply_transform(origin_matrix(xyz, rpy))
    return m


def union_meshes(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """Watertight boolean union (manifold3d) of watertight parts; a single part is returned as is."""
    meshes = [m for m in meshes if len(m.faces)]
    if not meshes:
        raise ValueError("no geometry to union")
    if len(meshes) == 1:
        return meshes[0].copy()
    out = trimesh.boolean.union(meshes, engine="manifold")
    if not out.is_watertight:
        raise RuntimeError("manifold union produced a non-watertight link mesh")
    return out


def resolve_mesh_path(filename: str, urdf_dir: Path) -> Path:
    """Resolve a URDF mesh filename: relative to the URDF, absolute, or `package://pkg/rel`.

    For `package://pkg/rel` the URDF's folder and its parents are tried (`<dir>/rel`,
    `<dir>/pkg/rel`), which covers the usual ROS package layouts without a ROS install.
    """
    if filename.startswith("file://"):
        filename = filename[len("file://") :]
    if filename.startswith("package://"):
        pkg, _, rel = filename[len("package://") :].partition("/")
        for d in [urdf_dir, *urdf_dir.parents]:
            for cand in (d / rel, d / pkg / rel):
                if cand.exists():
                    return cand
        raise FileNotFoundError(
            f"cannot resolve {filename!r} from {urdf_dir}: put the package beside the URDF"
        )
    p = Path(filename)
    p = p if p.is_absolute() else urdf_dir / p
    if not p.exists():
        raise FileNotFoundError(f"URDF mesh {filename!r} not found at {p}")
    return p


def _load_mesh_file(path: Path, scale) -> trimesh.Trimesh:
    m = trimesh.load(str(path), force="mesh", process=True)
    if scale is not None:
        m.apply_scale(np.asarray(scale, dtype=float))
    return m


def link_geometry(
    urdf_path: str | Path, tag: str = "collision", *, convex_meshes: bool = True
) -> dict[str, list[trimesh.Trimesh]]:
    """Per link, the list of geometry elements `tag` ('collision' or 'visual') as meshes in the link frame.

    With `convex_meshes`, mesh elements are replaced by their convex hulls (how Drake and PyBullet
    treat collision meshes), which makes them watertight.
    """
    urdf_path = Path(urdf_path)
    root = ET.fromstring(clean_urdf_text(urdf_path.read_text()))
    out: dict[str, list[trimesh.Trimesh]] = {}
    for link in root.findall("link"):
        parts = []
        for el in link.findall(tag):
            o = el.find("origin")
            xyz = o.get("xyz", "0 0 0").split() if o is not None else [0, 0, 0]
            rpy = o.get("rpy", "0 0 0").split() if o is not None else [0, 0, 0]
            g = el.find("geometry")
            if g is None or len(g) == 0:
                continue
            g = g[0]
            if g.tag == "box":
                m = part_mesh("box", xyz, rpy, size=g.get("size").split())
            elif g.tag == "cylinder":
                m = part_mesh("cylinder", xyz, rpy, radius=g.get("radius"), length=g.get("length"))
            elif g.tag == "sphere":
                m = part_mesh("sphere", xyz, rpy, radius=g.get("radius"))
            elif g.tag == "mesh":
                scale = [float(s) for s in g.get("scale").split()] if g.get("scale") else None
                m = _load_mesh_file(resolve_mesh_path(g.get("filename"), urdf_path.parent), scale)
                if convex_meshes:
                    m = m.convex_hull
                m.apply_transform(origin_matrix(xyz, rpy))
            else:
                continue
            parts.append(m)
        if parts:
            out[link.get("name")] = parts
    return out


def build_chain(urdf_path: str | Path, dtype=None, device=None):
    """pytorch-kinematics chain of the URDF (namespaced tags stripped, parser chatter silenced)."""
    text = clean_urdf_text(Path(urdf_path).read_text())
    # urdf_parser_py prints every unknown tag (transmissions, colours) to stderr; they are harmless.
    with contextlib.redirect_stderr(io.StringIO()):
        chain = pk.build_chain_from_urdf(text)
    return chain.to(dtype=dtype or torch.float32, device=device or "cpu")
