"""Test-time sampling with a (trained) Multi-FinGAN: image -> N grasps, refined, closed, scored.

Frames (the same as training, `fingan.model.training`): the network works in the camera frame of
the view (OpenCV axes), because the image only determines the grasp relative to the camera.
With world = object frame (docs/conventions.md), T_camera_object = inv(T_world_camera); the
generator gets t0 = the object centre in the camera frame and a uniform random r0, and its
camera-frame grasp (t, r) maps back to the object frame as T_object_palm = T_world_camera @
T_camera_palm, where the refinement layer, the close-hand primitive and the scores work.

`sample_grasps(model, hand, obj, views, n, seed)` is what `python -m fingan.sample` and the
evaluation stage (`method=multifingan`) call.
"""

from __future__ import annotations

import json
import time
from typing import Any, Mapping

import numpy as np
import torch
from torch import Tensor

from ..geometry import invert_pose, matrix_to_axis_angle, pose_matrix, transform_points
from ..grasp import GraspRecord, evaluate_grasps
from ..schemas import TrainConfig
from .refinement import refine_fingers, with_overrides


def camera_from_object(T_world_camera: Tensor) -> Tensor:
    """(V, 4, 4) T_world_camera (world = object frame) -> (V, 4, 4) T_camera_object."""
    return invert_pose(T_world_camera)


def grasp_to_camera(T_world_camera: Tensor, pose_object: Tensor) -> tuple[Tensor, Tensor]:
    """Object-frame grasps (B, 4, 4) T_object_palm seen from cameras (B, 4, 4) -> camera-frame
    (t (B, 3) m, r (B, 3) axis-angle)."""
    T = invert_pose(T_world_camera) @ pose_object
    return T[:, :3, 3], matrix_to_axis_angle(T[:, :3, :3])


def grasp_to_object(T_world_camera: Tensor, t_cam: Tensor, r_cam: Tensor) -> Tensor:
    """Camera-frame grasps (t (B, 3), r (B, 3)) -> T_object_palm (B, 4, 4); differentiable."""
    return T_world_camera.to(t_cam) @ pose_matrix(t_cam, r_cam)


def center_in_camera(T_world_camera: Tensor, center: Tensor) -> Tensor:
    """Object centres (B, 3) object frame -> (B, 3) camera frame (the generator's t0)."""
    return transform_points(invert_pose(T_world_camera), center[:, None])[:, 0]


def initial_translation(hand, t_center: Tensor, r0: Tensor, standoff: Tensor | float | None) -> Tensor:
    """The generator's t0 (B, 3): the object centre (`standoff=None`, the paper), or the hand
    position that puts the palm centre `standoff` m (B,) from the centre on the approach ray of r0,
    palm facing it: t0 = c - R(r0) (palm_center_local + standoff * approach_local).

    Why: with the palm frame's origin at the object centre the palm faces away from it (L_orient
    at its maximum 2, a stationary point) and the hand sits inside the object; backing off along
    the approach direction starts the residuals from a facing, touching-free grasp.
    """
    if standoff is None:
        return t_center
    from ..geometry import axis_angle_to_matrix

    R = axis_angle_to_matrix(r0)
    s = torch.as_tensor(standoff, dtype=t_center.dtype, device=t_center.device).expand(t_center.shape[0])
    local = hand.palm_center_local.to(t_center) + s[:, None] * hand.approach_local.to(t_center)
    return t_center - (R @ local[..., None]).squeeze(-1)


def t0_standoff(mode: Any, max_radius: Tensor) -> Tensor | None:
    """`train.t0` setting -> the per-grasp standoff (B,) m or None: "center" (the paper's t0),
    "approach" (palm centre at the object's max radius), or a number of metres."""
    if mode is None or str(mode) == "center":
        return None
    if str(mode) == "approach":
        return max_radius
    return torch.full_like(max_radius, float(mode))


def _views_tensors(views: Mapping[str, Any]) -> dict[str, Any]:
    """rgb (V, H, W, 3), depth (V, H, W), mask (V, H, W), T_world_camera (V, 4, 4); one view may drop V."""
    need = ("rgb", "T_world_camera")
    missing = [k for k in need if k not in views or views[k] is None]
    if missing:
        raise ValueError(f"sample_grasps: views need {list(need)} (+ depth, mask for RGB-D encoders); missing {missing}")
    T = torch.as_tensor(np.asarray(views["T_world_camera"]), dtype=torch.float32)
    rgb = np.asarray(views["rgb"])
    single = rgb.ndim == 3
    out = {"rgb": rgb[None] if single else rgb, "T_world_camera": T[None] if T.dim() == 2 else T}
    for k in ("depth", "mask"):
        v = views.get(k)
        out[k] = None if v is None else (np.asarray(v)[None] if single else np.asarray(v))
    return out


