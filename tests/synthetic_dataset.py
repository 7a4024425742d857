"""Test helper: a tiny synthetic dataset in the generated-dataset format (imported by the test modules).

The dataset (docs/conventions.md, "Generated dataset") is written from two primitives with
3 rendered 64 px views each (the last one held out) and hand-made side grasps closed by the real
close-hand primitive, so the trainer's and the evaluation's tests do not depend on `fingan.generate`.
"""

from __future__ import annotations

import json

import numpy as np
import torch

from fingan.model import GRASP_CLASSES, NUM_CLASSES

N_VIEWS, VAL_VIEWS = 3, 1
OBJECTS = ("box_00", "cylinder_00")


def _approach_pose(center: np.ndarray, direction: np.ndarray, standoff: float, roll: float) -> np.ndarray:
    """T_object_palm with the palm normal pointing at `center` from `direction`, the palm surface
    `standoff` m from the centre, rolled by `roll` about the approach axis."""
    z = -direction / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], 1)
    T[:3, 3] = center - z * (standoff + 0.0795)  # palm surface at z = 0.0795 in the palm frame
    return T


def write_synthetic_dataset(root, hand) -> dict:
    """Write manifest.json + objects/<name>.npz (format version 1) for OBJECTS; returns the manifest."""
    from fingan.grasp import close_fingers
    from fingan.objects import load_dataset
    from fingan.render import Renderer
    from fingan.runtime import compose, file_sha256

    ds_cfg = compose("train", ["dataset=primitives"]).dataset
    from omegaconf import OmegaConf

    ds_plain = OmegaConf.to_container(ds_cfg, resolve=True)
    objset = load_dataset(ds_cfg, names=list(OBJECTS))
    (root / "objects").mkdir(parents=True, exist_ok=True)
    entries, all_q, all_c = {}, [], []
    with Renderer(width=64, height=64) as rend:
        for name in OBJECTS:
            obj = objset.get(name)
            com = obj.center_of_mass.numpy().astype(np.float64)
            half = obj.extents / 2
            poses, qs_open = [], []
            for axis, sign in ((0, 1), (0, -1), (1, 1), (1, -1)):
                d = np.zeros(3)
                d[axis] = sign
                for roll, spread in ((0.0, 0.0), (np.pi / 2, 1.0)):
                    poses.append(_approach_pose(com, d, half[axis] + 0.002, roll))
                    qs_open.append([spread, 0, 0, 0, 0, 0, 0])
            pose = torch.tensor(np.array(poses), dtype=torch.float32)
            q_open = torch.tensor(qs_open, dtype=torch.float32)
            q = close_fingers(hand, obj, pose, q_open, steps=8, bisect=4)
            cls = np.where(q_open[:, 0].numpy() > 0.5, 3, 1).astype(np.int64)  # power_sphere / medium_wrap
            rs = rend.render_views(obj.mesh, N_VIEWS, seed=0)
            feas = np.zeros(NUM_CLASSES, dtype=bool)
            feas[np.unique(cls)] = True
            G = len(pose)
            np.savez(
                root / "objects" / f"{name}.npz",
                rgb=rs.rgb,
                depth=rs.depth.astype(np.float32),
                mask=rs.mask,
                K=rs.K.astype(np.float32),
                T_world_camera=rs.T_world_camera.astype(np.float32),
                grasp_pose=pose.numpy(),
                grasp_q=q.numpy(),
                grasp_q_open=q_open.numpy(),
                grasp_class=cls,
                grasp_epsilon=np.full(G, 0.1, np.float32),
                grasp_interpenetration_cm3=np.zeros(G, np.float32),
                grasp_n_contacts=np.full(G, 4),
                feasible=feas,
                center_of_mass=com.astype(np.float32),
                max_radius=np.float32(obj.max_radius),
                extents=obj.extents.astype(np.float32),
            )
            entries[name] = {
                "status": "done",
                "reason": None,
                "split": "train",
                "file": f"objects/{name}.npz",
                "sha256": file_sha256(root / "objects" / f"{name}.npz"),
                "n_views": N_VIEWS,
                "n_grasps": G,
                "class_counts": {GRASP_CLASSES[c]: int((cls == c).sum()) for c in np.unique(cls)},
                "feasible": feas.tolist(),
                "seconds": 0.0,
            }
            all_q.append(q.numpy())
            all_c.append(cls)
    q_all, c_all = np.concatenate(all_q), np.concatenate(all_c)
    means = np.zeros((NUM_CLASSES, 7), dtype=np.float64)
    for c in range(NUM_CLASSES):
        if (c_all == c).any():
            means[c] = q_all[c_all == c].mean(0)
    manifest = {
        "format_version": 1,
        "config_hash": "test",
        "classes": list(GRASP_CLASSES),
        "val_views": VAL_VIEWS,
        "config": {"dataset": ds_plain},
        "class_joint_means": means.tolist(),
        "objects": entries,
    }
    (root / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return manifest
