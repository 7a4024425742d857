"""The one-view scene: a table (a box), the object dropped on it from a random orientation and
settled in PyBullet, and one RGB-D view from the `camera` config (default: a RealSense D435 at 45
degrees), rendered with `fingan.render.Renderer` (TinyRenderer) in the same PyBullet client.

World frame: +z up, the table top at z = 0, the table centred on the origin, the floor (pybullet_data's
plane) `table_height` below. The object is released with its centre of mass above the origin; the
same seed gives the same drop, the same settled pose, the same camera azimuth and the same noise.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pybullet
import pybullet_data
import trimesh
from scipy.spatial.transform import Rotation

from ..render import Renderer, write_obj
from ..schemas import CameraConfig, TableSceneConfig, settings
from ..sim.scene import matrix_to_pb, pb_to_matrix
from .camera import CameraView, table_view_pose
from .noise import apply_depth_noise


@dataclass
class SceneView:
    """One RGB-D view of the object on the table.

    rgb (H, W, 3) uint8; depth (H, W) float32 m, with the sensor noise (0 = no return); depth_clean
    (H, W) the renderer's depth; mask (H, W) bool, the renderer's object pixels (ground truth, for
    evaluation only); camera: K and T_world_camera; T_world_object (4, 4) the object's true settled
    pose (object = mesh frame); mesh_world the true mesh in the world; seed; info: settling record.
    """

    rgb: np.ndarray
    depth: np.ndarray
    depth_clean: np.ndarray
    mask: np.ndarray
    camera: CameraView
    T_world_object: np.ndarray
    mesh_world: trimesh.Trimesh
    seed: int
    info: dict[str, Any] = field(default_factory=dict)


def add_table(p, cid: int, cfg: TableSceneConfig) -> int:
    """A static box with its top face at z = 0 (and the floor plane under it when cfg.floor)."""
    if cfg.floor:
        p.loadURDF(
            str(Path(pybullet_data.getDataPath()) / "plane.urdf"),
            basePosition=[0.0, 0.0, -float(cfg.table_height)],
            physicsClientId=cid,
        )
    half = [float(cfg.table_size[0]) / 2, float(cfg.table_size[1]) / 2, float(cfg.table_thickness) / 2]
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=cid)
    vis = p.createVisualShape(
        p.GEOM_BOX, halfExtents=half, rgbaColor=[*map(float, cfg.table_color), 1.0], physicsClientId=cid
    )
    body = p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=[0.0, 0.0, -half[2]],
        physicsClientId=cid,
    )
    p.changeDynamics(body, -1, lateralFriction=float(cfg.friction), physicsClientId=cid)
    return body


def drop_object(
    p, cid: int, mesh: trimesh.Trimesh, cfg: TableSceneConfig, rng: np.random.Generator, folder: Path
) -> tuple[int, np.ndarray, dict[str, Any]]:
    """Drop `mesh` (object frame, metres) from a random orientation onto the table and let it settle.

    Returns (body id, T_world_object (4, 4), info). The body's frame is the object frame shifted to
    the centre of mass (so PyBullet's inertial frame is the link frame); its collision shape is the
    mesh's convex hull, which is all a rest pose on a plane depends on.
    """
    com = np.asarray(mesh.center_mass, dtype=np.float64)
    local = mesh.copy()
    local.apply_translation(-com)
    path = folder / "object.obj"
    write_obj(local, path)
    col = p.createCollisionShape(p.GEOM_MESH, fileName=str(path), physicsClientId=cid)
    vis = p.createVisualShape(
        p.GEOM_MESH, fileName=str(path), rgbaColor=[*map(float, cfg.object_color), 1.0], physicsClientId=cid
    )
    if col < 0 or vis < 0:
        raise RuntimeError(f"PyBullet could not load the object mesh {path}")
    R = Rotation.random(random_state=rng).as_matrix()
    z_low = float((local.vertices @ R.T)[:, 2].min())
    T0 = np.eye(4)
    T0[:3, :3] = R
    T0[:3, 3] = [0.0, 0.0, float(cfg.drop_height) - z_low]
    pos, orn = matrix_to_pb(T0)
    mass = float(cfg.density) * float(abs(mesh.volume))
    body = p.createMultiBody(
        baseMass=mass,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=pos,
        baseOrientation=orn,
        physicsClientId=cid,
    )
    p.changeDynamics(
        body,
        -1,
        lateralFriction=float(cfg.friction),
        rollingFriction=1e-4,
        spinningFriction=1e-4,
        physicsClientId=cid,
    )
    radius = float(np.linalg.norm(local.vertices, axis=1).max())
    dt = float(cfg.time_step)
    n_max = max(1, int(round(float(cfg.settle_s) / dt)))
    need = max(1, int(round(0.1 / dt)))  # steps at rest in a row
    still, steps = 0, 0
    for steps in range(1, n_max + 1):  # physics steps (one body): not a hot path over points
        p.stepSimulation(physicsClientId=cid)
        v, w = p.getBaseVelocity(body, physicsClientId=cid)
        speed = max(float(np.linalg.norm(v)), float(np.linalg.norm(w)) * radius)
        still = still + 1 if speed < float(cfg.rest_speed) else 0
        if still >= need:
            break
    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
    T_world_body = pb_to_matrix(p, pos, orn)
    T_body_object = np.eye(4)
    T_body_object[:3, 3] = -com
    info = {"settle_steps": steps, "settled": still >= need, "settle_s": steps * dt, "mass_kg": mass}
    return body, T_world_body @ T_body_object, info


def render_scene(
    mesh: trimesh.Trimesh,
    camera: CameraConfig | dict | None = None,
    scene: TableSceneConfig | dict | None = None,
    *,
    seed: int = 0,
    renderer: Renderer | None = None,
) -> SceneView:
    """Build the table scene with `mesh` (a watertight trimesh in its object frame, metres), settle it
    and render one view. camera / scene: the `camera` config group and `perception.scene` (None: the
    schema defaults). A `renderer` of the camera's size may be passed to reuse its PyBullet client."""
    cam = settings(CameraConfig, camera)
    sc = settings(TableSceneConfig, scene)
    p = pybullet
    rng = np.random.default_rng(int(seed))
    own = renderer is None
    if own:
        renderer = Renderer(cam.width, cam.height, cam.fov_deg, cam.near, cam.far)
    elif (renderer.width, renderer.height, renderer.fov_deg) != (cam.width, cam.height, cam.fov_deg):
        raise ValueError("render_scene: the renderer's image size / FOV differ from the camera config")
    t0 = time.perf_counter()
    try:
        cid = renderer.client
        p.resetSimulation(physicsClientId=cid)
        p.setGravity(0.0, 0.0, -9.81, physicsClientId=cid)
        p.setPhysicsEngineParameter(
            fixedTimeStep=float(sc.time_step),
            deterministicOverlappingPairs=1,
            contactBreakingThreshold=float(sc.contact_breaking_threshold),
            physicsClientId=cid,
        )
        add_table(p, cid, sc)
        with tempfile.TemporaryDirectory(prefix="fingan-scene-") as tmp:
            body, T_world_object, info = drop_object(p, cid, mesh, sc, rng, Path(tmp))
            mesh_world = mesh.copy()
            mesh_world.apply_transform(T_world_object)
            target = mesh_world.bounds.mean(axis=0)
            azimuth = cam.azimuth_deg if cam.azimuth_deg is not None else float(rng.uniform(0.0, 360.0))
            T_wc = table_view_pose(target, cam.distance, cam.elevation_deg, azimuth)
            t1 = time.perf_counter()
            rs = renderer.render_body(body, T_wc[None])
            t2 = time.perf_counter()
    finally:
        if own:
            renderer.close()
    camera_view = CameraView(rs.K, T_wc, cam.width, cam.height)
    depth_clean = rs.depth[0]
    depth = apply_depth_noise(depth_clean, rs.K, cam.noise, rng)
    info.update(
        azimuth_deg=float(azimuth),
        settle_wall_s=t1 - t0,
        render_s=t2 - t1,
        noise=cam.noise.model,
        # how far the settled object sank into / floats above the table (PyBullet contact margin)
        rest_gap_m=float(mesh_world.vertices[:, 2].min()),
        tilt_deg=float(math.degrees(math.acos(np.clip(T_world_object[2, 2], -1.0, 1.0)))),
    )
    return SceneView(
        rgb=rs.rgb[0],
        depth=depth,
        depth_clean=depth_clean,
        mask=rs.mask[0],
        camera=camera_view,
        T_world_object=T_world_object,
        mesh_world=mesh_world,
        seed=int(seed),
        info=info,
    )
