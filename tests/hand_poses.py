"""Test helper: hand poses around an object at the origin (imported by the test modules)."""

from __future__ import annotations

import torch

from fingan.geometry import random_rotations

#: palm frame to the finger bases along the approach axis (m), BH8-280
PALM_TO_FINGERS = 0.0795


def palm_facing_origin(
    n: int, generator: torch.Generator, standoff: float, spread: float = 0.0
) -> torch.Tensor:
    """(n, 4, 4) T_object_palm: the palm facing the origin from random directions, the finger
    bases `standoff` (+ uniform up to `spread`) m from it."""
    R = random_rotations(n, generator=generator)
    pose = torch.eye(4).repeat(n, 1, 1)
    pose[:, :3, :3] = R
    extra = spread * torch.rand(n, generator=generator)[:, None] if spread else 0.0
    pose[:, :3, 3] = -R[:, :, 2] * (standoff + PALM_TO_FINGERS + extra)
    return pose
