"""Multi-FinGAN networks: image encoders, grasp-type classifier, residual generator, WGAN-GP critic.

Build everything from config with `build_model(cfg.model, cfg.encoder)`; the parts are exported
for training code and tests. (Finger refinement and the geometric losses need the hand model and
live in their own modules.)
"""

from .classes import GRASP_CLASSES, NUM_CLASSES, class_index, multi_hot
from .classifier import (
    GraspTypeClassifier,
    choose_classes,
    classification_loss,
    multilabel_metrics,
    valid_classes,
)
from .critic import GraspCritic
from .encoders import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    ResNet50,
    ResNet50Encoder,
    SmallEncoder,
    build_encoder,
    load_resnet50_weights,
)
from .generator import (
    GeneratorOutput,
    GraspGenerator,
    rotation_6d,
    sample_r0_test,
    sample_r0_train,
    wrap_axis_angle,
)
from .network import MultiFinGAN, build_classifier, build_critic, build_generator, build_model
from .wgan import critic_loss, generator_adversarial_loss, gradient_penalty

__all__ = [
    "GRASP_CLASSES",
    "NUM_CLASSES",
    "class_index",
    "multi_hot",
    "GraspTypeClassifier",
    "choose_classes",
    "classification_loss",
    "multilabel_metrics",
    "valid_classes",
    "GraspCritic",
    "IMAGENET_MEAN",
    "IMAGENET_STD",
    "ResNet50",
    "ResNet50Encoder",
    "SmallEncoder",
    "build_encoder",
    "load_resnet50_weights",
    "GeneratorOutput",
    "GraspGenerator",
    "rotation_6d",
    "sample_r0_test",
    "sample_r0_train",
    "wrap_axis_angle",
    "MultiFinGAN",
    "build_classifier",
    "build_critic",
    "build_generator",
    "build_model",
    "critic_loss",
    "generator_adversarial_loss",
    "gradient_penalty",
]
