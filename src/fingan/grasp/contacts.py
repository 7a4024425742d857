"""Contacts of a posed hand with an object: where its links touch, with the object's normal there.

A surface sample of the hand touches when its signed distance is <= `tolerance` (default 2 mm;
penetrating samples count too).  Touching samples are clustered per link so one touching patch
gives one contact: the deepest touching sample of a link seeds a contact, the touching samples
within `cluster_radius` of it join that contact, and the next deepest remaining sample seeds the
next one (at most `max_per_link` per link).  A contact's position is its seed projected onto the
surface (p - d * n), its normal the object's outward unit normal (normalised SDF gradient).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .fields import DistanceField, as_field

Tensor = torch.Tensor


@dataclass
class Contacts:
    """Padded contacts of B grasps, C = links x max_per_link slots.

    points (B, C, 3) m on the object surface; normals (B, C, 3) outward unit; link (B, C) long
    index into `hand.link_names`; depth (B, C) signed distance of the seed sample (m, < 0 =
    penetrating); mask (B, C) bool valid slots.
    """

    points: Tensor
    normals: Tensor
    link: Tensor
    depth: Tensor
    mask: Tensor

    @property
    def count(self) -> Tensor:
        """(B,) number of contacts."""
        return self.mask.sum(-1)

    def __getitem__(self, idx) -> "Contacts":
        return Contacts(self.points[idx], self.normals[idx], self.link[idx], self.depth[idx], self.mask[idx])


def _link_index_table(hand) -> tuple[Tensor, Tensor]:
    """(L, Nmax) indices of each link's surface samples, and their validity (L, Nmax)."""
    cached = getattr(hand, "_contact_index_table", None)
    if cached is not None:
        return cached
    L = len(hand.link_names)
    counts = torch.bincount(hand.surface_link, minlength=L)
    nmax = int(counts.max())
    idx = torch.zeros(L, nmax, dtype=torch.long)
    valid = torch.zeros(L, nmax, dtype=torch.bool)
    for li in range(L):
        where = (hand.surface_link == li).nonzero().squeeze(-1)
        idx[li, : len(where)] = where
        valid[li, : len(where)] = True
    hand._contact_index_table = (idx, valid)
    return idx, valid


@torch.no_grad()
def find_contacts(hand, obj_or_field, pose: Tensor, q: Tensor, *, tolerance: float = 0.002,
                  cluster_radius: float = 0.01, max_per_link: int = 2) -> Contacts:
    """Contacts of the hand at (pose (B, 4, 4), q (B, 7)) with the object (see module docstring)."""
    field: DistanceField = as_field(obj_or_field)
    pts, _ = hand.surface_points(pose, q)
    B = pts.shape[0]
    idx, valid = _link_index_table(hand)
    L, Nl = idx.shape
    P = pts[:, idx.reshape(-1)].reshape(B, L, Nl, 3)
    bidx = torch.arange(B)[:, None, None].expand(B, L, Nl)
    d, g = field.query(P, bidx)
    touch = valid[None] & (d <= tolerance)
    out_p, out_n, out_l, out_d, out_m = [], [], [], [], []
    inf = torch.full_like(d, float("inf"))
    for _ in range(max_per_link):
        dd = torch.where(touch, d, inf)
        seed = dd.argmin(-1)                                   # (B, L)
        has = touch.any(-1)
        sp = P.gather(2, seed[..., None, None].expand(B, L, 1, 3)).squeeze(2)
        sd = d.gather(2, seed[..., None]).squeeze(-1)
        sg = g.gather(2, seed[..., None, None].expand(B, L, 1, 3)).squeeze(2)
        n = sg / sg.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        out_p.append(sp - sd[..., None] * n)
        out_n.append(n)
        out_l.append(torch.arange(L).expand(B, L))
        out_d.append(sd)
        out_m.append(has)
        touch = touch & ((P - sp[:, :, None]).norm(dim=-1) > cluster_radius)
    cat = lambda xs: torch.stack(xs, 2).flatten(1, 2)  # noqa: E731  (B, L, K, ...) -> (B, L*K, ...)
    return Contacts(cat(out_p), cat(out_n), cat(out_l), cat(out_d), cat(out_m))
