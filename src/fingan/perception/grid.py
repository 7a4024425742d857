"""The completion voxel grid: a cube of R^3 voxels (R = 40 as in Varley et al. 2017) aligned with the
camera axes, placed from the partial cloud alone. Every completer (the baselines here, a 3D CNN later)
reads and writes occupancy on this grid, so `VoxelGrid.from_cloud` + `voxelize` are the network's input
and `occupancy_to_mesh` turns any (R, R, R) occupancy into the watertight mesh.

Index (i, j, k) runs along camera x (right), y (down), z (forward, away from the camera).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy import ndimage

from ..objects.mesh import marching_tetrahedra
from ..schemas import CompletionConfig, settings
from .camera import CameraView


@dataclass
class VoxelGrid:
    """origin (3,): camera-frame centre of voxel (0, 0, 0), m; pitch: voxel side, m; resolution R."""

    origin: np.ndarray
    pitch: float
    resolution: int

    @property
    def side(self) -> float:
        """The cube's side, m."""
        return self.pitch * self.resolution

    @classmethod
    def from_cloud(cls, cloud: np.ndarray, cfg: CompletionConfig | dict | None = None) -> "VoxelGrid":
        """The grid for a partial cloud (P, 3) in the camera frame.

        Side = grid_scale x the cloud's largest extent, clipped to [min_side, max_side]; centred on the
        cloud's bounding box across the image (x, y); along the view (z) the cube starts two voxels in
        front of the nearest point, since the unseen part of the object lies behind what is seen.
        """
        c = settings(CompletionConfig, cfg)
        pts = np.asarray(cloud, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
            raise ValueError(f"VoxelGrid.from_cloud: need a non-empty (P, 3) cloud, got {pts.shape}")
        if c.resolution < 4:
            raise ValueError(f"completion.resolution must be >= 4, got {c.resolution}")
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        side = float(np.clip(c.grid_scale * float((hi - lo).max()), c.min_side, c.max_side))
        pitch = side / c.resolution
        start = np.array([(lo[0] + hi[0] - side) / 2, (lo[1] + hi[1] - side) / 2, lo[2] - 2 * pitch])
        return cls(origin=start + pitch / 2, pitch=pitch, resolution=int(c.resolution))

    def centres(self) -> np.ndarray:
        """(R, R, R, 3) camera-frame voxel centres, m."""
        r = np.arange(self.resolution, dtype=np.float64) * self.pitch
        gx, gy, gz = np.meshgrid(r, r, r, indexing="ij")
        return np.stack([gx, gy, gz], axis=-1) + self.origin

    def index(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera-frame points (N, 3) -> (ijk (N, 3) int64, inside (N,) bool)."""
        ijk = np.floor((np.asarray(points, np.float64) - (self.origin - self.pitch / 2)) / self.pitch)
        ijk = ijk.astype(np.int64)
        inside = ((ijk >= 0) & (ijk < self.resolution)).all(axis=1)
        return ijk, inside


def voxelize(points: np.ndarray, grid: VoxelGrid) -> np.ndarray:
    """(R, R, R) bool: the voxels holding at least one of the camera-frame points (N, 3)."""
    ijk, inside = grid.index(points)
    occ = np.zeros((grid.resolution,) * 3, dtype=bool)
    ijk = ijk[inside]
    occ[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
    return occ


def occupancy_to_mesh(
    occupancy: np.ndarray, grid: VoxelGrid, camera: CameraView | None = None, smooth: float = 0.7
) -> trimesh.Trimesh:
    """The watertight surface of an occupancy (R, R, R) (bool or probabilities in [0, 1]).

    The occupancy is padded with two empty voxels, blurred by a Gaussian of `smooth` voxels and cut
    at 0.5 by marching tetrahedra on the voxel centres (`fingan.objects.mesh.marching_tetrahedra`,
    closed and manifold by construction). Vertices are in the world frame when `camera` is given
    (else camera).
    """
    occ = np.asarray(occupancy, dtype=np.float64)
    R = grid.resolution
    if occ.shape != (R, R, R):
        raise ValueError(f"occupancy must be ({R}, {R}, {R}) for this grid, got {occ.shape}")
    if not (occ > 0.5).any():
        raise ValueError("occupancy_to_mesh: the occupancy is empty (nothing above 0.5)")
    field = np.pad(occ, 2)
    if smooth > 0:
        field = ndimage.gaussian_filter(field, float(smooth), mode="constant")
    # Only the occupied box (+ a margin of empty nodes) goes to the level set.
    nz = np.argwhere(field > 1e-3)
    lo = np.maximum(nz.min(axis=0) - 1, 0)
    hi = np.minimum(nz.max(axis=0) + 2, field.shape)
    field = field[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    origin = grid.origin + (lo - 2) * grid.pitch
    mesh = marching_tetrahedra(field, origin, grid.pitch, level=0.5)
    if camera is not None:
        mesh.apply_transform(camera.T_world_camera)
    return mesh
