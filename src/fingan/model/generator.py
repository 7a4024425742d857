"""The coarse grasp generator: a residual fully connected net predicting residuals to a prior grasp.

Inputs (B rows): the class's mean joint vector `q_c` (B, 7) rad, the initial translation `t_init`
(B, 3) m = the object centre in the object frame the data uses, the initial rotation `r0` (B, 3)
axis-angle, and the image feature `E(I)` (B, F). Outputs `dq` (B, 7), `dt` (B, 3), `dr` (B, 3) and

    q_r = q_c + dq,   t = t_init + dt,   r = wrap(r0 + dr)   (rot_update="add", the paper)
                                     r = log(exp(dr) exp(r0))   (rot_update="compose")

"Normalised axis-angle": r0 + dr is any 3-vector; `wrap_axis_angle` maps it to the same rotation
with angle in [0, pi] (for |r| > pi the axis flips and the angle becomes 2*pi - |r|, i.e. the
angle is wrapped into [-pi, pi) along the same axis). This is exact, has unit Jacobian where no
wrapping happens (|r| <= pi) and needs no matrix round trip. `q_r` is not clamped to the joint
limits here: that is the refinement layer's / hand model's job, and the losses see the raw value.

The last layer starts near zero (uniform in +-out_init_scale), so an untrained generator returns
~ (q_c, t_init, r0): training starts from the class prior and the sampled approach rotation.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor, nn

from ..geometry import axis_angle_to_matrix, matrix_to_axis_angle, random_rotations

ROT_INPUTS = ("axis_angle", "matrix6d")
ROT_UPDATES = ("add", "compose")
JOINT_RESIDUALS = ("all", "spread")


def wrap_axis_angle(r: Tensor) -> Tensor:
    """(..., 3) axis-angle of any norm -> the same rotation as axis-angle with angle in [0, pi].

    Vectors with |r| <= pi are returned unchanged (identity Jacobian, safe at r = 0).
    """
    theta = r.norm(dim=-1, keepdim=True)
    wrapped = torch.remainder(theta + math.pi, 2 * math.pi) - math.pi  # in [-pi, pi)
    scaled = r * (wrapped / theta.clamp_min(math.pi))  # only used where theta > pi
    return torch.where(theta > math.pi, scaled, r)


def rotation_6d(r: Tensor) -> Tensor:
    """(..., 3) axis-angle -> (..., 6) first two columns of the rotation matrix (continuous input)."""
    R = axis_angle_to_matrix(r)
    return torch.cat([R[..., :, 0], R[..., :, 1]], dim=-1)


def sample_r0_train(r_gt: Tensor, sigma: float, *, generator: torch.Generator | None = None) -> Tensor:
    """Training r0: ground-truth axis-angle (B, 3) + zero-mean Gaussian noise (std `sigma` rad per
    component, released code: 0.2), wrapped to angle in [0, pi] -> (B, 3)."""
    gen_device = generator.device if generator is not None else r_gt.device
    noise = torch.randn(r_gt.shape, generator=generator, device=gen_device, dtype=r_gt.dtype).to(r_gt.device)
    return wrap_axis_angle(r_gt + sigma * noise)


def sample_r0_test(
    n: int, *, generator: torch.Generator | None = None, dtype=torch.float32, device=None
) -> Tensor:
    """Test r0: n rotations uniform on SO(3) as axis-angle (n, 3), angle in [0, pi]."""
    gen_device = generator.device if generator is not None else device
    R = random_rotations(n, generator=generator, dtype=dtype, device=gen_device)
    return matrix_to_axis_angle(R).to(device)


class GeneratorOutput(NamedTuple):
    """q (B, 7) rad = q_r, t (B, 3) m, r (B, 3) axis-angle (angle in [0, pi]); the raw residuals."""

    q: Tensor
    t: Tensor
    r: Tensor
    dq: Tensor
    dt: Tensor
    dr: Tensor


class ResidualBlock(nn.Module):
    """h -> relu(h + W2 dropout(relu(W1 h)))."""

    def __init__(self, dim: int, dropout: float = 0.0):
        super().__init__()
        self.fc1 = nn.Linear(dim, dim)
        self.fc2 = nn.Linear(dim, dim)
        self.drop = nn.Dropout(dropout)
        self.act = nn.ReLU()

    def forward(self, h: Tensor) -> Tensor:
        return self.act(h + self.fc2(self.drop(self.act(self.fc1(h)))))


class GraspGenerator(nn.Module):
    """Residual MLP: cat(relu(W_f E(I)), q_c, t_init / t_scale, rot(r0)) -> hidden -> n_blocks -> 13.

    The 13 outputs are (dq 7, dt 3, dr 3) in network units, multiplied by `delta_scale_q` (rad),
    `delta_scale_t` (m) and `delta_scale_r` (rad). `joint_residual="spread"` learns only the spread
    residual (the released code: the fingers are left to the refinement layer); `"all"` all 7.
    `feature_proj=0` feeds E(I) unprojected.
    """

    def __init__(
        self,
        feature_dim: int,
        *,
        dof: int = 7,
        feature_proj: int = 128,
        hidden: int = 512,
        n_blocks: int = 2,
        dropout: float = 0.0,
        rot_input: str = "axis_angle",
        rot_update: str = "add",
        joint_residual: str = "all",
        t_scale: float = 0.1,
        delta_scale_q: float = 1.0,
        delta_scale_t: float = 0.1,
        delta_scale_r: float = 1.0,
        out_init_scale: float = 1e-3,
    ):
        super().__init__()
        for key, val, allowed in (
            ("rot_input", rot_input, ROT_INPUTS),
            ("rot_update", rot_update, ROT_UPDATES),
            ("joint_residual", joint_residual, JOINT_RESIDUALS),
        ):
            if val not in allowed:
                raise ValueError(f"model.generator.{key} must be one of {allowed}, got {val!r}")
        self.dof = int(dof)
        self.feature_dim = int(feature_dim)
        self.rot_input, self.rot_update, self.joint_residual = rot_input, rot_update, joint_residual
        self.t_scale = float(t_scale)
        self.feature_fc = nn.Linear(self.feature_dim, int(feature_proj)) if feature_proj else None
        f = int(feature_proj) if feature_proj else self.feature_dim
        in_dim = f + self.dof + 3 + (6 if rot_input == "matrix6d" else 3)
        self.fc_in = nn.Linear(in_dim, int(hidden))
        self.blocks = nn.Sequential(*[ResidualBlock(int(hidden), dropout) for _ in range(int(n_blocks))])
        self.fc_out = nn.Linear(int(hidden), self.dof + 6)
        nn.init.uniform_(self.fc_out.weight, -out_init_scale, out_init_scale)
        nn.init.zeros_(self.fc_out.bias)
        scale = torch.cat(
            [
                torch.full((self.dof,), float(delta_scale_q)),
                torch.full((3,), float(delta_scale_t)),
                torch.full((3,), float(delta_scale_r)),
            ]
        )
        if joint_residual == "spread":
            scale[1 : self.dof] = 0.0  # spread is q[0] (docs/conventions.md)
        self.register_buffer("out_scale", scale)

    def forward(self, feature: Tensor, q_c: Tensor, t_init: Tensor, r0: Tensor) -> GeneratorOutput:
        """feature (B, F), q_c (B, 7) rad, t_init (B, 3) m, r0 (B, 3) axis-angle -> GeneratorOutput."""
        f = torch.relu(self.feature_fc(feature)) if self.feature_fc is not None else feature
        rot = rotation_6d(r0) if self.rot_input == "matrix6d" else r0
        h = torch.relu(self.fc_in(torch.cat([f, q_c, t_init / self.t_scale, rot], dim=-1)))
        out = self.fc_out(self.blocks(h)) * self.out_scale.to(h.dtype)
        dq, dt, dr = out.split([self.dof, 3, 3], dim=-1)
        if self.rot_update == "compose":
            r = matrix_to_axis_angle(axis_angle_to_matrix(dr) @ axis_angle_to_matrix(r0))
        else:
            r = wrap_axis_angle(r0 + dr)
        return GeneratorOutput(q=q_c + dq, t=t_init + dt, r=r, dq=dq, dt=dt, dr=dr)
