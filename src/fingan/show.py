"""`python -m fingan.show`: see that the model is right.

Writes to the run folder:
- `hand.png`: the hand alone (open, spread, closed; side and top views, virtual contacts);
- `hand_object.png`: the hand in configuration `q` beside the object;
- `grasp.png`: a grasp closed by the close-hand primitive, with its contacts and normals.
The grasp places the palm facing the object's centre of mass from `approach`, with the palm
`standoff` from the surface point the approach axis hits, then closes the fingers.
"""

from __future__ import annotations

import logging

import hydra
import numpy as np
import torch
from omegaconf import DictConfig

from .grasp import evaluate_grasps
from .hand import load_hand
from .hand.draw import save_grasps_picture, save_hand_picture
from .objects import load_dataset
from .paths import CONF_DIR
from .runtime import output_dir, seed_everything, write_run_record

log = logging.getLogger(__name__)


def facing_pose(center: torch.Tensor, approach: torch.Tensor, distance: float) -> torch.Tensor:
    """T_object_palm (4, 4) whose palm normal points along `approach` at the object centre, with the
    palm surface `distance` before `center` (the palm frame origin sits 0.0795 m behind it)."""
    z = approach / approach.norm()
    ref = torch.tensor([1.0, 0.0, 0.0]) if abs(float(z[0])) < 0.9 else torch.tensor([0.0, 1.0, 0.0])
    x = torch.linalg.cross(ref, z)
    x = x / x.norm()
    T = torch.eye(4)
    T[:3, :3] = torch.stack([x, torch.linalg.cross(z, x), z], -1)
    T[:3, 3] = center - z * (distance + 0.0795)
    return T


def run_show(cfg: DictConfig) -> dict:
    seed_everything(int(cfg.seed))
    out = output_dir(cfg)
    hand = load_hand(cfg.hand)
    views = [tuple(v) for v in cfg.views]
    files = {"hand": str(save_hand_picture(hand, out / "hand.png", views=views))}
    objects = load_dataset(cfg.dataset, names=[cfg.object] if cfg.object else None)
    if not len(objects.entries):
        raise ValueError(f"dataset {cfg.dataset.name} has no objects (object={cfg.object})")
    obj = objects.load(0)
    approach = torch.tensor(list(cfg.approach), dtype=torch.float32)
    com = obj.center_of_mass.float()
    # distance from the centre to the surface along -approach, from the SDF by bisection-free march
    ray = com - approach / approach.norm() * torch.linspace(0, 2 * obj.max_radius, 400)[:, None]
    d = obj.sdf.query(ray)[0]
    outside = (d > 0).nonzero()
    reach = (
        float(torch.linspace(0, 2 * obj.max_radius, 400)[outside[0, 0]]) if len(outside) else obj.max_radius
    )
    pose = facing_pose(com, approach, reach + float(cfg.standoff))[None]
    q = torch.tensor([list(cfg.q)], dtype=torch.float32)
    far = pose.clone()
    far[0, :3, 3] -= approach / approach.norm() * 0.1
    files["hand_object"] = str(
        save_grasps_picture(
            hand,
            obj.mesh,
            far,
            q,
            out / "hand_object.png",
            views=views,
            titles=[f"{hand.name} beside {obj.name}"],
        )
    )
    rec = evaluate_grasps(hand, obj, pose, q, cfg.grasp)
    title = (
        f"{obj.name}: eps={float(rec.epsilon[0]):.3f} (mu={rec.friction}), "
        f"{int(rec.n_contacts[0])} contacts, {float(rec.interpenetration_cm3[0]):.2f} cm3"
    )
    files["grasp"] = str(
        save_grasps_picture(
            hand,
            obj.mesh,
            pose,
            rec.q_closed,
            out / "grasp.png",
            contacts=rec.contacts,
            titles=[title],
            views=views,
        )
    )
    metrics = {
        "epsilon": float(rec.epsilon[0]),
        "n_contacts": int(rec.n_contacts[0]),
        "interpenetration_cm3": float(rec.interpenetration_cm3[0]),
        "q_closed": np.round(rec.q_closed[0].numpy(), 4).tolist(),
        "object": obj.name,
    }
    write_run_record(cfg, out, {**metrics, "files": files})
    for k, v in files.items():
        print(f"{k}: {v}")
    return {"files": files, **metrics}


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="show")
def main(cfg: DictConfig) -> None:
    run_show(cfg)


if __name__ == "__main__":
    main()
