"""Contacts of a posed hand with an object: where its links touch, with the object's normal there.

A surface sample of the hand (about 4 mm apart, plus the links' vertices, as dense as the close
primitive's sweep) touches when its signed distance is <= `tolerance` (default 2 mm;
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


_SAMPLES: dict[tuple, tuple[Tensor, Tensor, Tensor, Tensor]] = {}


def contact_samples(hand, *, spacing: float = 0.004, seed: int = 0):
    """Per link, surface samples about `spacing` apart plus the mesh vertices, in the link frame:
    points (L, Nmax, 3), valid (L, Nmax), bounding-sphere centres (L, 3) and radii (L,).
    The same density as the close primitive's sweep, so a finger it stopped on the surface is
    found touching."""
    key = (id(hand), spacing, seed, hand.dtype)
    if key in _SAMPLES:
        return _SAMPLES[key]
    import numpy as np

    from .close import _even_samples

    sets, cs, rs = [], [], []
    for name in hand.link_names:
        mesh = hand.link_meshes[name]
        sets.append(_even_samples(mesh, spacing, seed))
        c = mesh.bounding_box.centroid
        cs.append(c), rs.append(np.linalg.norm(np.asarray(mesh.vertices) - c, axis=1).max())
    nmax = max(len(s) for s in sets)
    pts = np.zeros((len(sets), nmax, 3))
    valid = np.zeros((len(sets), nmax), dtype=bool)
    for i, s in enumerate(sets):
        pts[i, : len(s)], valid[i, : len(s)] = s, True
    out = (torch.as_tensor(pts, dtype=hand.dtype), torch.as_tensor(valid),
           torch.as_tensor(np.array(cs), dtype=hand.dtype), torch.as_tensor(np.array(rs), dtype=hand.dtype))
    _SAMPLES[key] = out
    return out


@torch.no_grad()
def find_contacts(hand, obj_or_field, pose: Tensor, q: Tensor, *, tolerance: float = 0.002,
                  cluster_radius: float = 0.01, max_per_link: int = 2, spacing: float = 0.004) -> Contacts:
    """Contacts of the hand at (pose (B, 4, 4), q (B, 7)) with the object (see module docstring).

    Only links whose bounding sphere comes within `tolerance` of the object are sampled."""
    field: DistanceField = as_field(obj_or_field)
    local, valid, centre, radius = contact_samples(hand, spacing=spacing)
    T = hand.link_transforms(pose, q)                                    # (B, L, 4, 4)
    B, L = T.shape[:2]
    Nl = local.shape[1]
    R, t = T[..., :3, :3], T[..., :3, 3]
    cw = (R @ centre[None, :, :, None]).squeeze(-1) + t
    bidx = torch.arange(B)[:, None].expand(B, L)
    near = field.query(cw, bidx)[0] - radius[None] <= tolerance          # (B, L)
    P = torch.zeros(B, L, Nl, 3, dtype=hand.dtype)
    d = torch.full((B, L, Nl), float("inf"), dtype=hand.dtype)
    g = torch.zeros(B, L, Nl, 3, dtype=hand.dtype)
    b, li = near.nonzero(as_tuple=True)
    if b.numel():
        p = local[li] @ R[b, li].transpose(-1, -2) + t[b, li][:, None]
        dd, gg = field.query(p, b[:, None].expand(p.shape[:-1]))
        P[b, li], d[b, li], g[b, li] = p, torch.where(valid[li], dd, torch.full_like(dd, float("inf"))), gg
    touch = d <= tolerance
    out_p, out_n, out_l, out_d, out_m = [], [], [], [], []
    inf = torch.full_like(d, float("inf"))
    for _ in range(max_per_link):
        dd = torch.where(touch, d, inf)
        seed = dd.argmin(-1)                                   # (B, L)
        has = touch.any(-1)
        sp = P.gather(2, seed[..., None, None].expand(B, L, 1, 3)).squeeze(2)
        sd = torch.where(has, d.gather(2, seed[..., None]).squeeze(-1), torch.zeros(B, L, dtype=hand.dtype))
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
