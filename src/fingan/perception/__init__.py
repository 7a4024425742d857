"""Perception front end: one RGB-D view of an object on a table -> segmented cloud -> completed mesh.

- `render_scene` (scene.py): table, object dropped and settled (PyBullet), a camera (`camera=d435`) at
  45 degrees, RGB-D with the depth-noise model (noise.py), the renderer's mask and the true pose;
- `segment_depth` (segmentation.py): own RANSAC table plane, background removal, largest DBSCAN cluster;
- `complete` (completion.py) on the camera-aligned `VoxelGrid` (grid.py): baselines `none` and `mirror`,
  a registry for learned completers; `occupancy_to_mesh` gives the watertight mesh;
- cnn.py: the learned completer `cnn` (a 3D CNN encoder-decoder), its training data and training;
- metrics.py: mask IoU, volumetric IoU, Chamfer (mm); command.py: `python -m fingan.complete`.
"""

from .camera import CameraView, table_view_pose
from .cnn import CompletionNet, load_completion_net, train_completion
from .completion import COMPLETERS, Completion, PartialView, complete, completed_object, register_completer
from .grid import VoxelGrid, occupancy_to_mesh, voxelize
from .metrics import chamfer_mm, chamfer_points, mask_iou, volumetric_iou
from .noise import apply_depth_noise
from .scene import SceneView, render_scene
from .segmentation import Segmentation, fit_plane_ransac, segment_depth

__all__ = [
    "CameraView",
    "table_view_pose",
    "CompletionNet",
    "load_completion_net",
    "train_completion",
    "COMPLETERS",
    "Completion",
    "PartialView",
    "complete",
    "completed_object",
    "register_completer",
    "VoxelGrid",
    "occupancy_to_mesh",
    "voxelize",
    "chamfer_mm",
    "chamfer_points",
    "mask_iou",
    "volumetric_iou",
    "apply_depth_noise",
    "SceneView",
    "render_scene",
    "Segmentation",
    "fit_plane_ransac",
    "segment_depth",
]
