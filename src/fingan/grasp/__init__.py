"""Grasp analysis: close the hand, find contacts, and score grasps.

The primary quality is the true Ferrari–Canny L1 epsilon (`epsilon_quality`); the metric the
released Multi-FinGAN evaluation called epsilon is kept as `legacy_epsilon` for comparison.
"""

from .close import close_fingers, finger_geometry
from .contacts import Contacts, find_contacts
from .scoring import GraspRecord, evaluate_grasps
from .fields import MultiObjectField, SingleObjectField, TableField, as_field
from .interpenetration import interpenetration_volume
from .legacy import legacy_epsilon, legacy_epsilon_batch
from .quality import (
    contact_wrenches,
    epsilon_quality,
    epsilon_quality_batch,
    volume_quality,
    wrench_space_quality,
)

__all__ = [
    "close_fingers",
    "finger_geometry",
    "Contacts",
    "find_contacts",
    "GraspRecord",
    "evaluate_grasps",
    "MultiObjectField",
    "SingleObjectField",
    "TableField",
    "as_field",
    "interpenetration_volume",
    "legacy_epsilon",
    "legacy_epsilon_batch",
    "contact_wrenches",
    "epsilon_quality",
    "epsilon_quality_batch",
    "volume_quality",
    "wrench_space_quality",
]