@torch.no_grad()
def sample_core(model, hand, obj, views: Mapping[str, Any], n: int = 110, seed: int = 0, *,
                grasp_cfg: Mapping | None = None, refine_cfg: Mapping | None = None,
                class_choice: str | None = None, score: bool = True, t0_mode: Any = TrainConfig.t0) -> dict[str, Any]:
    """`sample_grasps` with every intermediate: a dict with `record` (GraspRecord or None when
    `score=False`), `classes` (V*n,), `logits` (V, C), `pose` (V*n, 4, 4) T_object_palm,
    `q_coarse` (V*n, 7) q_r, `q_refined` (V*n, 7) q*, `view` (V*n,) long, `timings` (s per stage)."""
    was_training = model.training
    model.eval()
    dev = next(model.parameters()).device
    v = _views_tensors(views)
    V = v["rgb"].shape[0]
    gen = torch.Generator().manual_seed(int(seed))
    tm: dict[str, float] = {}
    try:
        t_start = t = time.perf_counter()
        img = model.encoder.preprocess(v["rgb"], v["depth"], v["mask"])
        feature = model.encode(img)
        tm["encode_s"] = time.perf_counter() - t
        t = time.perf_counter()
        logits = model.classifier(feature)
        classes = model.classifier.choose(logits.repeat_interleave(n, 0), generator=gen, mode=class_choice)
        tm["classify_s"] = time.perf_counter() - t
        t = time.perf_counter()
        T_wc = v["T_world_camera"].to(dev).repeat_interleave(n, 0)
        center = obj.center_of_mass.to(dev, torch.float32)[None].expand(V * n, 3)
        from .generator import sample_r0_test

        r0 = sample_r0_test(V * n, generator=gen, dtype=feature.dtype).to(dev)
        standoff = t0_standoff(t0_mode, torch.full((V * n,), float(obj.max_radius), device=dev))
        t0 = initial_translation(hand, center_in_camera(T_wc, center), r0, standoff)
        out = model.generate(feature.repeat_interleave(n, 0), classes, t0, r0)
        pose = grasp_to_object(T_wc, out.t, out.r)
        tm["generate_s"] = time.perf_counter() - t
        t = time.perf_counter()
        ref = refine_fingers(hand, obj.sdf, pose.to(hand.dtype), out.q.to(hand.dtype), refine_cfg)
        tm["refine_s"] = time.perf_counter() - t
        record = None
        if score:
            t = time.perf_counter()
            record = evaluate_grasps(hand, obj, pose.cpu(), ref.q.cpu(), grasp_cfg)
            tm["score_s"] = time.perf_counter() - t
            for k, val in record.timings.items():
                tm[f"score.{k}"] = val
        tm["total_s"] = time.perf_counter() - t_start
    finally:
        model.train(was_training)
    return {"record": record, "classes": classes.cpu(), "logits": logits.cpu(), "pose": pose.cpu(),
            "q_coarse": out.q.cpu(), "q_refined": ref.q.cpu(),
            "view": torch.arange(V).repeat_interleave(n), "timings": tm}


def sample_grasps(model, hand, obj, views: Mapping[str, Any], n: int = 110, seed: int = 0, *,
                  grasp_cfg: Mapping | None = None, refine_cfg: Mapping | None = None,
                  class_choice: str | None = None, t0_mode: Any = TrainConfig.t0
                  ) -> tuple[GraspRecord, Tensor, dict[str, float]]:
    """n grasps per view of one object: encode, classify, generate, refine, close and score.

    model: MultiFinGAN (class joints set); hand: HandModel; obj: GraspObject (its SDF, centre of
    mass and mesh); views: mapping with `rgb` (V, H, W, 3) uint8, `depth` (V, H, W) m, `mask`
    (V, H, W) bool, `T_world_camera` (V, 4, 4) (world = object frame), or one view without V;
    n grasps per view; seed for the classes and r0. grasp_cfg: the `grasp` config (closing
    primitive and scores, `evaluate_grasps`); refine_cfg: the refinement layer's settings
    (the checkpoint's `refine`); class_choice: None (the classifier's), random or most_likely.
    Returns (record over V*n grasps, rows grouped per view: view i owns rows i*n .. i*n+n-1;
    classes (V*n,) long; timings (s) per stage: encode, classify, generate, refine, score
    (with the score's own split) and total). t0_mode: how the generator's t0 was built in
    training (the checkpoint's `train.t0`: "approach", "center" or a standoff in metres).
    """
    out = sample_core(model, hand, obj, views, n, seed, grasp_cfg=grasp_cfg, refine_cfg=refine_cfg,
                      class_choice=class_choice, t0_mode=t0_mode)
    return out["record"], out["classes"], out["timings"]


