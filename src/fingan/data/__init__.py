"""Grasp-type labels and the generated training dataset (generation, cache, its one reader `GraspDataset`)."""

from .classes import CLASS_INDEX, GRASP_CLASSES, NUM_CLASSES, class_index, multi_hot
from .dataset import GraspDataset, collate, read_manifest, resolve_dataset_root

__all__ = ["CLASS_INDEX", "GRASP_CLASSES", "NUM_CLASSES", "class_index", "multi_hot", "GraspDataset", "collate",
           "read_manifest", "resolve_dataset_root", "dataset_folder", "generation_hash", "run_generate"]


def __getattr__(name):  # generation pulls in the planner, renderer and joblib: import on use
    if name in ("dataset_folder", "generation_hash", "run_generate"):
        from . import generation

        return getattr(generation, name)
    raise AttributeError(name)
