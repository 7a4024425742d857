"""`GraspDataset`: the generated dataset (docs/conventions.md, "Generated dataset") as a torch Dataset.

One item per (view, grasp) pair of an object: every selected view of the object is paired with
every stored grasp of it.  Items (torch tensors):
  rgb (H,W,3) uint8, depth (H,W) float32 m (0 = background), mask (H,W) bool, K (3,3) float32,
  T_world_camera (4,4) float32 (world = object frame, OpenCV camera axes), object_index () long
  (into `object_names`), view_index () long, grasp_pose (4,4) float32 T_object_palm, q (7,) float32
  closed joints, grasp_class () long, feasible (7,) bool, center (3,) float32 centre of mass.
The default `torch.utils.data.default_collate` stacks them (`collate` is that function).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset, default_collate

from .classes import GRASP_CLASSES

collate = default_collate

_VIEW_KEYS = ("rgb", "depth", "mask", "T_world_camera")
_KEEP_KEYS = _VIEW_KEYS + ("K", "grasp_pose", "grasp_q", "grasp_class", "feasible", "center_of_mass")


class GraspDataset(Dataset):
    """Generated grasps with their renders.

    root: the cache folder holding manifest.json (`fingan.data.generation.dataset_folder(cfg)`);
    split: "train" | "unseen" | None (all objects with status done); views: "train" (all but the
    last `val_views` views), "val" (the last `val_views`) or "all".  Objects without grasps give
    no items but keep their place in `object_names`.  `cache_objects` keeps each object's arrays in
    memory after its first item (npz files are compressed; reloading per item would be slow).

    Attributes: object_names (list[str]), objects (per-object manifest metadata, same order, plus
    `name`), class_joint_means (7,7) float32 tensor, classes, val_views, manifest.
    """

    def __init__(self, root: str | Path, split: str | None = "train", views: str = "train", *,
                 cache_objects: bool = True):
        self.root = Path(root)
        path = self.root / "manifest.json"
        if not path.exists():
            raise FileNotFoundError(f"no manifest.json in {self.root}: generate the dataset first "
                                    f"(python -m fingan.generate ...) and pass its cache folder")
        self.manifest = json.loads(path.read_text())
        if int(self.manifest.get("format_version", -1)) != 1:
            raise ValueError(f"{path}: format_version {self.manifest.get('format_version')} is not 1")
        if views not in ("train", "val", "all"):
            raise ValueError(f"views must be 'train', 'val' or 'all', got {views!r}")
        self.split, self.views = split, views
        self.classes = list(self.manifest.get("classes", GRASP_CLASSES))
        self.class_joint_means = torch.tensor(self.manifest["class_joint_means"], dtype=torch.float32)
        self.val_views = int(self.manifest.get("val_views", self.manifest["config"]["generate"]["val_views"]))
        entries = sorted((n, e) for n, e in self.manifest["objects"].items()
                         if e.get("status") == "done" and (split is None or e.get("split") == split))
        self.object_names = [n for n, _ in entries]
        self.objects = [{"name": n, **e} for n, e in entries]
        self._view_ids, counts = [], []
        for _, e in entries:
            V = int(e["n_views"])
            ids = np.arange(V)
            if views == "train":
                ids = ids[: max(V - self.val_views, 0)]
            elif views == "val":
                ids = ids[max(V - self.val_views, 0):]
            self._view_ids.append(ids)
            counts.append(len(ids) * int(e["n_grasps"]))
        self._cum = np.cumsum([0] + counts)
        self._cache_objects = cache_objects
        self._cache: dict[int, dict[str, np.ndarray]] = {}

    def __len__(self) -> int:
        return int(self._cum[-1])

    def object_arrays(self, i: int) -> dict[str, np.ndarray]:
        """The npz arrays of object i (cached when `cache_objects`)."""
        if i in self._cache:
            return self._cache[i]
        with np.load(self.root / self.objects[i]["file"]) as z:
            arrays = {k: z[k] for k in z.files}
        if self._cache_objects:
            self._cache[i] = arrays
        return arrays

    def locate(self, index: int) -> tuple[int, int, int]:
        """(object index, view index in the npz, grasp index) of item `index`."""
        if index < 0:
            index += len(self)
        if not 0 <= index < len(self):
            raise IndexError(f"index {index} out of range for {len(self)} items")
        o = int(np.searchsorted(self._cum, index, side="right") - 1)
        local = index - int(self._cum[o])
        G = int(self.objects[o]["n_grasps"])
        return o, int(self._view_ids[o][local // G]), local % G

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        o, v, g = self.locate(int(index))
        a = self.object_arrays(o)
        return {
            "rgb": torch.from_numpy(np.ascontiguousarray(a["rgb"][v])),
            "depth": torch.from_numpy(np.ascontiguousarray(a["depth"][v])),
            "mask": torch.from_numpy(np.ascontiguousarray(a["mask"][v])),
            "K": torch.from_numpy(a["K"].astype(np.float32)),
            "T_world_camera": torch.from_numpy(a["T_world_camera"][v].astype(np.float32)),
            "object_index": torch.tensor(o, dtype=torch.long),
            "view_index": torch.tensor(v, dtype=torch.long),
            "grasp_pose": torch.from_numpy(a["grasp_pose"][g].astype(np.float32)),
            "q": torch.from_numpy(a["grasp_q"][g].astype(np.float32)),
            "grasp_class": torch.tensor(int(a["grasp_class"][g]), dtype=torch.long),
            "feasible": torch.from_numpy(a["feasible"].astype(bool)),
            "center": torch.from_numpy(a["center_of_mass"].astype(np.float32)),
        }

    def object_metadata(self, i: int) -> dict[str, Any]:
        """Manifest entry of object i plus its centre of mass, max radius and extents."""
        a = self.object_arrays(i)
        return {**self.objects[i], "center_of_mass": a["center_of_mass"].tolist(),
                "max_radius": float(a["max_radius"]), "extents": a["extents"].tolist()}

    def __repr__(self) -> str:
        return (f"GraspDataset({self.root.name}, split={self.split}, views={self.views}, "
                f"objects={len(self.object_names)}, items={len(self)})")
