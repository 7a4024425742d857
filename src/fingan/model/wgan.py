"""WGAN-GP losses (Gulrajani et al. 2017): critic loss, generator adversarial loss, gradient penalty.

Sign convention: the critic scores real grasps high. The critic minimises
`critic_loss = E[D(fake)] - E[D(real)]` (+ w_gp * gradient_penalty), the generator minimises
`generator_adversarial_loss = -E[D(fake)]` (this is L_disc, weighted by w_disc by the caller).
"""

from __future__ import annotations

from typing import Callable

import torch
from torch import Tensor


def critic_loss(d_real: Tensor, d_fake: Tensor) -> Tensor:
    """(B,) critic scores of real and generated grasps -> scalar E[D(fake)] - E[D(real)]."""
    return d_fake.mean() - d_real.mean()


def generator_adversarial_loss(d_fake: Tensor) -> Tensor:
    """(B,) critic scores of generated grasps -> scalar -E[D(fake)]."""
    return -d_fake.mean()


def gradient_penalty(
    critic: Callable[..., Tensor],
    real: Tensor,
    fake: Tensor,
    *,
    generator: torch.Generator | None = None,
    context: Tensor | None = None,
) -> Tensor:
    """WGAN-GP penalty E[(||grad_x D(x)||_2 - 1)^2] at x = eps * real + (1 - eps) * fake.

    real, fake: (B, D...) critic inputs (same layout, e.g. `GraspCritic.grasp_features`); one
    eps ~ U[0, 1) per sample from `generator`. Both inputs are detached (the penalty trains the
    critic only); the graph is kept (create_graph) so the penalty backpropagates to the critic's
    parameters. `context` is passed through to conditioned critics. lambda (w_gp) is applied by the
    caller. Returns a scalar.
    """
    if real.shape != fake.shape:
        raise ValueError(f"gradient_penalty: real {tuple(real.shape)} and fake {tuple(fake.shape)} differ")
    B = real.shape[0]
    gen_device = generator.device if generator is not None else real.device
    eps = torch.rand(
        (B,) + (1,) * (real.dim() - 1), generator=generator, device=gen_device, dtype=real.dtype
    ).to(real.device)
    x = (eps * real.detach() + (1 - eps) * fake.detach()).requires_grad_(True)
    out = critic(x) if context is None else critic(x, context)
    (grad,) = torch.autograd.grad(out.sum(), x, create_graph=True)
    # the tiny epsilon keeps the norm's gradient finite when grad = 0
    norm = torch.sqrt(grad.flatten(1).pow(2).sum(-1) + 1e-12)
    return (norm - 1).pow(2).mean()
