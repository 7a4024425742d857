"""fingan.render: metric depth, masks, cameras and textures of the PyBullet TinyRenderer views."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest
import trimesh

from fingan.paths import shared_dir
from fingan.render import (
    Renderer,
    RenderSet,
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

BOX_EXTENTS = np.array([0.10, 0.16, 0.24])
BOX_CENTRE = np.array([0.01, -0.02, 0.03])  # off the origin, so frame mistakes show


@pytest.fixture(scope="module")
def renderer():
    with Renderer(128, 128, fov_deg=45.0, near=0.01, far=5.0) as r:
        yield r


def box_mesh() -> trimesh.Trimesh:
    m = trimesh.creation.box(BOX_EXTENTS)
    m.apply_translation(BOX_CENTRE)
    return m


def box_distance(points: np.ndarray) -> np.ndarray:
    """Exact unsigned distance from points (N, 3) to the surface of the box."""
    q = np.abs(points - BOX_CENTRE) - BOX_EXTENTS / 2
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return np.abs(outside + inside)


# -- pure camera maths --------------------------------------------------------------------------


def test_depth_formula_inverts_the_projection_matrix():
    near, far = 0.02, 7.0
    P = np.array(opengl_projection_matrix(64, 48, 50.0, near, far)).reshape(4, 4).T
    d = np.array([0.03, 0.1, 0.5, 1.234, 6.9])
    clip = P @ np.stack([np.zeros_like(d), np.zeros_like(d), -d, np.ones_like(d)])  # GL looks down -z
    zb = (clip[2] / clip[3] + 1.0) / 2.0
    np.testing.assert_allclose(depth_buffer_to_metres(zb, near, far), d, rtol=1e-6)
    assert depth_buffer_to_metres(np.array([1.0, 1.0000001]), near, far).tolist() == [0.0, 0.0]


def test_gl_matrices_match_pybullet():
    P = opengl_projection_matrix(96, 64, 40.0, 0.05, 3.0)
    np.testing.assert_allclose(P, pybullet.computeProjectionMatrixFOV(40.0, 96 / 64, 0.05, 3.0), atol=1e-6)
    eye, target, up = np.array([0.3, -0.4, 0.2]), np.array([0.01, 0.02, -0.03]), np.array([0.0, 0.0, 1.0])
    ours = opengl_view_matrix(look_at(eye, target, up))
    np.testing.assert_allclose(ours, pybullet.computeViewMatrix(eye, target, up), atol=1e-6)


def test_look_at_frames_are_opencv_and_safe_at_the_poles():
    eyes = np.concatenate([fibonacci_sphere(64, seed=1), [[0, 0, 1.0], [0, 0, -1.0], [1e-9, 0, 1.0]]]) * 0.7
    target = np.array([0.05, -0.02, 0.1])
    T = look_at(eyes + target, target)
    R = T[:, :3, :3]
    assert np.isfinite(T).all()
    np.testing.assert_allclose(R.transpose(0, 2, 1) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    # +z (forward) points at the target; +y (down) has a negative world-z part off the poles
    np.testing.assert_allclose(R[:, :, 2], -eyes / np.linalg.norm(eyes, axis=1, keepdims=True), atol=1e-12)
    off_pole = np.abs(eyes[:, 2] / 0.7) < 0.95
    assert (R[off_pole, 2, 1] < 0).all()
    np.testing.assert_allclose(invert_transform(T) @ T, np.broadcast_to(np.eye(4), T.shape), atol=1e-12)


def test_viewpoints_are_deterministic_even_and_seeded():
    a, b = fibonacci_sphere(100, seed=7), fibonacci_sphere(100, seed=7)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, fibonacci_sphere(100, seed=8))
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-12)
    assert np.linalg.norm(a.mean(0)) < 0.02  # balanced around the object
    cos = a @ a.T - 2 * np.eye(100)
    nearest = np.degrees(np.arccos(cos.max(1)))
    # an even set: nearest-neighbour angles all close to the mean spacing sqrt(4 pi / n) ~ 20 deg
    # (i.i.d. uniform directions spread from < 1 to ~ 30 deg)
    assert nearest.min() > 16.0 and nearest.max() < 22.0


def test_intrinsics_and_fill_distance():
    K = intrinsics(256, 192, 60.0)
    assert K[0, 0] == K[1, 1] == pytest.approx(96 / math.tan(math.radians(30)))
    assert (K[0, 2], K[1, 2]) == (128.0, 95.0)
    d = distance_for_fill(0.1, 60.0, 256, 256, 0.5)
    # silhouette radius f * tan(asin(r/d)) is fill * H/2
    assert 128 / math.tan(math.radians(30)) * math.tan(math.asin(0.1 / d)) == pytest.approx(64.0)


# -- renders ------------------------------------------------------------------------------------


def test_box_face_depth_is_exact(renderer):
    """A face perpendicular to the optical axis at distance d reads d - half extent at the centre."""
    d = 0.55
    axes = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
    T = look_at(BOX_CENTRE + d * axes, BOX_CENTRE)
    views = renderer.render_poses(box_mesh(), T)
    K = views.K
    ci, cj = int(K[1, 2]), int(K[0, 2])  # the pixel the optical axis goes through
    for k, axis in enumerate(axes):
        half = BOX_EXTENTS[np.argmax(np.abs(axis))] / 2
        assert views.depth[k, ci, cj] == pytest.approx(d - half, abs=1e-3)
        # the whole face is flat at that depth
        patch = views.depth[k, ci - 5 : ci + 6, cj - 5 : cj + 6]
        np.testing.assert_allclose(patch, d - half, atol=1e-3)
    assert views.depth.dtype == np.float32 and views.rgb.dtype == np.uint8 and views.mask.dtype == bool
    assert views.rgb.shape == (6, 128, 128, 3)


@pytest.mark.parametrize("shape", ["box", "sphere"])
def test_backprojected_depth_lies_on_the_surface(renderer, shape):
    mesh = box_mesh() if shape == "box" else trimesh.creation.icosphere(subdivisions=3, radius=0.07)
    views = renderer.render_views(mesh, 12, seed=3)
    pts = depth_to_points(views.depth, views.mask, views.K, views.T_world_camera)
    assert len(pts) > 12 * 500
    if shape == "box":
        dist = box_distance(pts.astype(np.float64))
    else:
        sample = pts[:: max(1, len(pts) // 4000)]
        dist = np.abs(trimesh.proximity.signed_distance(mesh, sample))
    assert np.quantile(dist, 0.98) < 2e-3, np.quantile(dist, [0.5, 0.9, 0.98])
    assert np.median(dist) < 2e-4
    # and the points come from the whole object, not one side of it
    np.testing.assert_allclose(pts.min(0), mesh.bounds[0], atol=3e-3)
    np.testing.assert_allclose(pts.max(0), mesh.bounds[1], atol=3e-3)


def test_single_view_back_projection_round_trips(renderer):
    views = renderer.render_views(box_mesh(), 2, seed=0)
    pts = depth_to_points(views.depth[1], views.mask[1], views.K, views.T_world_camera[1])
    uv, z = project_points(pts, views.K, views.T_world_camera[1])
    rows, cols = np.nonzero(views.mask[1] & (views.depth[1] > 0))
    np.testing.assert_allclose(uv, np.stack([cols, rows], 1), atol=1e-3)
    np.testing.assert_allclose(z, views.depth[1][rows, cols], rtol=1e-5)


def test_mask_covers_object_and_matches_sphere_silhouette():
    """Mask area of a centred sphere = pi rho^2 with rho = f tan(asin(r/d)) = fill * H/2."""
    fill = 0.6
    with Renderer(160, 160, fov_deg=40.0, near=0.01, far=5.0, fill=fill) as r:
        sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
        views = r.render_views(sphere, 6, seed=5)
    rho = fill * 80.0
    d = distance_for_fill(0.05, 40.0, 160, 160, fill)
    assert views.distance == pytest.approx(d)
    assert rho == pytest.approx(views.K[0, 0] * math.tan(math.asin(0.05 / d)))
    area = views.mask.reshape(6, -1).sum(1)
    np.testing.assert_allclose(area, math.pi * rho**2, rtol=0.02)
    valid = views.depth > 0
    assert not (valid & ~views.mask).any()  # mask ⊇ pixels with a depth
    assert (views.mask & ~valid).sum() <= 0.002 * views.mask.sum()
    # the silhouette sits on the projected centre (a centred sphere: exactly at (cx, cy))
    for k in range(6):
        rows, cols = np.nonzero(views.mask[k])
        uv, _ = project_points(np.zeros((1, 3)), views.K, views.T_world_camera[k])
        np.testing.assert_allclose([cols.mean(), rows.mean()], uv[0], atol=0.1)


def test_projection_lands_where_the_object_appears():
    """Off-centre small spheres: the mask centroid is the projection of the sphere's centre."""
    centres = np.array([[0.06, 0.0, 0.0], [0.0, -0.05, 0.04], [-0.04, 0.03, -0.05]])
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.012)
    with Renderer(192, 128, fov_deg=45.0, near=0.01, far=5.0) as r:  # non-square on purpose
        for c in centres:
            m = ball.copy()
            m.apply_translation(c)
            views = r.render_views(m, 5, seed=11, target=np.zeros(3), distance=0.35)
            uv, z = project_points(c[None], views.K, views.T_world_camera)
            for k in range(5):
                rows, cols = np.nonzero(views.mask[k])
                assert len(rows) > 50
                np.testing.assert_allclose([cols.mean(), rows.mean()], uv[k, 0], atol=0.3)
                # the depth there is the near side of the ball
                i, j = np.round(uv[k, 0, ::-1]).astype(int)
                assert views.depth[k, i, j] == pytest.approx(z[k, 0] - 0.012, abs=1.5e-3)


