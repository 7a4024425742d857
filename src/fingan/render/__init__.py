"""RGB-D renders of objects (PyBullet TinyRenderer): views, masks, metric depth, cameras.

Conventions: OpenCV camera axes (x right, y down, z forward), integer pixel centres,
depth = camera z in metres with background 0. See `fingan.render.camera`.
"""

from .camera import (
    depth_buffer_to_metres,
    depth_to_points,
    distance_for_fill,
    fibonacci_sphere,
    intrinsics,
    invert_transform,
    look_at,
    opengl_projection_matrix,
    opengl_view_matrix,
    project_points,
)
from .renderer import LightConfig, Renderer, RenderSet, write_obj

__all__ = [
    "LightConfig",
    "Renderer",
    "RenderSet",
    "write_obj",
    "depth_buffer_to_metres",
    "depth_to_points",
    "distance_for_fill",
    "fibonacci_sphere",
    "intrinsics",
    "invert_transform",
    "look_at",
    "opengl_projection_matrix",
    "opengl_view_matrix",
    "project_points",
]
