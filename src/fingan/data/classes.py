"""The seven grasp types of the paper; defined once in `fingan.model.classes`."""

from ..model.classes import GRASP_CLASSES, NUM_CLASSES, class_index, multi_hot

CLASS_INDEX = {name: i for i, name in enumerate(GRASP_CLASSES)}

__all__ = ["GRASP_CLASSES", "NUM_CLASSES", "CLASS_INDEX", "class_index", "multi_hot"]
