"""fingan.perception: table scene, depth noise, RANSAC + DBSCAN segmentation, completion baselines on
the camera-aligned grid, shape metrics, and `python -m fingan.complete` end to end (noise off where the
test needs exact geometry)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import trimesh
from omegaconf import OmegaConf

from fingan.perception import (
    CameraView,
    PartialView,
    VoxelGrid,
    apply_depth_noise,
    chamfer_mm,
    complete,
    fit_plane_ransac,
    mask_iou,
    occupancy_to_mesh,
    render_scene,
    segment_depth,
    volumetric_iou,
)
from fingan.perception.completion import mirror_points
from fingan.render import depth_to_points, intrinsics, project_points
from fingan.runtime import compose
from fingan.schemas import PerceptionConfig
from fingan.winding import inside_mesh

# The D435's 424x240 depth mode (same FOV as 848x480): a quarter of the pixels, for speed.
CAMERA = {"width": 424, "height": 240, "noise": {"model": "none"}}
BOX = (0.06, 0.10, 0.16)


@pytest.fixture(scope="module")
def box_view():
    view = render_scene(trimesh.creation.box(BOX), CAMERA, seed=1)
    seg = segment_depth(view.depth, view.camera.K, seed=1)
    return view, seg


def test_ransac_finds_a_known_plane_among_outliers():
    rng = np.random.default_rng(0)
    n_true = np.array([0.2, -0.3, 0.93])
    n_true /= np.linalg.norm(n_true)
    d_true = -0.4
    e1 = np.cross(n_true, [1.0, 0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n_true, e1)
    ab = rng.uniform(-0.5, 0.5, size=(6000, 2))
    on = ab[:, :1] * e1 + ab[:, 1:] * e2 - d_true * n_true + rng.normal(0, 0.001, (6000, 1)) * n_true
    out = rng.uniform(-0.6, 0.6, size=(4000, 3))  # 40% outliers
    pts = np.concatenate([on, out])
    plane, inl = fit_plane_ransac(pts, iterations=200, threshold=0.004, rng=rng)
    sign = np.sign(plane[:3] @ n_true)
    assert math.degrees(math.acos(min(1.0, abs(plane[:3] @ n_true)))) < 0.5
    assert abs(sign * plane[3] - d_true) < 1e-3
    assert inl[:6000].mean() > 0.99  # (4 sigma of the 1 mm noise inside the 4 mm threshold)
    dist_out = np.abs(out @ n_true + d_true)
    assert (inl[6000:] == (dist_out < 0.004)).mean() > 0.99  # outliers only where they touch the plane


def test_depth_back_projection_round_trips_through_project_points(box_view):
    view, _ = box_view
    cam = view.camera
    rows, cols = np.nonzero(view.depth > 0)
    pts = depth_to_points(view.depth, None, cam.K, cam.T_world_camera)
    uv, z = project_points(pts.astype(np.float64), cam.K, cam.T_world_camera)
    np.testing.assert_allclose(uv, np.stack([cols, rows], 1), atol=1e-3)
    np.testing.assert_allclose(z, view.depth[rows, cols], rtol=1e-5)
    # the camera's own projection agrees, and its pixel index is the pixel
    uv2, z2 = cam.project_camera(cam.to_camera(pts))
    np.testing.assert_array_equal(cam.pixel_index(uv2, z2), rows * cam.width + cols)


def test_scene_settles_on_the_table_and_the_camera_is_at_45_degrees(box_view):
    view, _ = box_view
    assert view.info["settled"]
    z_low = view.mesh_world.vertices[:, 2].min()
    assert -0.002 < z_low < 0.003  # resting on the top at z = 0 (PyBullet's contact margin)
    # a box rests on a face: one of its axes is vertical
    assert np.abs(view.T_world_object[2, :3]).max() > 0.999
    eye = view.camera.T_world_camera[:3, 3]
    target = view.mesh_world.bounds.mean(0)
    off = eye - target
    assert math.degrees(math.asin(off[2] / np.linalg.norm(off))) == pytest.approx(45.0, abs=1e-6)
    assert np.linalg.norm(off) == pytest.approx(0.5)
    assert view.mask.any() and (view.depth[view.mask] > 0).all()


def test_segmentation_recovers_the_renderers_mask(box_view):
    view, seg = box_view
    assert mask_iou(seg.mask, view.mask) > 0.9
    # the plane is the table top (world z = 0), its normal towards the camera
    n_world = view.camera.T_world_camera[:3, :3] @ seg.plane[:3]
    assert n_world[2] > 0.999
    assert seg.plane[3] == pytest.approx(view.camera.T_world_camera[2, 3], abs=2e-3)  # camera height


def test_segmentation_with_sensor_noise_still_finds_the_object():
    view = render_scene(trimesh.creation.box(BOX), {**CAMERA, "noise": {"model": "stereo"}}, seed=1)
    assert (view.depth != view.depth_clean).any()
    seg = segment_depth(view.depth, view.camera.K, seed=1)
    assert mask_iou(seg.mask, view.mask) > 0.85


def test_same_seed_same_scene():
    cam = {**CAMERA, "noise": {"model": "stereo"}}
    box = trimesh.creation.box(BOX)
    a, b = render_scene(box, cam, seed=5), render_scene(box, cam, seed=5)
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.T_world_object, b.T_world_object)
    c = render_scene(box, cam, seed=6)
    assert not np.array_equal(a.T_world_object, c.T_world_object)


def test_a_grasp_simulated_between_two_scenes_does_not_change_the_second():
    """Bullet keeps the contact-breaking threshold per process: a grasp simulation on its own client
    (as `fingan.pick` runs between objects) must not change how the next scene settles."""
    import pybullet

    from fingan.render import Renderer
    from fingan.schemas import CameraConfig, settings

    cam = settings(CameraConfig, CAMERA)
    box = trimesh.creation.box(BOX)
    with Renderer(cam.width, cam.height, cam.fov_deg, cam.near, cam.far) as renderer:
        a = render_scene(box, cam, seed=3, renderer=renderer)
        other = pybullet.connect(pybullet.DIRECT)
        try:
            pybullet.setPhysicsEngineParameter(contactBreakingThreshold=0.001, physicsClientId=other)
            b = render_scene(box, cam, seed=3, renderer=renderer)
        finally:
            pybullet.setPhysicsEngineParameter(contactBreakingThreshold=0.02, physicsClientId=other)
            pybullet.disconnect(physicsClientId=other)
    np.testing.assert_array_equal(a.T_world_object, b.T_world_object)
    np.testing.assert_array_equal(a.depth, b.depth)


def test_stereo_noise_grows_with_the_square_of_depth():
    K = intrinsics(424, 240, 58.0)
    cfg = {"model": "stereo", "edge_dropout": 0.0}
    rng = np.random.default_rng(0)
    sig = []
    for z in (0.5, 1.0):
        flat = np.full((240, 424), z, np.float32)  # a wall facing the camera: no grazing dropout
        noisy = apply_depth_noise(flat, K, cfg, rng)
        inner = noisy[2:-2, 2:-2]
        assert (inner > 0).all()
        sig.append(float((inner - z).std()))
    expected = 0.5**2 * 0.08 / (K[0, 0] * 0.05)
    assert sig[0] == pytest.approx(expected, rel=0.05)
    assert sig[1] / sig[0] == pytest.approx(4.0, rel=0.05)
    assert np.array_equal(apply_depth_noise(flat, K, {"model": "none"}, rng), flat)


def test_voxeliser_and_surface_round_trip_a_sphere():
    r = 0.05
    grid = VoxelGrid(origin=np.full(3, -0.0775), pitch=0.005, resolution=32)
    c = grid.centres()
    occ = np.linalg.norm(c, axis=-1) < r
    mesh = occupancy_to_mesh(occ, grid, smooth=0.7)
    assert mesh.is_watertight and mesh.volume > 0
    radii = np.linalg.norm(mesh.vertices, axis=1)
    assert np.abs(radii - r).max() < grid.pitch  # within a voxel


def test_surface_offset_moves_a_sphere_along_its_normals():
    """offset_surface: a sphere's vertices move radially by the distance, inward or outward, and the
    mesh stays watertight; `complete` applies surface_offset_voxels x the grid pitch."""
    from fingan.perception.completion import offset_surface

    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    for d in (-0.002, 0.003):
        out = offset_surface(sphere, d)
        assert out.is_watertight
        assert np.allclose(np.linalg.norm(out.vertices, axis=1), 0.05 + d, atol=2e-4)
    assert np.allclose(sphere.vertices, trimesh.creation.icosphere(subdivisions=3, radius=0.05).vertices)


def test_complete_offsets_the_surface_by_voxels(box_view):
    view, seg = box_view
    partial = PartialView(seg.cloud, view.depth, seg.mask, view.camera, seg.plane)
    plain = complete(partial, "none")
    inward = complete(partial, "none", {"surface_offset_voxels": -0.5})
    assert inward.mesh.is_watertight and np.array_equal(inward.occupancy, plain.occupancy)
    moved = np.asarray(inward.mesh.vertices) - np.asarray(plain.mesh.vertices)
    along = (moved * np.asarray(plain.mesh.vertex_normals)).sum(1)
    assert np.allclose(along, -0.5 * plain.grid.pitch, atol=1e-9)
    assert inward.mesh.volume < plain.mesh.volume


@pytest.mark.parametrize("method,iou_bound", [("none", 0.45), ("mirror", 0.75)])
def test_completion_of_a_box_seen_from_one_side(box_view, method, iou_bound):
    view, seg = box_view
    partial = PartialView(seg.cloud, view.depth, seg.mask, view.camera, seg.plane)
    done = complete(partial, method)
    assert done.grid.resolution == 40 and done.occupancy.shape == (40, 40, 40)
    assert done.mesh.is_watertight and done.mesh.volume > 0
    iou = volumetric_iou(done.mesh, view.mesh_world, 64)
    assert iou > iou_bound
    # both are conservative where it matters: most of the true box is inside the completed shape
    pts = trimesh.sample.volume_mesh(view.mesh_world, 3000)
    assert inside_mesh(done.mesh.vertices, done.mesh.faces, pts).mean() > 0.85


def test_mirroring_is_a_reflection():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(50, 3))
    n = np.array([0.0, 0.6, 0.8])
    q = mirror_points(p, n, np.array([0.1, 0.2, 0.3]))
    np.testing.assert_allclose(mirror_points(q, n, np.array([0.1, 0.2, 0.3])), p, atol=1e-12)
    np.testing.assert_allclose((p + q) / 2 @ n, np.full(50, np.array([0.1, 0.2, 0.3]) @ n), atol=1e-12)


def test_volumetric_iou_of_two_boxes_is_analytic():
    a = trimesh.creation.box((0.1, 0.1, 0.1))
    b = trimesh.creation.box((0.1, 0.1, 0.1))
    b.apply_translation([0.05, 0.0, 0.0])
    assert volumetric_iou(a, a) == pytest.approx(1.0)
    assert volumetric_iou(a, b, 64) == pytest.approx(1.0 / 3.0, abs=0.015)  # overlap 0.5 / union 1.5


def test_chamfer_of_a_mesh_with_itself_and_a_shifted_copy():
    box = trimesh.creation.box((0.08, 0.05, 0.12))
    assert chamfer_mm(box, box) == pytest.approx(0.0, abs=1e-9)
    # a flat patch shifted along its normal: every nearest neighbour is the shifted twin
    square = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]], [[0, 1, 2], [0, 2, 3]])
    shifted = square.copy()
    shifted.apply_translation([0, 0, 0.004])
    assert chamfer_mm(square, shifted) == pytest.approx(4.0, rel=1e-6)
    moved = box.copy()
    moved.apply_translation([0.003, 0, 0])
    assert 0.5 < chamfer_mm(box, moved) <= 3.0 + 1e-6  # a closed shape: at most the shift


def test_camera_config_and_perception_node_are_the_schema_defaults():
    cfg = compose("complete", ["dataset=primitives"])
    assert OmegaConf.to_container(cfg.perception, resolve=True) == dataclasses.asdict(PerceptionConfig())
    assert (cfg.camera.width, cfg.camera.height, cfg.camera.fov_deg) == (848, 480, 58.0)
    K = CameraView.from_fov(848, 480, 58.0, np.eye(4)).K
    hfov = 2 * math.degrees(math.atan(424 / K[0, 0]))
    assert abs(hfov - 87.0) < 3.0  # the D435's published 87 +- 3 degrees


def test_complete_command_end_to_end(tmp_path):
    from fingan.perception.command import run_complete

    cfg = compose(
        "complete",
        [
            "dataset=primitives",
            "split=unseen",
            "names=[box_03]",
            "camera.width=424",
            "camera.height=240",
            "perception.completion.build=false",
            "progress=false",
            f"output_dir={tmp_path}",
        ],
    )
    res = run_complete(cfg)
    df = res["table"]
    assert list(df["method"]) == ["none", "mirror"] and df["error"].isna().all()
    assert (df["mask_iou"] > 0.85).all() and (df["shape_iou"] > 0.4).all()
    assert (tmp_path / "completion.parquet").is_file() and (tmp_path / "run.json").is_file()
