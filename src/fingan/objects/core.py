"""`GraspObject` and `load_object`: one object as every later stage sees it."""

from __future__ import annotations

import functools
import logging
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import trimesh

from .mesh import (
    DEFAULT_EXTENT_RANGE,
    MIN_VOLUME,
    ObjectLoadError,
    make_watertight,
    read_mesh_arrays,
    resolve_units,
)
from .sdf import SDFGrid, SDFSettings, get_sdf

log = logging.getLogger(__name__)


@dataclass
class GraspObject:
    """An object ready for grasping, everything in metres in the object (mesh) frame.

    name, dataset, path (source file or a `primitives://` id); mesh: watertight trimesh;
    center_of_mass (3,) float32 torch (uniform density); max_radius: largest COM-to-vertex
    distance (m); volume (m^3); surface_points / surface_normals (S, 3) float32 torch, uniform
    area samples with outward face normals; sdf: SDFGrid; info: units, scale, extents, repair.
    """

    name: str
    dataset: str
    path: str
    mesh: Any
    center_of_mass: torch.Tensor
    max_radius: float
    volume: float
    surface_points: torch.Tensor
    surface_normals: torch.Tensor
    sdf: SDFGrid
    mass: float = float("nan")  # kg (info["mass_source"]: "measured" or "density")
    info: dict[str, Any] = field(default_factory=dict)

    @functools.cached_property
    def depth_points(self) -> torch.Tensor:
        """(S + V, 3) float32: the surface samples and the mesh's vertices, the object side of the
        penetration depth (`fingan.grasp.penetration`): uniform area samples miss rims and edges,
        where an object reaches deepest into a hand pressed onto it; the vertices trace them."""
        v = torch.as_tensor(
            np.asarray(self.mesh.vertices), dtype=torch.float32, device=self.surface_points.device
        )
        return torch.cat([self.surface_points, v])

    @property
    def extents(self) -> np.ndarray:
        """(3,) bounding-box size, metres."""
        return np.asarray(self.mesh.extents, dtype=np.float64)

    def signed_distance(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """`self.sdf.query(points)`: (distance (...), gradient (..., 3)), negative inside."""
        return self.sdf.query(points)

    def to(self, device: str | torch.device) -> "GraspObject":
        """Move the torch fields (and warm the SDF tensors) to `device`, in place; returns self."""
        self.center_of_mass = self.center_of_mass.to(device)
        self.surface_points = self.surface_points.to(device)
        self.surface_normals = self.surface_normals.to(device)
        self.__dict__.pop("depth_points", None)
        self.sdf.to(device)
        return self

    def __repr__(self) -> str:
        ext = np.round(self.extents, 3).tolist()
        return (
            f"GraspObject({self.dataset}/{self.name}, extents={ext} m, "
            f"faces={len(self.mesh.faces)}, repair={self.info.get('repair_method')})"
        )


DEFAULT_DENSITY = 500.0  # kg/m^3 (= fingan.schemas.DatasetConfig.density)


def object_mass(
    volume: float, mass: float | None, density: float, label: str = "object"
) -> tuple[float, str]:
    """(mass kg, source): a measured `mass` as it is ("measured"), else `density` x `volume`
    ("density"). A mass or density that is not a positive finite number is refused."""
    if mass is not None:
        m = float(mass)
        if not np.isfinite(m) or m <= 0:
            raise ObjectLoadError(f"{label}: mass {mass!r} kg is not a positive number; fix dataset.masses")
        return m, "measured"
    rho = float(density)
    if not np.isfinite(rho) or rho <= 0:
        raise ObjectLoadError(
            f"{label}: density {density!r} kg/m^3 is not a positive number; fix dataset.density"
        )
    return rho * float(volume), "density"


def build_object(
    vertices: np.ndarray,
    faces: np.ndarray,
    *,
    name: str,
    dataset: str = "custom",
    path: str = "",
    units: str = "auto",
    scale: float = 1.0,
    sdf: SDFSettings | dict | None = None,
    surface_samples: int = 2048,
    sample_seed: int = 0,
    cache: bool = True,
    cache_dir: str | os.PathLike | None = None,
    remesh_pitch: float = 0.002,
    allow_remesh: bool = True,
    extent_range: tuple[float, float] | None = DEFAULT_EXTENT_RANGE,
    mass: float | None = None,
    density: float = DEFAULT_DENSITY,
) -> GraspObject:
    """A GraspObject from raw vertex/face arrays (any units; see `load_object`). `mass` (kg), when
    known (a measured mass), else `density` (kg/m^3) x the repaired mesh's volume."""
    label = path or name
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0 or len(faces) == 0:
        raise ObjectLoadError(f"{label}: no vertices or faces")
    if not np.isfinite(vertices).all():
        bad = int((~np.isfinite(vertices)).any(1).sum())
        raise ObjectLoadError(f"{label}: {bad} vertices are NaN/inf")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ObjectLoadError(f"{label}: face indices out of range")
    factor, unit = resolve_units(vertices, units, scale, label, extent_range)
    raw_ext = (vertices.max(0) - vertices.min(0)) * factor
    if float(raw_ext.max()) <= 0:
        raise ObjectLoadError(f"{label}: zero extent (all vertices coincide)")
    mesh, rep = make_watertight(
        vertices * factor, faces, remesh_pitch=remesh_pitch, allow_remesh=allow_remesh, label=label
    )
    volume = float(mesh.volume)
    if not np.isfinite(volume) or volume < MIN_VOLUME:
        raise ObjectLoadError(f"{label}: zero volume ({volume:.3g} m^3) after repair")
    mass_kg, mass_source = object_mass(volume, mass, density, label)
    com = np.asarray(mesh.center_mass, dtype=np.float64)
    max_radius = float(np.linalg.norm(mesh.vertices - com, axis=1).max())

    pts, fid = trimesh.sample.sample_surface(mesh, int(surface_samples), seed=int(sample_seed))
    nrm = mesh.face_normals[fid]
    settings = sdf if isinstance(sdf, SDFSettings) else SDFSettings.from_cfg(sdf)
    grid = get_sdf(mesh.vertices, mesh.faces, settings, cache_dir=cache_dir, use_cache=cache, label=label)
    info = {
        "units": unit,
        "unit_factor": factor,
        "scale": scale,
        "extents": [float(x) for x in mesh.extents],
        "faces_in": int(len(faces)),
        "faces": int(len(mesh.faces)),
        "vertices_in": int(len(vertices)),
        "vertices": int(len(mesh.vertices)),
        "watertight_before": rep.watertight_before,
        "watertight_after": rep.watertight_after,
        "repair_method": rep.method,
        "repair_steps": list(rep.steps),
        "sdf_shape": list(grid.shape),
        "sdf_pitch": grid.pitch,
        "sdf_cache": grid.build_info.get("cache"),
        "sdf_build_s": grid.build_info.get("time_total_s"),
        "mass_source": mass_source,
    }
    return GraspObject(
        name=name,
        dataset=dataset,
        path=str(path),
        mesh=mesh,
        center_of_mass=torch.tensor(com, dtype=torch.float32),
        max_radius=max_radius,
        volume=volume,
        surface_points=torch.tensor(pts, dtype=torch.float32),
        surface_normals=torch.tensor(nrm, dtype=torch.float32),
        sdf=grid,
        mass=mass_kg,
        info=info,
    )


def load_object(
    path: str | os.PathLike,
    *,
    name: str | None = None,
    dataset: str = "custom",
    units: str = "auto",
    scale: float = 1.0,
    sdf: SDFSettings | dict | None = None,
    surface_samples: int = 2048,
    sample_seed: int = 0,
    cache: bool = True,
    cache_dir: str | os.PathLike | None = None,
    remesh_pitch: float = 0.002,
    allow_remesh: bool = True,
    extent_range: tuple[float, float] | None = DEFAULT_EXTENT_RANGE,
    mass: float | None = None,
    density: float = DEFAULT_DENSITY,
) -> GraspObject:
    """Load one mesh file (OBJ/STL/PLY/... or a URDF with one mesh) as a GraspObject.

    units: "auto" (max extent > 2 m -> millimetres, with a warning), "m" or "mm"; `scale`
    multiplies the file's coordinates before the unit conversion (a URDF's mesh scale is read
    and applied automatically). extent_range: (min, max) plausible max extent in metres after the
    conversion (default 5 mm - 1 m; None: unchecked); outside it the object is refused with a unit
    hint. sdf: SDFSettings or a mapping of its fields. mass / density: as `build_object`. Raises ObjectLoadError (with the file and the
    reason) for unusable objects.
    """
    path = Path(path)
    if path.suffix.lower() == ".urdf":
        mesh_path, urdf_scale = read_urdf_mesh(path)
        path, scale = mesh_path, scale * urdf_scale
    vertices, faces = read_mesh_arrays(path)
    return build_object(
        vertices,
        faces,
        name=name or path.stem,
        dataset=dataset,
        path=str(path),
        units=units,
        scale=scale,
        sdf=sdf,
        surface_samples=surface_samples,
        sample_seed=sample_seed,
        cache=cache,
        cache_dir=cache_dir,
        remesh_pitch=remesh_pitch,
        allow_remesh=allow_remesh,
        extent_range=extent_range,
        mass=mass,
        density=density,
    )


def read_urdf_mesh(urdf: str | os.PathLike) -> tuple[Path, float]:
    """(mesh file, uniform scale) of a one-mesh URDF (collision geometry, else visual)."""
    urdf = Path(urdf)
    try:
        root = ET.parse(urdf).getroot()
    except Exception as exc:
        raise ObjectLoadError(f"unreadable URDF {urdf}: {exc}") from exc
    # (Elements without children are falsy, so no `or` chaining here.)
    node = None
    for xpath in (".//collision/geometry/mesh", ".//visual/geometry/mesh", ".//mesh"):
        node = root.find(xpath)
        if node is not None:
            break
    if node is None or not node.get("filename"):
        raise ObjectLoadError(f"URDF {urdf} has no <mesh filename=...>")
    fname = node.get("filename").replace("package://", "")
    scale_txt = node.get("scale", "1 1 1").split()
    scales = [float(s) for s in scale_txt] if scale_txt else [1.0]
    if len(set(scales)) != 1:
        raise ObjectLoadError(f"URDF {urdf}: non-uniform mesh scale {scales} is not supported")
    return (urdf.parent / fname).resolve(), scales[0]
