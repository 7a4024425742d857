"""Multi-label grasp-type classifier on the image feature (sigmoid outputs, BCE loss).

At test time a class is drawn per grasp: among the classes whose probability exceeds the
threshold (0.5) uniformly at random (`class_choice="random"`, the paper) or the most likely one
(`"most_likely"`); when no class passes the threshold, the most likely class is taken.
"""

from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .classes import NUM_CLASSES

CLASS_CHOICES = ("random", "most_likely")


class GraspTypeClassifier(nn.Module):
    """MLP `in_dim -> hidden... -> num_classes` logits. `hidden=()` is the released code's linear head."""

    def __init__(
        self,
        in_dim: int,
        *,
        num_classes: int = NUM_CLASSES,
        hidden: Sequence[int] = (),
        dropout: float = 0.0,
        threshold: float = 0.5,
        class_choice: str = "random",
    ):
        super().__init__()
        if class_choice not in CLASS_CHOICES:
            raise ValueError(
                f"model.classifier.class_choice must be one of {CLASS_CHOICES}, got {class_choice!r}"
            )
        layers: list[nn.Module] = []
        d = int(in_dim)
        for h in hidden:
            layers += [nn.Linear(d, int(h)), nn.ReLU(inplace=True), nn.Dropout(dropout)]
            d = int(h)
        layers.append(nn.Linear(d, int(num_classes)))
        self.net = nn.Sequential(*layers)
        self.num_classes = int(num_classes)
        self.threshold = float(threshold)
        self.class_choice = class_choice

    def forward(self, feature: Tensor) -> Tensor:
        """(B, in_dim) image feature -> (B, num_classes) logits (apply sigmoid for probabilities)."""
        return self.net(feature)

    def choose(
        self, logits: Tensor, *, generator: torch.Generator | None = None, mode: str | None = None
    ) -> Tensor:
        """(B, C) logits -> (B,) long class index, with this classifier's threshold and choice mode."""
        return choose_classes(
            logits, mode=mode or self.class_choice, threshold=self.threshold, generator=generator
        )


def valid_classes(logits: Tensor, threshold: float = 0.5) -> Tensor:
    """(B, C) logits -> (B, C) bool: sigmoid > threshold, or only the most likely class if none passes."""
    valid = torch.sigmoid(logits) > threshold
    best = F.one_hot(logits.argmax(-1), logits.shape[-1]).bool()
    return torch.where(valid.any(-1, keepdim=True), valid, best)


def choose_classes(
    logits: Tensor, *, mode: str = "random", threshold: float = 0.5, generator: torch.Generator | None = None
) -> Tensor:
    """One class per row of (B, C) logits -> (B,) long.

    `random`: uniform among the valid classes (seeded by `generator`); `most_likely`: argmax.
    Repeat the logits (e.g. `logits.expand(n, -1)`) to draw n grasps' classes for one image.
    """
    if mode == "most_likely":
        return logits.argmax(-1)
    if mode != "random":
        raise ValueError(f"class_choice must be one of {CLASS_CHOICES}, got {mode!r}")
    valid = valid_classes(logits, threshold)
    gen_device = generator.device if generator is not None else logits.device
    # argmax of uniform keys over the valid set = a uniform draw among them, batched
    u = torch.rand(valid.shape, generator=generator, device=gen_device).to(logits.device)
    return torch.where(valid, u, torch.full_like(u, -1.0)).argmax(-1)


def classification_loss(logits: Tensor, multi_hot: Tensor, *, pos_weight: Tensor | None = None) -> Tensor:
    """L_class: mean binary cross-entropy of (B, C) logits against (B, C) {0, 1} labels."""
    return F.binary_cross_entropy_with_logits(logits, multi_hot.to(logits.dtype), pos_weight=pos_weight)


@torch.no_grad()
def multilabel_metrics(logits: Tensor, multi_hot: Tensor, threshold: float = 0.5) -> dict[str, float]:
    """Validation numbers for (B, C) logits vs labels at `threshold`.

    accuracy: fraction of correct (sample, class) decisions; exact_match: samples with every class
    right; precision/recall/f1: micro-averaged over all decisions; chosen_valid: fraction of samples
    whose most likely class is one of their labels (what `most_likely` sampling would get right).
    """
    pred = torch.sigmoid(logits) > threshold
    y = multi_hot.bool()
    tp = (pred & y).sum().item()
    fp = (pred & ~y).sum().item()
    fn = (~pred & y).sum().item()
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    top = logits.argmax(-1)
    return {
        "accuracy": (pred == y).float().mean().item(),
        "exact_match": (pred == y).all(-1).float().mean().item(),
        "precision": precision,
        "recall": recall,
        "f1": f1,
        "chosen_valid": y.gather(-1, top[:, None]).float().mean().item(),
    }
