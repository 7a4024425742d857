"""Distance fields the grasp analysis queries: one object, or one object per grasp of a batch.

Both expose `query(points, batch_index)`: points (..., 3) metres in the object frame and the
index (...,) long of the grasp each point belongs to; they return the signed distance (...)
(negative inside) and its gradient (..., 3).  `distance(points, batch_index)` returns the
distance alone, several times cheaper where no gradient is needed (closing, interpenetration,
collision tests).  `batch_index` lets one call serve a training batch whose grasps are on
different objects.
"""

from __future__ import annotations

from typing import Protocol, Sequence

import torch

Tensor = torch.Tensor


class DistanceField(Protocol):
    def query(self, points: Tensor, batch_index: Tensor | None = None) -> tuple[Tensor, Tensor]: ...

    def distance(self, points: Tensor, batch_index: Tensor | None = None) -> Tensor: ...


class SingleObjectField:
    """Every grasp of the batch is on the same object (an `SDFGrid`)."""

    def __init__(self, sdf):
        self.sdf = sdf

    def query(self, points: Tensor, batch_index: Tensor | None = None) -> tuple[Tensor, Tensor]:
        return self.sdf.query(points)

    def distance(self, points: Tensor, batch_index: Tensor | None = None) -> Tensor:
        return self.sdf.distance(points)


class MultiObjectField:
    """Grasp b is on object `object_index[b]` of `grids` (a list of `SDFGrid`s).

    Points are grouped by object, so the cost is one query per distinct object in the batch.
    """

    def __init__(self, grids: Sequence, object_index: Tensor):
        self.grids = list(grids)
        self.object_index = object_index.long()

    def rows_by_grid(self, batch_index: Tensor) -> list[tuple]:
        """[(grid, indices into batch_index)] per distinct object of batch_index (P,) long."""
        obj = self.object_index.to(batch_index.device)[batch_index]
        return [(self.grids[o], (obj == o).nonzero().squeeze(-1)) for o in torch.unique(obj).tolist()]

    def _groups(self, points: Tensor, batch_index: Tensor | None, what: str):
        """(flat points (P, 3), [(grid, flat indices of its points)] per distinct object)."""
        if batch_index is None:
            raise ValueError(f"MultiObjectField.{what} needs batch_index (which grasp each point belongs to)")
        return points.reshape(-1, 3), self.rows_by_grid(batch_index.expand(points.shape[:-1]).reshape(-1))

    def query(self, points: Tensor, batch_index: Tensor | None = None) -> tuple[Tensor, Tensor]:
        flat, groups = self._groups(points, batch_index, "query")
        dist = flat.new_empty(flat.shape[0])
        grad = flat.new_empty(flat.shape)
        if groups:
            parts = [grid.query(flat[idx]) for grid, idx in groups]
            idx = torch.cat([i for _, i in groups])
            # index_put keeps autograd through the per-object queries (training losses need it).
            dist = dist.index_put((idx,), torch.cat([d for d, _ in parts]))
            grad = grad.index_put((idx,), torch.cat([g for _, g in parts]))
        return dist.reshape(points.shape[:-1]), grad.reshape(points.shape)

    def distance(self, points: Tensor, batch_index: Tensor | None = None) -> Tensor:
        if points.requires_grad and torch.is_grad_enabled():
            return self.query(points, batch_index)[0]
        flat, groups = self._groups(points, batch_index, "distance")
        dist = flat.new_empty(flat.shape[0])
        for grid, idx in groups:
            dist[idx] = grid.distance(flat[idx])
        return dist.reshape(points.shape[:-1])


class _QueryOnlyField:
    """A field that only implements `query(points, batch_index)` (e.g. an analytic one in a
    test), given the `distance` method too."""

    def __init__(self, field):
        self.field = field

    def query(self, points: Tensor, batch_index: Tensor | None = None) -> tuple[Tensor, Tensor]:
        return self.field.query(points, batch_index)

    def distance(self, points: Tensor, batch_index: Tensor | None = None) -> Tensor:
        return self.field.query(points, batch_index)[0]


