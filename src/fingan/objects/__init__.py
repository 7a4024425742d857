"""Objects: loading (YCB, EGAD, pybullet random_urdfs, procedural primitives), unit handling,
repair into watertight meshes in metres, surface samples, and signed-distance grids.

Contract (docs/conventions.md): `GraspObject`, `SDFGrid.query(points) -> (distance, gradient)`
(negative inside, differentiable in the points), `load_object(path, ...)`,
`load_dataset(cfg.dataset, split=...) -> ObjectSet` (objects + skipped with reasons).
"""

from .cli import run_objects
from .core import GraspObject, build_object, load_object, read_urdf_mesh
from .datasets import LoadOptions, ObjectEntry, ObjectSet, discover, load_dataset, select_names
from .mesh import ObjectLoadError, RepairReport, make_watertight, resolve_units
from .primitives import PrimitiveSpec, primitive_mesh, primitive_specs
from .sdf import SDFGrid, SDFSettings, build_sdf, get_sdf

__all__ = [
    "GraspObject",
    "build_object",
    "load_object",
    "read_urdf_mesh",
    "LoadOptions",
    "ObjectEntry",
    "ObjectSet",
    "discover",
    "load_dataset",
    "select_names",
    "ObjectLoadError",
    "RepairReport",
    "make_watertight",
    "resolve_units",
    "PrimitiveSpec",
    "primitive_mesh",
    "primitive_specs",
    "SDFGrid",
    "SDFSettings",
    "build_sdf",
    "get_sdf",
    "run_objects",
]