def test_same_seed_same_renders(renderer):
    a = renderer.render_views(box_mesh(), 4, seed=2)
    b = renderer.render_views(box_mesh(), 4, seed=2)
    c = renderer.render_views(box_mesh(), 4, seed=3)
    np.testing.assert_array_equal(a.T_world_camera, b.T_world_camera)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    np.testing.assert_array_equal(a.depth, b.depth)
    assert not np.allclose(a.T_world_camera, c.T_world_camera)


def test_texture_is_applied_with_the_right_orientation(renderer):
    """A 2x2 coloured texture on a UV-mapped square shows each colour in its own quadrant."""
    a = 0.1
    verts = np.array([[-a, -a, 0], [a, -a, 0], [a, a, 0], [-a, a, 0]], dtype=float)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    quad = trimesh.Trimesh(
        verts, [[0, 1, 2], [0, 2, 3]], process=False, visual=trimesh.visual.TextureVisuals(uv=uv)
    )
    tex = np.zeros((64, 64, 3), np.uint8)  # image row 0 = top = v 1 (OBJ convention)
    tex[:32, :32] = (255, 0, 0)  # top-left: red
    tex[:32, 32:] = (0, 255, 0)  # top-right: green
    tex[32:, :32] = (0, 0, 255)  # bottom-left: blue
    tex[32:, 32:] = (255, 255, 0)  # bottom-right: yellow
    T = look_at(np.array([[0.0, 0.0, 0.3]]), np.zeros(3), up=np.array([0.0, 1.0, 0.0]))
    textured = renderer.render_poses(quad, T, texture=tex)
    plain = renderer.render_poses(quad, T)
    assert textured.textured and not plain.textured
    img = textured.rgb[0].astype(int)
    ci, cj = int(textured.K[1, 2]), int(textured.K[0, 2])
    off = 15  # pixels into each quadrant; the square spans ~ +-50 px
    quadrant = {
        "red": img[ci - off, cj - off],
        "green": img[ci - off, cj + off],
        "blue": img[ci + off, cj - off],
        "yellow": img[ci + off, cj + off],
    }
    assert quadrant["red"].argmax() == 0 and quadrant["red"][1:].max() < 60
    assert quadrant["green"].argmax() == 1 and quadrant["green"][[0, 2]].max() < 60
    assert quadrant["blue"].argmax() == 2 and quadrant["blue"][:2].max() < 60
    assert min(quadrant["yellow"][:2]) > 150 and quadrant["yellow"][2] < 60
    grey = plain.rgb[0][plain.mask[0]].astype(int)
    assert np.abs(grey - grey[:, :1]).max() <= 2  # untextured: plain grey
    with pytest.raises(ValueError, match="UV"):
        renderer.render_poses(box_mesh(), T, texture=tex)


