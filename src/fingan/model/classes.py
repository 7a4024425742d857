"""The grasp-type classes of Multi-FinGAN (the Feix-taxonomy types a Barrett hand can do).

One shared tuple so the data stage (labels), the classifier (output order) and reports agree.
"""

from __future__ import annotations

from typing import Iterable

import torch

GRASP_CLASSES: tuple[str, ...] = (
    "small_wrap",
    "medium_wrap",
    "large_wrap",
    "power_sphere",
    "precision_sphere",
    "precision_grasp",
    "pinch_grasp",
)
NUM_CLASSES: int = len(GRASP_CLASSES)


def class_index(name: str) -> int:
    """Index of a class name in `GRASP_CLASSES` (accepts spaces or underscores, any case)."""
    key = name.strip().lower().replace(" ", "_").replace("-", "_")
    try:
        return GRASP_CLASSES.index(key)
    except ValueError:
        raise KeyError(f"unknown grasp class {name!r}; expected one of {GRASP_CLASSES}") from None


def multi_hot(labels: Iterable[Iterable[str | int]], *, dtype=torch.float32) -> torch.Tensor:
    """Per-sample sets of class names or indices -> (B, NUM_CLASSES) multi-hot tensor."""
    rows = []
    for labs in labels:
        row = torch.zeros(NUM_CLASSES, dtype=dtype)
        for lab in labs:
            row[class_index(lab) if isinstance(lab, str) else int(lab)] = 1
        rows.append(row)
    return torch.stack(rows) if rows else torch.zeros(0, NUM_CLASSES, dtype=dtype)
