"""Camera maths for the PyBullet renders: viewpoints, intrinsics, extrinsics, depth conversion.

Conventions (all of `fingan.render`):
- Camera frame is OpenCV-style: +x right, +y down, +z forward (the optical axis).
  `T_world_camera` (4, 4) maps camera coordinates to world (= object) coordinates, metres.
- Pixel coordinates (u, v) = (column, row) with pixel *centres* at integer values, so pixel
  ``image[i, j]`` sits at (u, v) = (j, i); row 0 is the top of the image.
- Depth is the z coordinate in the camera frame (distance along the optical axis, not along
  the ray), metres, float32; background pixels hold 0.0 (the usual "no return" value of depth
  sensors, and safe to feed to a network).
- PyBullet / OpenGL eye frame is x right, y up, z backward; the two differ by
  diag(1, -1, -1) (a 180 degree turn about x), applied in `opengl_view_matrix`.
All functions here are NumPy (float64 inside), batched over leading dimensions where noted.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

# OpenCV camera <-> OpenGL eye frame (its own inverse).
CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def intrinsics(width: int, height: int, fov_deg: float) -> np.ndarray:
    """(3, 3) pinhole K for PyBullet's TinyRenderer with *vertical* field of view `fov_deg`.

    fy = (H/2) / tan(fov/2) and fx = fy (square pixels: PyBullet's projection uses aspect W/H).
    The principal point is where TinyRenderer actually samples, measured on this renderer:
    it rasterises at integer screen coordinates with NDC x = 2 j / W - 1 and, after flipping
    its bottom-up rows, NDC y = 1 - 2 (i + 1) / H. In the integer-centre convention above
    that is cx = W/2 and cy = H/2 - 1 (not the textbook (W-1)/2, (H-1)/2).
    """
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    if not 0.0 < fov_deg < 180.0:
        raise ValueError(f"fov_deg must lie in (0, 180) degrees, got {fov_deg}")
    f = 0.5 * height / math.tan(math.radians(fov_deg) / 2.0)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0 - 1.0], [0.0, 0.0, 1.0]])


def opengl_projection_matrix(width: int, height: int, fov_deg: float, near: float, far: float) -> list[float]:
    """PyBullet's column-major 16-list projection for (vertical fov, aspect W/H, near, far)."""
    f = 1.0 / math.tan(math.radians(fov_deg) / 2.0)
    aspect = width / height
    P = np.array(
        [
            [f / aspect, 0.0, 0.0, 0.0],
            [0.0, f, 0.0, 0.0],
            [0.0, 0.0, (far + near) / (near - far), 2.0 * far * near / (near - far)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return P.T.reshape(-1).tolist()  # same as pybullet.computeProjectionMatrixFOV


def opengl_view_matrix(T_world_camera: np.ndarray) -> list[float]:
    """(4, 4) OpenCV-convention T_world_camera -> PyBullet's column-major 16-list view matrix.

    view = T_gl_world = diag(1,-1,-1,1) @ inv(T_world_camera).
    """
    T_gl_world = CV_TO_GL @ invert_transform(np.asarray(T_world_camera, dtype=np.float64))
    return T_gl_world.T.reshape(-1).tolist()


def invert_transform(T: np.ndarray) -> np.ndarray:
    """Rigid inverse of (..., 4, 4) transforms."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def fibonacci_sphere(n: int, *, seed: int | None = 0) -> np.ndarray:
    """(n, 3) unit directions, nearly uniform on the sphere (Fibonacci lattice).

    The lattice is turned by a rotation drawn from `seed` (uniform on SO(3)), so different seeds
    give different, equally even view sets and the same seed always gives the same set;
    ``seed=None`` keeps the canonical lattice (pole at +z).
    """
    if n < 1:
        raise ValueError(f"need at least one viewpoint, got n={n}")
    k = np.arange(n, dtype=np.float64) + 0.5
    z = 1.0 - 2.0 * k / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = k * math.pi * (3.0 - math.sqrt(5.0))  # golden angle
    dirs = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)
    if seed is not None:
        dirs = dirs @ Rotation.random(random_state=np.random.default_rng(seed)).as_matrix().T
    return dirs


def look_at(
    eye: np.ndarray, target: np.ndarray, up: np.ndarray | None = None, *, pole_cos: float = 0.99
) -> np.ndarray:
    """(..., 4, 4) OpenCV-convention T_world_camera for cameras at `eye` looking at `target`.

    eye, target (..., 3) metres; up (3,) world up (default +z): image "up" (-y_camera) is the
    component of `up` orthogonal to the optical axis. Where the axis is within
    acos(pole_cos) (about 8 degrees) of `up`, world +y is used instead, so cameras near the
    poles never get a degenerate frame.
    """
    eye = np.asarray(eye, dtype=np.float64)
    target = np.broadcast_to(np.asarray(target, dtype=np.float64), eye.shape)
    up = np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    z = target - eye
    dist = np.linalg.norm(z, axis=-1, keepdims=True)
    if np.any(dist < 1e-12):
        raise ValueError("look_at: eye and target coincide; the camera needs a distance > 0")
    z = z / dist
    alt = np.array([0.0, 1.0, 0.0]) if abs(up[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    ups = np.where(np.abs(z @ up)[..., None] > pole_cos, alt, up)
    x = np.cross(z, ups)  # right = forward x up (y down = -up)
    x /= np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(z, x)
    T = np.zeros(eye.shape[:-1] + (4, 4))
    T[..., :3, 0], T[..., :3, 1], T[..., :3, 2], T[..., :3, 3] = x, y, z, eye
    T[..., 3, 3] = 1.0
    return T


def distance_for_fill(radius: float, fov_deg: float, width: int, height: int, fill: float) -> float:
    """Camera distance at which a sphere of `radius` appears with radius `fill` x half the image.

    The sphere's silhouette has angular radius asin(r/d); asking tan of it to be
    fill * tan(fov_min/2), with fov_min the narrower of the two image fields of view, gives
    d = r / sin(atan(fill * tan(fov_min/2))). fill in (0, 1] keeps the whole sphere (hence the
    whole object) inside the image.
    """
    if not 0.0 < fill <= 1.0:
        raise ValueError(f"fill must lie in (0, 1], got {fill}")
    if radius <= 0.0:
        raise ValueError(f"object radius must be positive, got {radius}")
    tan_half = math.tan(math.radians(fov_deg) / 2.0) * min(1.0, width / height)
    return radius / math.sin(math.atan(fill * tan_half))


def depth_buffer_to_metres(zbuf: np.ndarray, near: float, far: float) -> np.ndarray:
    """OpenGL depth buffer values in [0, 1] -> camera-z depth in metres (float32).

    With z_ndc = 2 z_b - 1 and the standard perspective projection,
    depth = 2 n f / (f + n - z_ndc (f - n)) = f n / (f - (f - n) z_b).
    Pixels the far plane clears to (z_b >= 1, i.e. nothing drawn) get 0.0.
    """
    zb = np.asarray(zbuf, dtype=np.float64)
    depth = far * near / (far - (far - near) * np.minimum(zb, 1.0))
    # TinyRenderer clears to 1.0000001; anything at or behind the far plane is background.
    return np.where(zb < 1.0 - 1e-7, depth, 0.0).astype(np.float32)


def project_points(
    points: np.ndarray, K: np.ndarray, T_world_camera: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Project world points into pixels.

    points (..., N, 3) metres; K (3, 3); T_world_camera (..., 4, 4) (broadcast against points'
    leading dims). Returns uv (..., N, 2) in the integer-centre pixel convention (u = column,
    v = row) and z (..., N) camera depth in metres (z <= 0: behind the camera).
    """
    T_cw = invert_transform(T_world_camera)
    p = np.asarray(points, dtype=np.float64)
    pc = np.einsum("...ij,...nj->...ni", T_cw[..., :3, :3], p) + T_cw[..., None, :3, 3]
    z = pc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.einsum("ij,...nj->...ni", K[:2, :2], pc[..., :2] / z[..., None]) + K[:2, 2]
    return uv, z


def depth_to_points(
    depth: np.ndarray, mask: np.ndarray | None, K: np.ndarray, T_world_camera: np.ndarray
) -> np.ndarray:
    """Back-project depth pixels into world (object-frame) points.

    depth (H, W) or (V, H, W) metres (camera z); mask same shape, bool, or None for
    "every pixel with depth > 0"; K (3, 3); T_world_camera (4, 4) or (V, 4, 4).
    Returns (P, 3) float32 metres, the selected pixels of all views stacked in view, row,
    column order. Pixel (i, j) goes through (u, v) = (j, i):
    X = (u - cx) z / fx, Y = (v - cy) z / fy, Z = z in the camera frame.
    """
    depth = np.asarray(depth)
    single = depth.ndim == 2
    if single:
        depth = depth[None]
        T_world_camera = np.asarray(T_world_camera)[None]
        mask = None if mask is None else np.asarray(mask)[None]
    if depth.ndim != 3:
        raise ValueError(f"depth must be (H, W) or (V, H, W), got shape {depth.shape}")
    T_world_camera = np.asarray(T_world_camera, dtype=np.float64)
    if T_world_camera.shape != (depth.shape[0], 4, 4):
        raise ValueError(
            f"T_world_camera must be (V, 4, 4) = ({depth.shape[0]}, 4, 4), got {T_world_camera.shape}"
        )
    sel = depth > 0 if mask is None else (np.asarray(mask, dtype=bool) & (depth > 0))
    view, row, col = np.nonzero(sel)
    z = depth[view, row, col].astype(np.float64)
    pc = np.stack([(col - K[0, 2]) * z / K[0, 0], (row - K[1, 2]) * z / K[1, 1], z], axis=-1)
    T = T_world_camera[view]
    pw = np.einsum("pij,pj->pi", T[:, :3, :3], pc) + T[:, :3, 3]
    return pw.astype(np.float32)
