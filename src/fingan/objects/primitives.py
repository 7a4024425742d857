"""The procedural `primitives` set: boxes, cylinders, spheres and capsules of graspable sizes.

Sizes (metres) are drawn uniformly from `size_range` with a NumPy generator seeded by `seed`,
so the same config always yields the same meshes (and hence the same SDF cache keys).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

KINDS = ("box", "cylinder", "sphere", "capsule")


@dataclass(frozen=True)
class PrimitiveSpec:
    """One primitive: kind and its dimensions in metres (see `primitive_mesh`)."""

    name: str
    kind: str
    dims: tuple[float, ...]

    def describe(self) -> str:
        return f"{self.kind}(" + ", ".join(f"{d * 100:.1f}cm" for d in self.dims) + ")"


def primitive_specs(
    counts: dict[str, int] | None = None, size_range=(0.04, 0.12), seed: int = 0
) -> list[PrimitiveSpec]:
    """Deterministic specs. counts: per kind (default 4 each); size_range: (min, max) metres of
    every characteristic size (box sides; cylinder/capsule diameter and length; sphere diameter).
    """
    counts = {k: 4 for k in KINDS} if counts is None else dict(counts)
    unknown = set(counts) - set(KINDS)
    if unknown:
        raise ValueError(f"primitives: unknown kinds {sorted(unknown)}; use {list(KINDS)}")
    lo, hi = float(size_range[0]), float(size_range[1])
    if not 0 < lo <= hi:
        raise ValueError(f"primitives: size_range must satisfy 0 < min <= max, got {size_range}")
    rng = np.random.default_rng(int(seed))
    specs: list[PrimitiveSpec] = []
    for kind in KINDS:  # fixed order: the stream of draws does not depend on dict order
        for i in range(int(counts.get(kind, 0))):
            if kind == "box":
                dims = tuple(rng.uniform(lo, hi, 3))
            elif kind == "sphere":
                dims = (rng.uniform(lo, hi),)
            else:  # cylinder / capsule: (diameter, total length), the length >= the diameter
                d = rng.uniform(lo, min(hi, 0.5 * (lo + hi)))
                dims = (d, rng.uniform(max(lo, d), hi))
            specs.append(PrimitiveSpec(f"{kind}_{i:02d}", kind, tuple(float(x) for x in dims)))
    return specs


def primitive_mesh(spec: PrimitiveSpec):
    """The trimesh of a spec, centred at the origin, axis along z, metres."""
    if spec.kind == "box":
        return trimesh.creation.box(extents=spec.dims)
    if spec.kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=3, radius=spec.dims[0] / 2)
    if spec.kind == "cylinder":
        return trimesh.creation.cylinder(radius=spec.dims[0] / 2, height=spec.dims[1], sections=48)
    if spec.kind == "capsule":
        d, length = spec.dims
        # trimesh's capsule height is the cylinder part (between the hemisphere centres).
        return trimesh.creation.capsule(height=max(length - d, 0.0), radius=d / 2, count=[32, 16])
    raise ValueError(f"unknown primitive kind {spec.kind!r}")
