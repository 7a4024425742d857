"""The Multi-FinGAN networks in one module (encoder, classifier, generator, critic) and the builders.

`build_model(cfg.model, cfg.encoder)` is what training, sampling and evaluation call. The class
prior `q_c` (mean joint vector per grasp class over the training grasps) is a buffer, so it
travels with checkpoints; the data stage computes it and calls `set_class_joints`.
The finger refinement layer and the geometric losses live elsewhere (they need the hand model).
"""

from __future__ import annotations

from typing import Any

import torch
from torch import Tensor, nn

from .classes import GRASP_CLASSES
from .classifier import GraspTypeClassifier
from .critic import GraspCritic
from ..schemas import ClassifierConfig, CriticConfig, GeneratorConfig, ModelConfig, settings
from .encoders import build_encoder
from .generator import GeneratorOutput, GraspGenerator, sample_r0_test, sample_r0_train


def build_classifier(cfg: Any, in_dim: int) -> GraspTypeClassifier:
    """`cfg.model.classifier` -> GraspTypeClassifier on an `in_dim` feature."""
    s = settings(ClassifierConfig, cfg)
    return GraspTypeClassifier(
        in_dim,
        num_classes=s.num_classes,
        hidden=tuple(s.hidden),
        dropout=s.dropout,
        threshold=s.threshold,
        class_choice=s.class_choice,
    )


def build_generator(cfg: Any, feature_dim: int, dof: int = 7) -> GraspGenerator:
    """`cfg.model.generator` -> GraspGenerator taking an `feature_dim` image feature."""
    s = settings(GeneratorConfig, cfg)
    return GraspGenerator(
        feature_dim,
        dof=dof,
        feature_proj=s.feature_proj,
        hidden=s.hidden,
        n_blocks=s.n_blocks,
        dropout=s.dropout,
        rot_input=s.rot_input,
        rot_update=s.rot_update,
        joint_residual=s.joint_residual,
        t_scale=s.t_scale,
        delta_scale_q=s.delta_scale.q,
        delta_scale_t=s.delta_scale.t,
        delta_scale_r=s.delta_scale.r,
        out_init_scale=s.out_init_scale,
    )


def build_critic(cfg: Any, feature_dim: int, dof: int = 7) -> GraspCritic:
    """`cfg.model.critic` -> GraspCritic (conditioned on the feature when `condition_on_image`)."""
    s = settings(CriticConfig, cfg)
    return GraspCritic(
        dof=dof,
        hidden=tuple(s.hidden),
        layer_norm=s.layer_norm,
        joints=s.joints,
        rotation=s.rotation,
        t_scale=s.t_scale,
        context_dim=feature_dim if s.condition_on_image else 0,
        context_proj=s.context_proj,
    )


