"""Grasp-type labels: a documented rule per class, evaluated on closed grasps.

A rule (conf/labels/default.yaml) combines
- a spread band (`parallel`, `sphere`, `pinch`) the spread joint must lie in;
- `palm`: whether the palm must touch the object (power grasps) or must not (precision grasps);
- `fingertips_only`: every finger contact lies on a distal link;
- `fingers`: fingers (0: finger 1, 1: finger 2, 2: finger 3) that must each touch the object;
- `width` (wraps): the grasped part's width across the fingers, against `wrap_width` thresholds,
  with at least `min_fingers_wrap` fingers touching.
The width is the largest distance between two contacts after projecting them onto the palm's
y-z plane (the plane fingers curl in at spread 0), i.e. the aperture the fingers wrap around.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from omegaconf import DictConfig

from .classes import GRASP_CLASSES, NUM_CLASSES

# Roles of hand links in contact bookkeeping.
PALM, PROXIMAL, DISTAL = 0, 1, 2


@dataclass
class ContactSummary:
    """Per-grasp contact facts the rules need (all batched over B grasps).

    spread: (B,) spread joint (rad); palm: (B,) bool palm touches; finger_touch: (B, 3) bool;
    finger_proximal: (B, 3) bool a proximal link of the finger touches; width: (B,) metres.
    """

    spread: torch.Tensor
    palm: torch.Tensor
    finger_touch: torch.Tensor
    finger_proximal: torch.Tensor
    width: torch.Tensor


def summarize_contacts(
    q: torch.Tensor,
    contact_points_palm: torch.Tensor,
    contact_link: torch.Tensor,
    contact_mask: torch.Tensor,
    link_role: torch.Tensor,
    link_finger: torch.Tensor,
) -> ContactSummary:
    """Reduce padded contacts to the facts the class rules use.

    q: (B, 7) closed joints; contact_points_palm: (B, C, 3) contact positions in the PALM frame;
    contact_link: (B, C) long link index; contact_mask: (B, C) bool valid contacts;
    link_role: (L,) long PALM/PROXIMAL/DISTAL per link (other links: -1);
    link_finger: (L,) long finger index 0..2 per link (-1 for the palm).
    """
    role = link_role[contact_link.clamp_min(0)]
    finger = link_finger[contact_link.clamp_min(0)]
    m = contact_mask
    palm = (m & (role == PALM)).any(-1)
    fingers = torch.arange(3, device=q.device)
    on_finger = m[..., None] & (finger[..., None] == fingers)  # (B, C, 3)
    finger_touch = on_finger.any(1)
    finger_proximal = (on_finger & (role == PROXIMAL)[..., None]).any(1)
    yz = contact_points_palm[..., 1:]
    d = torch.cdist(yz, yz)  # (B, C, C)
    pair = m[:, :, None] & m[:, None, :]
    width = torch.where(pair, d, torch.zeros_like(d)).flatten(1).max(-1).values
    return ContactSummary(q[:, 0], palm, finger_touch, finger_proximal, width)


def class_rule_mask(summary: ContactSummary, cfg_labels: DictConfig) -> torch.Tensor:
    """(B, 7) bool: which classes' rules each grasp satisfies (order of GRASP_CLASSES)."""
    out = torch.zeros(summary.spread.shape[0], NUM_CLASSES, dtype=torch.bool, device=summary.spread.device)
    small, large = (float(x) for x in cfg_labels.wrap_width)
    n_touch = summary.finger_touch.sum(-1)
    for c, name in enumerate(GRASP_CLASSES):
        rule = cfg_labels.rules[name]
        lo, hi = (float(x) for x in cfg_labels.spread_bands[rule.spread])
        ok = (summary.spread >= lo) & (summary.spread <= hi)
        ok &= summary.palm if rule.palm else ~summary.palm
        if rule.fingertips_only:
            ok &= ~summary.finger_proximal.any(-1)
        for f in rule.get("fingers", None) or []:
            ok &= summary.finger_touch[:, int(f)]
        width = rule.get("width", None)
        if width is not None:
            ok &= n_touch >= int(cfg_labels.min_fingers_wrap)
            if width == "small":
                ok &= summary.width < small
            elif width == "medium":
                ok &= (summary.width >= small) & (summary.width < large)
            elif width == "large":
                ok &= summary.width >= large
            else:
                raise ValueError(f"labels.rules.{name}.width must be small, medium or large, got {width!r}")
        out[:, c] = ok
    return out


def preshape_q(cfg_labels: DictConfig, name: str, *, distal_ratio: float = 0.344) -> torch.Tensor:
    """The 7-DoF preshape of class `name`: spread, equal proximal flexion, distal following by `distal_ratio`."""
    p = cfg_labels.preshapes[name]
    flex = float(p.flexion)
    return torch.tensor([float(p.spread), flex, flex, flex] + [flex * distal_ratio] * 3)