@pytest.mark.shared
def test_ycb_render_is_textured(renderer):
    path = shared_dir() / "datasets" / "ycb" / "003_cracker_box" / "google_16k" / "textured.obj"
    if not path.is_file():
        pytest.skip(f"shared YCB data not found at {path}")
    from_file = renderer.render_views(path, 4, seed=0)
    loaded = trimesh.load(path, force="mesh")
    from_trimesh = renderer.render_views(loaded, 4, seed=0)  # through our OBJ writer
    plain = renderer.render_views(trimesh.Trimesh(loaded.vertices, loaded.faces, process=False), 4, seed=0)
    assert from_file.textured and from_trimesh.textured and not plain.textured
    np.testing.assert_array_equal(from_file.T_world_camera, plain.T_world_camera)
    for views in (from_file, from_trimesh):
        obj = views.rgb[views.mask].astype(int)
        assert len(np.unique(obj, axis=0)) > 200  # not one flat colour
        assert obj.std(0).max() > 20
        assert (obj[:, 0] - obj[:, 1]).mean() > 40  # the red cracker box, not grey
    grey = plain.rgb[plain.mask].astype(int)
    assert np.abs(grey - grey[:, :1]).max() <= 2
    # the writer keeps UVs and texture: same picture as PyBullet's own OBJ loader
    assert np.abs(from_file.rgb.astype(int) - from_trimesh.rgb).mean() < 2.0
    np.testing.assert_array_equal(from_file.mask, plain.mask)