def rank_by_epsilon(record: GraspRecord, view: Tensor) -> Tensor:
    """(B,) long rank within each view (0 = best, as everywhere in fingan): epsilon descending, then interpenetration ascending."""
    eps = record.epsilon.double().numpy()
    inter = record.interpenetration_cm3.double().numpy()
    vv = view.numpy()
    order = np.lexsort((inter, -eps, vv))  # last key is primary: view, then -eps, then inter
    rank = np.empty(len(eps), dtype=np.int64)
    sorted_views = vv[order]
    starts = np.r_[0, np.flatnonzero(np.diff(sorted_views)) + 1]
    pos = np.arange(len(order)) - np.repeat(starts, np.diff(np.r_[starts, len(order)]))
    rank[order] = pos
    return torch.as_tensor(rank)


def topk_mean(values: Tensor, view: Tensor, rank: Tensor, k: int = 10) -> float:
    """Mean of `values` over the rows ranked <= k in each view (the paper's top-10 statistic)."""
    sel = rank < k
    return float(values[sel].double().mean()) if bool(sel.any()) else float("nan")


# ----------------------------------------------------------------------------------------------
# The command (`python -m fingan.sample`)
# ----------------------------------------------------------------------------------------------

def _load_views(cfg, ck: dict) -> tuple[Any, dict[str, Any], list[int], str]:
    """(object, views, view indices, dataset name) from `object=` (the checkpoint's dataset) or
    `image=` + `mesh=`."""
    from pathlib import Path

    from ..objects import load_object
    from .training import _resolve_path, load_grasp_data

    if cfg.get("image"):
        if not cfg.get("mesh"):
            raise ValueError("image=<npz> needs mesh=<object mesh file> (the grasps are refined and scored on it)")
        with np.load(_resolve_path(cfg.image)) as z:
            missing = [k for k in ("rgb", "T_world_camera") if k not in z]
            if missing:
                raise ValueError(f"{cfg.image}: missing arrays {missing} (need rgb, depth, mask, K, T_world_camera)")
            views = {k: z[k] for k in ("rgb", "depth", "mask", "K", "T_world_camera") if k in z}
        obj = load_object(_resolve_path(cfg.mesh), units=str(cfg.get("mesh_units", "auto")))
        n_views = 1 if np.asarray(views["rgb"]).ndim == 3 else len(views["rgb"])
        return obj, views, list(range(n_views)), "custom"
    if not cfg.get("object"):
        raise ValueError("give object=<name> (an object of the checkpoint's dataset) or image=<npz> mesh=<file>")
    root = Path(cfg.data.root) if cfg.get("data") and cfg.data.get("root") else Path(ck["data_root"])
    ds_cfg = ck.get("dataset_config") or ck["config"]["dataset"]
    manifest = json.loads((root / "manifest.json").read_text())
    name = str(cfg.object)
    entry = manifest["objects"].get(name)
    if entry is None or entry.get("status") != "done":
        raise KeyError(f"object {name!r} is not a finished object of {root} "
                       f"(have: {sorted(n for n, e in manifest['objects'].items() if e.get('status') == 'done')})")
    d = load_grasp_data(root, ds_cfg, split=entry.get("split"), val_views=ck["config"]["data"].get("val_views"))
    o = d.object_names.index(name)
    sel = cfg.get("views", "val")
    if sel in ("val", "train"):
        idx = d.views_of(o, sel == "val")
    elif sel == "all":
        idx = (d.view_object == o).nonzero().squeeze(-1)
    else:
        local = torch.as_tensor([int(i) for i in sel])
        idx = ((d.view_object == o).nonzero().squeeze(-1))[local]
    if cfg.get("max_views"):
        idx = idx[: int(cfg.max_views)]
    views = {"rgb": d.rgb[idx], "depth": d.depth[idx], "mask": d.mask[idx], "T_world_camera": d.T_world_camera[idx]}
    return d.objects[o], views, d.view_local[idx].tolist(), str(manifest.get("config", {}).get("dataset", {})
                                                                    .get("name", ds_cfg.get("name", "dataset")))