class TableField:
    """An object's field and a table: the signed distance to the nearer of `field` and the half-space
    below the plane {p : p . up = height} (`up` (3,) unit, `height` m, in the field's frame), negative
    inside either. Closing against it stops a finger at the table as at the object (GraspIt!'s
    autograsp stops at obstacles); contacts and scores still use the object's field alone."""

    def __init__(self, field, up, height: float):
        self.field = as_field(field)
        up = torch.as_tensor(up, dtype=torch.float64).reshape(3)
        self.up = up / up.norm()
        self.height = float(height)

    def _table(self, points: Tensor) -> Tensor:
        return points @ self.up.to(points) - self.height

    def query(self, points: Tensor, batch_index: Tensor | None = None) -> tuple[Tensor, Tensor]:
        d, g = self.field.query(points, batch_index)
        f = self._table(points)
        below = f < d
        return torch.where(below, f, d), torch.where(below[..., None], self.up.to(g).expand_as(g), g)

    def distance(self, points: Tensor, batch_index: Tensor | None = None) -> Tensor:
        return torch.minimum(self.field.distance(points, batch_index), self._table(points))


def grid_rows(field, batch_index: Tensor) -> list | None:
    """[(SDFGrid, rows)] covering `batch_index` (S,) long: which rows each grid serves (rows None =
    all of them), or None when the field is not backed by SDF grids (e.g. an analytic field)."""
    if isinstance(field, SingleObjectField):
        return [(field.sdf, None)] if hasattr(field.sdf, "packed") else None
    if isinstance(field, MultiObjectField):
        return field.rows_by_grid(batch_index)
    return None


def per_grid(field, batch_index: Tensor, kernel, *row_tensors: Tensor) -> Tensor | None:
    """Run `kernel(grid, *rows_of_each_tensor)` once per SDF grid of the field, each call on the
    rows whose grasp (`batch_index` (S,)) is on that grid, and reassemble the (S, ...) result in
    row order; None when the field is not made of grids or the kernel declines (returns None)."""
    parts = grid_rows(field, batch_index)
    if parts is None:
        return None
    out = None
    for grid, rows in parts:
        res = kernel(grid, *(row_tensors if rows is None else [t[rows] for t in row_tensors]))
        if res is None or rows is None:
            return res
        if out is None:
            out = res.new_empty((batch_index.shape[0],) + tuple(res.shape[1:]))
        out[rows] = res
    return out


def inside_boxes(field, batch_size: int, dtype=torch.float32) -> Tensor | None:
    """(B, 2, 3) m: per grasp, a box outside which the field is >= 0 (`SDFGrid.inside_bounds`),
    so that depth queries can skip the points outside it; None for a field not made of SDF grids."""
    if isinstance(field, SingleObjectField) and hasattr(field.sdf, "inside_bounds"):
        box = torch.as_tensor(field.sdf.inside_bounds(), dtype=dtype)
        return box.expand(batch_size, 2, 3)
    if isinstance(field, MultiObjectField) and all(hasattr(g, "inside_bounds") for g in field.grids):
        boxes = torch.stack([torch.as_tensor(g.inside_bounds(), dtype=dtype) for g in field.grids])
        return boxes[field.object_index.cpu()]
    return None


def hand_cache(hand) -> dict:
    """Per-hand store for the analysis' precomputed sample tables.  Kept on the hand object, so a
    table lives exactly as long as its hand (a module-level dict keyed by id(hand) could hand a
    new hand the tables of a collected one)."""
    return hand.__dict__.setdefault("_grasp_tables", {})


def as_field(obj_or_field) -> DistanceField:
    """A GraspObject, an SDFGrid or a field -> a field."""
    if hasattr(obj_or_field, "query") and not hasattr(obj_or_field, "packed"):
        return obj_or_field if hasattr(obj_or_field, "distance") else _QueryOnlyField(obj_or_field)
    sdf = getattr(obj_or_field, "sdf", obj_or_field)
    return SingleObjectField(sdf)