def test_save_load_round_trip(renderer, tmp_path):
    views = renderer.render_views(box_mesh(), 3, seed=4)
    path = views.save_npz(tmp_path / "sub" / "views.npz")
    assert sorted(p.name for p in path.parent.iterdir()) == ["views.npz"]  # no temporary left
    back = RenderSet.load_npz(path)
    for name in ("rgb", "depth", "mask", "K", "T_world_camera", "target"):
        np.testing.assert_array_equal(getattr(back, name), getattr(views, name))
        assert getattr(back, name).dtype == getattr(views, name).dtype
    assert (back.near, back.far, back.distance, back.seed, back.textured) == (
        views.near,
        views.far,
        views.distance,
        4,
        False,
    )
    np.testing.assert_allclose(
        back.T_camera_world @ back.T_world_camera, np.broadcast_to(np.eye(4), (3, 4, 4)), atol=1e-12
    )


def test_clear_errors(renderer, tmp_path):
    with pytest.raises(ValueError, match="clip planes"):
        renderer.render_views(box_mesh(), 2, distance=0.1)
    with pytest.raises(FileNotFoundError):
        renderer.render_views(tmp_path / "missing.obj", 2)
    with pytest.raises(TypeError, match="trimesh"):
        renderer.render_views(np.zeros((3, 3)), 2)
    r = Renderer(32, 32)
    r.close()
    r.close()  # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        r.render_views(box_mesh(), 1)


def test_from_config_and_path_with_scale(tmp_path):

    from fingan.schemas import group_config

    cfg = group_config("render", "default")
    cfg.width, cfg.height = 64, 48
    mm = box_mesh()
    mm.apply_scale(1000.0)  # a mesh file in millimetres
    mm.export(tmp_path / "box_mm.obj")
    with Renderer.from_config(cfg) as r:
        assert r.n_views == 100 and r.K.shape == (3, 3)
        views = r.render_views(tmp_path / "box_mm.obj", 3, seed=1, scale=1e-3)
    assert views.rgb.shape == (3, 48, 64, 3)
    pts = depth_to_points(views.depth, views.mask, views.K, views.T_world_camera)
    assert np.quantile(box_distance(pts.astype(np.float64)), 0.95) < 3e-3
