"""Wasserstein critic on grasps (q, t, r), optionally conditioned on the image feature.

The critic sees a grasp vector built by `GraspCritic.grasp_features(q, t, r, t_init)`:
`[q (7, or the spread q[:, :1] with joints="spread" as in the released code),
(t - t_init) / t_scale (3), r (3 axis-angle, or 6 with rotation="matrix6d")]`, so real and generated
grasps share one layout and the gradient penalty is taken in that space. Translations are taken
relative to t_init (the object centre) so the critic judges the offset, not where the object sits.
No BatchNorm (it breaks the per-sample gradient penalty); LayerNorm as in the released critic.
"""

from __future__ import annotations

from typing import Sequence

import torch
from torch import Tensor, nn

from .generator import rotation_6d

CRITIC_JOINTS = ("all", "spread")
CRITIC_ROTATIONS = ("axis_angle", "matrix6d")


class GraspCritic(nn.Module):
    """MLP critic: grasp vector (B, D) [+ context (B, context_dim)] -> (B,) unbounded score.

    Hidden layers are Linear -> ReLU -> LayerNorm (released code: 48, 32, 16). With
    `context_dim > 0` the context (the image feature) is projected to `context_proj` and
    concatenated; the caller decides whether it is detached.
    """

    def __init__(
        self,
        *,
        dof: int = 7,
        hidden: Sequence[int] = (48, 32, 16),
        layer_norm: bool = True,
        joints: str = "all",
        rotation: str = "axis_angle",
        t_scale: float = 0.1,
        context_dim: int = 0,
        context_proj: int = 32,
    ):
        super().__init__()
        if joints not in CRITIC_JOINTS:
            raise ValueError(f"model.critic.joints must be one of {CRITIC_JOINTS}, got {joints!r}")
        if rotation not in CRITIC_ROTATIONS:
            raise ValueError(f"model.critic.rotation must be one of {CRITIC_ROTATIONS}, got {rotation!r}")
        self.dof, self.joints, self.rotation, self.t_scale = int(dof), joints, rotation, float(t_scale)
        self.in_dim = (self.dof if joints == "all" else 1) + 3 + (6 if rotation == "matrix6d" else 3)
        self.context_dim = int(context_dim)
        self.context_fc = nn.Linear(self.context_dim, int(context_proj)) if self.context_dim else None
        d = self.in_dim + (int(context_proj) if self.context_dim else 0)
        layers: list[nn.Module] = []
        for h in hidden:
            layers += [nn.Linear(d, int(h)), nn.ReLU()]
            if layer_norm:
                layers.append(nn.LayerNorm(int(h)))
            d = int(h)
        layers.append(nn.Linear(d, 1))
        self.net = nn.Sequential(*layers)

    def grasp_features(self, q: Tensor, t: Tensor, r: Tensor, t_init: Tensor | None = None) -> Tensor:
        """q (B, 7) rad, t (B, 3) m, r (B, 3) axis-angle, t_init (B, 3) m object centre -> (B, in_dim)."""
        qq = q if self.joints == "all" else q[..., :1]
        tt = (t if t_init is None else t - t_init) / self.t_scale
        rr = rotation_6d(r) if self.rotation == "matrix6d" else r
        return torch.cat([qq, tt, rr], dim=-1)

    def forward(self, x: Tensor, context: Tensor | None = None) -> Tensor:
        """x (B, in_dim) grasp vector, context (B, context_dim) or None -> (B,) critic score."""
        if self.context_fc is not None:
            if context is None:
                raise ValueError(
                    "this critic is conditioned on the image (model.critic.condition_on_image=true): "
                    "pass context=<image feature (B, F)>"
                )
            x = torch.cat([x, torch.relu(self.context_fc(context))], dim=-1)
        return self.net(x).squeeze(-1)

    def score(
        self, q: Tensor, t: Tensor, r: Tensor, t_init: Tensor | None = None, context: Tensor | None = None
    ) -> Tensor:
        """Convenience: `forward(grasp_features(q, t, r, t_init), context)` -> (B,)."""
        return self.forward(self.grasp_features(q, t, r, t_init), context)
