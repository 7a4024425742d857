"""`python -m fingan.sample checkpoint=<train run> object=<name>` (or `image=<npz> mesh=<file>`)

Samples n grasps per view with a trained Multi-FinGAN (`fingan.model.sampling.sample_grasps`:
encode, classify, generate, refine, close and score), ranks them by epsilon per view and writes
grasps.parquet (docs/conventions.md columns, method=multifingan), best_grasps.png and run.json to
the run folder (conf/sample.yaml). `run_sample(cfg)` is the plain function tests call.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import hydra
import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import torch
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from torch import Tensor
from omegaconf import DictConfig

from .checks import check_config, exit_on_config_error
from .data.dataset import GraspDataset, _resolve_path, read_manifest
from .grasp import GraspRecord
from .hand import cached_hand
from .hand.draw import draw_hand, hand_triangles, set_equal_axes
from .model.checkpoint import load_checkpoint
from .model.classes import GRASP_CLASSES
from .model.refinement import with_overrides
from .model.sampling import sample_grasps
from .objects import load_object
from .paths import CONF_DIR
from .results import check_rank_by, grasp_table, record_ranks, top_k
from .runtime import output_dir, seed_everything, write_run_record
from .schemas import DataConfig, SampleConfig, TrainConfig, settings


def _load_views(cfg: SampleConfig, ck: dict) -> tuple[Any, dict[str, Any], list[int], str]:
    """(object, views, view indices, dataset name) from `object=` (the checkpoint's dataset) or
    `image=` + `mesh=`."""
    if cfg.image:
        if not cfg.mesh:
            raise ValueError(
                "image=<npz> needs mesh=<object mesh file> (the grasps are refined and scored on it)"
            )
        with np.load(_resolve_path(cfg.image)) as z:
            missing = [k for k in ("rgb", "T_world_camera") if k not in z]
            if missing:
                raise ValueError(
                    f"{cfg.image}: missing arrays {missing} (need rgb, depth, mask, K, T_world_camera)"
                )
            views = {k: z[k] for k in ("rgb", "depth", "mask", "K", "T_world_camera") if k in z}
        obj = load_object(_resolve_path(cfg.mesh), units=cfg.mesh_units)
        n_views = 1 if np.asarray(views["rgb"]).ndim == 3 else len(views["rgb"])
        return obj, views, list(range(n_views)), "custom"
    if not cfg.object:
        raise ValueError(
            "give object=<name> (an object of the checkpoint's dataset) or image=<npz> mesh=<file>"
        )
    root = Path(cfg.data.root) if cfg.data.root else Path(ck["data_root"])
    ds_cfg = ck.get("dataset_config") or ck["config"]["dataset"]
    manifest = read_manifest(root)
    name = cfg.object
    entry = manifest["objects"].get(name)
    if entry is None or entry.get("status") != "done":
        raise KeyError(
            f"object {name!r} is not a finished object of {root} "
            f"(have: {sorted(n for n, e in manifest['objects'].items() if e.get('status') == 'done')})"
        )
    d = GraspDataset(
        root,
        split=entry.get("split"),
        dataset_cfg=ds_cfg,
        val_views=settings(DataConfig, ck["config"].get("data")).val_views,
    )
    o = d.object_names.index(name)
    sel = cfg.views
    if sel in ("val", "train"):
        idx = d.views_of(o, sel == "val")
    elif sel == "all":
        idx = (d.view_object == o).nonzero().squeeze(-1)
    else:
        local = torch.as_tensor([int(i) for i in sel])
        idx = ((d.view_object == o).nonzero().squeeze(-1))[local]
    if cfg.max_views:
        idx = idx[: cfg.max_views]
    views = {
        "rgb": d.rgb[idx],
        "depth": d.depth[idx],
        "mask": d.mask[idx],
        "T_world_camera": d.T_world_camera[idx],
    }
    return (
        d.objects[o],
        views,
        d.view_local[idx].tolist(),
        str(manifest.get("config", {}).get("dataset", {}).get("name", ds_cfg.get("name", "dataset"))),
    )


def save_best_picture(
    hand, obj, record: GraspRecord, rank: Tensor, view: Tensor, path, *, k: int = 4
) -> None:
    """PNG of the k best grasps of the first view: the object mesh and the closed hand."""
    matplotlib.use("Agg", force=False)

    rows = [int(i) for i in torch.nonzero((view == view.min()) & (rank >= 0) & (rank < k)).squeeze(-1)]
    rows.sort(key=lambda i: int(rank[i]))
    fig = plt.figure(figsize=(3.6 * max(1, len(rows)), 3.8))
    verts, faces = np.asarray(obj.mesh.vertices), np.asarray(obj.mesh.faces)
    for j, i in enumerate(rows):
        ax = fig.add_subplot(1, max(1, len(rows)), j + 1, projection="3d")
        ax.add_collection3d(
            Poly3DCollection(verts[faces], facecolors=(0.6, 0.65, 0.75, 0.5), edgecolors="none")
        )
        draw_hand(ax, hand, record.pose[i : i + 1], record.q_closed[i : i + 1], alpha=0.9)
        pts = np.concatenate(
            [verts]
            + [v for _, v, _ in hand_triangles(hand, record.pose[i : i + 1], record.q_closed[i : i + 1])]
        )
        set_equal_axes(ax, pts)
        ax.set_axis_off()
        ax.set_title(
            f"rank {int(rank[i])}: eps {float(record.epsilon[i]):.3f}\n"
            f"int {float(record.interpenetration_cm3[i]):.2f} cm3, {int(record.n_contacts[i])} contacts",
            fontsize=8,
        )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_sample(cfg) -> dict[str, Any]:
    """`python -m fingan.sample checkpoint=<run or .pt> object=<name> | image=<npz> mesh=<file>`:
    n grasps per view, refined, closed, scored and ranked by epsilon -> grasps.parquet, a PNG of the
    best grasps of the first view and run.json in the run folder. Returns a summary dict."""
    check_config(cfg, "sample")
    s = settings(SampleConfig, cfg)
    seed_everything(s.seed)
    if s.threads:
        torch.set_num_threads(int(s.threads))
    if not s.checkpoint:
        raise ValueError("checkpoint=<training run folder or checkpoints/last.pt> is required")
    model, ck = load_checkpoint(s.checkpoint)
    tcfg = ck["config"]
    hand = cached_hand(tcfg["hand"])
    refine_cfg = with_overrides(tcfg.get("refine"), cfg.refine)
    obj, views, view_ids, dataset = _load_views(s, ck)
    n = s.n
    rec, classes, tm = sample_grasps(
        model,
        hand,
        obj,
        views,
        n,
        s.seed,
        grasp_cfg=cfg.grasp,
        refine_cfg=refine_cfg,
        class_choice=s.class_choice,
        t_init_mode=settings(TrainConfig, tcfg["train"]).t_init,
    )
    V = len(view_ids)
    view_local = torch.arange(V).repeat_interleave(n)
    rank_by = check_rank_by(s.rank_by)
    rank = record_ranks(rec, view_local, rank_by, s.ranking)
    df = (
        grasp_table(
            rec,
            method="multifingan",
            dataset=dataset,
            object=obj.name,
            view=np.asarray(view_ids)[view_local.numpy()],
            rank=rank.numpy(),
            **{"class": [GRASP_CLASSES[int(c)] for c in classes]},
            # sampling is batched over the views: each grasp's share of the whole call
            time_s=tm["total_s"] / max(1, V),
        )
        .sort_values(["view", "rank"])
        .reset_index(drop=True)
    )
    out = output_dir(cfg)
    df.to_parquet(out / "grasps.parquet", index=False)
    save_best_picture(hand, obj, rec, rank, view_local, out / "best_grasps.png", k=s.picture_top_k)
    top = top_k(df[df["rank"] >= 0], 10, ["view"], by="rank", ties=())  # the 10 best ranked of every view
    summary = {
        "n_grasps": int(len(df)),
        "n_views": V,
        "object": obj.name,
        "checkpoint": ck["path"],
        "rank_by": rank_by,
        "epsilon_top10": float(top["epsilon"].mean()),
        "interpenetration_top10_cm3": float(top["interpenetration_cm3"].mean()),
        "n_contacts_top10": float(top["n_contacts"].mean()),
        "force_closure": float((df["epsilon"] > 0).mean()),
        "timings": tm,
    }
    write_run_record(cfg, out, summary)
    print(
        f"sample {dataset}/{obj.name}: {len(df)} grasps over {V} view(s), top-10 mean eps "
        f"{summary['epsilon_top10']:.4f}, force-closure {summary['force_closure']:.2f} -> "
        f"{out}/ (grasps.parquet, best_grasps.png, run.json)"
    )
    summary["output_dir"] = str(out)
    return summary


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="sample")
def main(cfg: DictConfig) -> None:
    with exit_on_config_error():
        run_sample(cfg)


if __name__ == "__main__":
    main()