def save_best_picture(hand, obj, record: GraspRecord, rank: Tensor, view: Tensor, path, *, k: int = 4) -> None:
    """PNG of the k best grasps of the first view: the object mesh and the closed hand."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    from ..hand.draw import draw_hand, hand_triangles, set_equal_axes

    rows = [int(i) for i in torch.nonzero((view == view.min()) & (rank < k)).squeeze(-1)]
    rows.sort(key=lambda i: int(rank[i]))
    fig = plt.figure(figsize=(3.6 * max(1, len(rows)), 3.8))
    verts, faces = np.asarray(obj.mesh.vertices), np.asarray(obj.mesh.faces)
    for j, i in enumerate(rows):
        ax = fig.add_subplot(1, max(1, len(rows)), j + 1, projection="3d")
        ax.add_collection3d(Poly3DCollection(verts[faces], facecolors=(0.6, 0.65, 0.75, 0.5), edgecolors="none"))
        draw_hand(ax, hand, record.pose[i:i + 1], record.q_closed[i:i + 1], alpha=0.9)
        pts = np.concatenate([verts] + [v for _, v, _ in hand_triangles(hand, record.pose[i:i + 1],
                                                                           record.q_closed[i:i + 1])])
        set_equal_axes(ax, pts)
        ax.set_axis_off()
        ax.set_title(f"rank {int(rank[i])}: eps {float(record.epsilon[i]):.3f}\n"
                     f"int {float(record.interpenetration_cm3[i]):.2f} cm3, {int(record.n_contacts[i])} contacts",
                     fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_sample(cfg) -> dict[str, Any]:
    """`python -m fingan.sample checkpoint=<run or .pt> object=<name> | image=<npz> mesh=<file>`:
    n grasps per view, refined, closed, scored and ranked by epsilon -> grasps.parquet, a PNG of the
    best grasps of the first view and run.json in the run folder. Returns a summary dict."""
    import pandas as pd

    from ..checks import check_config
    from ..runtime import output_dir, seed_everything, write_run_record
    from .classes import GRASP_CLASSES
    from .training import cached_hand, load_checkpoint

    check_config(cfg, "sample")
    seed_everything(int(cfg.seed))
    if not cfg.get("checkpoint"):
        raise ValueError("checkpoint=<training run folder or checkpoints/last.pt> is required")
    model, ck = load_checkpoint(cfg.checkpoint)
    tcfg = ck["config"]
    hand = cached_hand(tcfg["hand"])
    refine_cfg = with_overrides(tcfg.get("refine"), cfg.get("refine"))
    obj, views, view_ids, dataset = _load_views(cfg, ck)
    n = int(cfg.n)
    rec, classes, tm = sample_grasps(model, hand, obj, views, n, int(cfg.seed), grasp_cfg=cfg.grasp,
                                     refine_cfg=refine_cfg, class_choice=cfg.get("class_choice"),
                                     t0_mode=tcfg["train"].get("t0", TrainConfig.t0))
    V = len(view_ids)
    view_local = torch.arange(V).repeat_interleave(n)
    rank = rank_by_epsilon(rec, view_local)
    rows = rec.rows()
    df = pd.DataFrame({
        "method": "multifingan", "dataset": dataset, "object": obj.name,
        "view": np.asarray(view_ids)[view_local.numpy()], "rank": rank.numpy(),
        **{k: rows[k] for k in ("epsilon", "volume", "legacy_epsilon", "interpenetration_cm3", "n_contacts")},
        "class": [GRASP_CLASSES[int(c)] for c in classes],
        "pose_t": rows["pose_t"], "pose_r": rows["pose_r"], "q": rows["q"], "q_open": rows["q_open"],
        # sampling is batched over the views: each grasp's share of the whole call
        "time_s": tm["total_s"] / max(1, V), "friction": rows["friction"],
    }).sort_values(["view", "rank"]).reset_index(drop=True)
    out = output_dir(cfg)
    df.to_parquet(out / "grasps.parquet", index=False)
    save_best_picture(hand, obj, rec, rank, view_local, out / "best_grasps.png", k=int(cfg.get("picture_top_k", 4)))
    top = df[df["rank"] < 10]
    summary = {"n_grasps": int(len(df)), "n_views": V, "object": obj.name, "checkpoint": ck["path"],
               "epsilon_top10": float(top["epsilon"].mean()),
               "interpenetration_top10_cm3": float(top["interpenetration_cm3"].mean()),
               "n_contacts_top10": float(top["n_contacts"].mean()),
               "force_closure": float((df["epsilon"] > 0).mean()), "timings": tm}
    write_run_record(cfg, out, summary)
    print(f"sample {dataset}/{obj.name}: {len(df)} grasps over {V} view(s), top-10 mean eps "
          f"{summary['epsilon_top10']:.4f}, force-closure {summary['force_closure']:.2f} -> "
          f"{out}/ (grasps.parquet, best_grasps.png, run.json)")
    summary["output_dir"] = str(out)
    return summary
