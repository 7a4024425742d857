"""Grasp-type labels and the generated training dataset (generation, cache, its one reader `GraspDataset`)."""

from .classes import CLASS_INDEX, GRASP_CLASSES, NUM_CLASSES, class_index, multi_hot
from .dataset import GraspDataset, collate, read_manifest, resolve_dataset_root
from .generation import dataset_folder, generation_hash, run_generate

__all__ = [
    "CLASS_INDEX",
    "GRASP_CLASSES",
    "NUM_CLASSES",
    "class_index",
    "multi_hot",
    "GraspDataset",
    "collate",
    "read_manifest",
    "resolve_dataset_root",
    "dataset_folder",
    "generation_hash",
    "run_generate",
]