class MultiFinGAN(nn.Module):
    """Encoder E, classifier, generator G and critic D of Multi-FinGAN, plus the class prior q_c.

    Attributes: `encoder` (has `preprocess`, `out_dim`), `classifier`, `generator`, `critic`,
    `class_joints` (C, 7) buffer, `r0_sigma` (training noise on the ground-truth rotation, rad).
    """

    def __init__(
        self,
        encoder: nn.Module,
        classifier: GraspTypeClassifier,
        generator: GraspGenerator,
        critic: GraspCritic,
        *,
        r0_sigma: float = 0.2,
        class_joints: Tensor | None = None,
    ):
        super().__init__()
        self.encoder, self.classifier, self.generator, self.critic = encoder, classifier, generator, critic
        self.r0_sigma = float(r0_sigma)
        # NaN until the data stage provides the per-class mean joint vectors (checked on use)
        self.register_buffer(
            "class_joints", torch.full((classifier.num_classes, generator.dof), float("nan"))
        )
        if class_joints is not None:
            self.set_class_joints(class_joints)

    def set_class_joints(self, q_c: Tensor) -> None:
        """q_c (C, 7) rad: mean joint vector of each grasp class (GRASP_CLASSES order) in the training set."""
        q_c = torch.as_tensor(q_c, dtype=self.class_joints.dtype, device=self.class_joints.device)
        if q_c.shape != self.class_joints.shape:
            raise ValueError(
                f"class joints must be {tuple(self.class_joints.shape)} (classes x joints), "
                f"got {tuple(q_c.shape)}"
            )
        if not torch.isfinite(q_c).all():
            raise ValueError(
                "class joints contain NaN/inf (a class with no training grasp?); "
                "fill those rows, e.g. with the overall mean joint vector"
            )
        self.class_joints.copy_(q_c)

    def class_prior(self, classes: Tensor) -> Tensor:
        """(B,) long class indices -> (B, 7) q_c."""
        if not torch.isfinite(self.class_joints).all():
            raise RuntimeError(
                "MultiFinGAN.class_joints is not set: call model.set_class_joints(q_c) with the "
                f"per-class mean joint vectors ({len(GRASP_CLASSES)} x 7) of the training grasps"
            )
        return self.class_joints[classes]

    def encode(self, images: Tensor) -> Tensor:
        """Preprocessed images (B, C, S, S) (`encoder.preprocess`) -> (B, F) feature."""
        return self.encoder(images)

    def generate(self, feature: Tensor, classes: Tensor, t_init: Tensor, r0: Tensor) -> GeneratorOutput:
        """feature (B, F), classes (B,), t_init (B, 3), r0 (B, 3) -> coarse grasp (q_r, t, r)."""
        return self.generator(feature, self.class_prior(classes), t_init, r0)

    def training_r0(self, r_gt: Tensor, *, generator: torch.Generator | None = None) -> Tensor:
        """(B, 3) ground-truth axis-angle -> noisy r0 (std `r0_sigma`)."""
        return sample_r0_train(r_gt, self.r0_sigma, generator=generator)

    def sample(
        self,
        images: Tensor,
        t_init: Tensor,
        n: int,
        *,
        generator: torch.Generator | None = None,
        class_choice: str | None = None,
    ) -> dict[str, Tensor]:
        """Test-time sampling: n grasps per image with uniform random r0 and a drawn valid class.

        images (B, C, S, S) preprocessed, t_init (B, 3) object centres -> dict with `feature` (B, F),
        `logits` (B, 7), `classes` (B*n,), `r0` (B*n, 3) and `q`, `t`, `r` (B*n, ...) rows grouped
        per image (image i owns rows i*n .. i*n+n-1). Call `model.eval()` first (BatchNorm in the
        encoder) and wrap in `torch.no_grad()` when no gradient is needed.
        """
        feature = self.encode(images)
        logits = self.classifier(feature)
        rep_logits = logits.repeat_interleave(n, 0)
        classes = self.classifier.choose(rep_logits, generator=generator, mode=class_choice)
        r0 = sample_r0_test(
            rep_logits.shape[0], generator=generator, dtype=feature.dtype, device=feature.device
        )
        out = self.generate(feature.repeat_interleave(n, 0), classes, t_init.repeat_interleave(n, 0), r0)
        return {
            "feature": feature,
            "logits": logits,
            "classes": classes,
            "r0": r0,
            "q": out.q,
            "t": out.t,
            "r": out.r,
        }


def build_model(cfg_model: Any, cfg_encoder: Any, *, dof: int = 7) -> MultiFinGAN:
    """`cfg.model` (conf/model/multifingan.yaml) and `cfg.encoder` (conf/encoder/*.yaml) -> MultiFinGAN."""
    encoder = build_encoder(cfg_encoder)
    f = int(encoder.out_dim)
    s = settings(ModelConfig, cfg_model)
    return MultiFinGAN(
        encoder,
        build_classifier(s.classifier, f),
        build_generator(s.generator, f, dof),
        build_critic(s.critic, f, dof),
        r0_sigma=s.r0.train_sigma,
    )
