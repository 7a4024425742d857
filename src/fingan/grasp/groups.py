"""Samples in groups with bounding spheres: cull (grasp, group) pairs, then look at the samples of
the pairs that are left.

A hand's samples are rigid with their links, so each link's samples are grouped by cubic cells of
its own frame (`link_cell_groups`); a group's bounding sphere, placed by the link's transform, says
for every grasp at once whether any of its samples can be near the object (or inside a box).
`expand_runs` turns the kept (grasp, group) pairs into their samples without a (grasps x samples)
mask: the first-contact search (`approach.first_contact`) and the hand side of the penetration
depth (`penetration.hand_depth`) both cull this way.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

Tensor = torch.Tensor


def expand_runs(start: Tensor, count: Tensor) -> tuple[Tensor, Tensor]:
    """Runs [start_k, start_k + count_k) of an index, start and count (K,) long each, laid end to end:
    (run (M,) long, the run k of each element; index (M,) long, start_k + j for its j-th element),
    M = count.sum()."""
    run = torch.repeat_interleave(torch.arange(count.numel(), device=count.device), count)
    first = torch.cumsum(count, 0) - count  # where each run starts in the output
    index = torch.arange(run.numel(), device=count.device) - first[run] + start[run]
    return run, index


def sorted_groups(groups: Tensor, n_groups: int | None = None) -> tuple[Tensor, Tensor, Tensor]:
    """Members of each group, groups (N,) long in [0, G): (order (N,) long, the elements sorted by
    group; start (G,) long and count (G,) long, each group's run in `order`), for `expand_runs`."""
    count = torch.bincount(groups, minlength=int(n_groups or 0))
    order = torch.argsort(groups, stable=True)
    return order, torch.cumsum(count, 0) - count, count


def group_spheres(points: Tensor, groups: Tensor) -> tuple[Tensor, Tensor]:
    """Bounding spheres of each group of samples: centres (B, G, 3) (the group's mean) and radii
    (B, G) (its farthest sample), points (B, N, 3), groups (N,) long in [0, G)."""
    G = int(groups.max()) + 1
    B = points.shape[0]
    count = torch.zeros(G, dtype=points.dtype).index_add_(
        0, groups, torch.ones_like(groups, dtype=points.dtype)
    )
    centre = (
        torch.zeros(B, G, 3, dtype=points.dtype).index_add_(1, groups, points) / count.clamp(min=1)[:, None]
    )
    gap = (points - centre[:, groups]).norm(dim=-1)  # (B, N)
    radius = torch.zeros(B, G, dtype=points.dtype).scatter_reduce_(
        1, groups[None].expand(B, -1), gap, "amax", include_self=False
    )
    return centre, radius


class LinkGroups(NamedTuple):
    """Samples grouped by link and by cubic cell of the link's frame (`link_cell_groups`).

    groups (N,) long: each sample's group; members: `sorted_groups(groups)`; link (G,) long: each
    group's link; centre (G, 3) m and radius (G,) m: its bounding sphere in the link's frame;
    points (G, M, 3) m: its samples in the link's frame, padded to the largest group's M with
    zeros, valid (G, M) bool False for the padding (a kept (grasp, group) pair is then placed by
    one batched product)."""

    groups: Tensor
    members: tuple[Tensor, Tensor, Tensor]
    link: Tensor
    centre: Tensor
    radius: Tensor
    points: Tensor
    valid: Tensor


def link_cell_groups(local: Tensor, link: Tensor, cell: float) -> LinkGroups:
    """Group samples, local (N, 3) m in the frames of their links link (N,) long, by link and by
    cubic cells `cell` m wide."""
    key = torch.cat([link[:, None], torch.floor(local / cell).long()], 1)
    groups = torch.unique(key, dim=0, return_inverse=True)[1]
    centre, radius = group_spheres(local[None], groups)
    G = int(groups.max()) + 1
    glink = torch.zeros(G, dtype=torch.long).scatter_(0, groups, link)
    members = sorted_groups(groups, G)
    return LinkGroups(groups, members, glink, centre[0], radius[0], *padded_groups(local, members))


def padded_groups(points: Tensor, members: tuple[Tensor, Tensor, Tensor]) -> tuple[Tensor, Tensor]:
    """points (N, 3) by group, members = `sorted_groups(groups)`: (padded (G, M, 3), each group's
    points padded with zeros to the largest group's M; valid (G, M) bool, False for the padding)."""
    order, start, count = members
    g, at = expand_runs(start, count)
    slot = at - start[g]  # each point's place in its group
    M = int(count.max()) if count.numel() else 0
    padded = torch.zeros(count.numel(), M, 3, dtype=points.dtype)
    valid = torch.zeros(count.numel(), M, dtype=torch.bool)
    padded[g, slot], valid[g, slot] = points[order[at]], True
    return padded, valid


def place_spheres(groups: LinkGroups, T_links: Tensor, pad: float = 1e-6) -> tuple[Tensor, Tensor]:
    """The groups' bounding spheres for hands placed by T_links (B, L, 4, 4) (`link_transforms`):
    centre (B, G, 3) m and radius (B, G) m (+ `pad` m for rounding)."""
    T = T_links[:, groups.link]  # (B, G, 4, 4)
    world = (T[..., :3, :3] @ groups.centre.to(T)[None, :, :, None]).squeeze(-1) + T[..., :3, 3]
    return world, (groups.radius.to(T) + pad).expand(T_links.shape[0], -1)
