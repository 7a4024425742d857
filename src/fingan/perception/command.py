"""`python -m fingan.complete`: one view per object -> segmentation -> each completion baseline -> metrics.

Per object of `dataset` / `split` (scene seed = `seed` + the object's index in the split): render the
table scene (`render_scene`), segment it without ground truth (`segment_depth`; mask IoU against the
renderer's mask), complete the segmented cloud with every `perception.completion.methods` entry,
optionally build the completed GraspObject (`completion.completed_object`), and score the completed
mesh against the true mesh in the world frame (volumetric IoU, Chamfer mm). Writes
`completion.parquet` and `completion.csv` (one row per object and method; a failing object or method
keeps its row, with `error`) and `run.json` (settings, per-method means) to the run folder.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import pandas as pd
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from ..objects import load_dataset
from ..render import Renderer
from ..runtime import atomic_path, output_dir, seed_everything, write_run_record
from ..schemas import CameraConfig, CompletionTrainConfig, PerceptionConfig, settings
from ..tracking import Tracker, run_name_from_overrides
from .cnn import train_completion
from .completion import COMPLETERS, PartialView, complete, completed_object
from .metrics import chamfer_mm, mask_iou, volumetric_iou
from .scene import render_scene
from .segmentation import segment_depth

log = logging.getLogger(__name__)

COLUMNS = [
    "dataset",
    "object",
    "method",
    "seed",
    "mask_iou",
    "shape_iou",
    "chamfer_mm",
    "segment_s",
    "complete_s",
    "build_s",
    "view_s",
    "render_s",
    "object_points",
    "tilt_deg",
    "noise",
    "error",
    "build_error",
]


def _error(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def evaluate_object(obj, index: int, cfg: DictConfig, renderer: Renderer) -> list[dict[str, Any]]:
    """The rows of one object (one per method); never raises."""
    pc = settings(PerceptionConfig, cfg.get("perception"))
    cam = settings(CameraConfig, cfg.get("camera"))
    seed = int(cfg.seed) + int(index)
    base = {"dataset": obj.dataset, "object": obj.name, "seed": seed, "noise": cam.noise.model}
    try:
        view = render_scene(obj.mesh, cam, pc.scene, seed=seed, renderer=renderer)
        seg = segment_depth(view.depth, view.camera.K, pc.segment, seed=seed)
    except Exception as exc:  # noqa: BLE001 - one object never sinks the others
        return [{**base, "method": m, "error": _error(exc)} for m in pc.completion.methods]
    base.update(
        mask_iou=mask_iou(seg.mask, view.mask),
        segment_s=seg.time_s,
        render_s=view.info["render_s"],
        object_points=len(seg.cloud),
        tilt_deg=view.info["tilt_deg"],
    )
    partial = PartialView(seg.cloud, view.depth, seg.mask, view.camera, seg.plane)
    rows = []
    for method in pc.completion.methods:
        row = {**base, "method": method}
        try:
            done = complete(partial, method, pc.completion)
            row["complete_s"] = done.time_s
            row["view_s"] = seg.time_s + done.time_s  # what a robot waits for: segment + complete
            m = pc.metrics
            row["shape_iou"] = volumetric_iou(done.mesh, view.mesh_world, m.iou_resolution)
            row["chamfer_mm"] = chamfer_mm(done.mesh, view.mesh_world, m.chamfer_samples, m.seed)
            if pc.completion.build:
                t0 = time.perf_counter()
                try:
                    completed_object(done.mesh, name=f"{obj.name}_{method}", dataset=obj.dataset)
                    row["build_s"] = time.perf_counter() - t0
                except Exception as exc:  # noqa: BLE001 - the shape is scored; its build failed
                    row["build_error"] = _error(exc)
        except Exception as exc:  # noqa: BLE001 - a failing method keeps its row
            row["error"] = _error(exc)
        rows.append(row)
    return rows


def summary(df: pd.DataFrame) -> list[dict[str, Any]]:
    """Per dataset and method: n objects scored, errors, and the means of the metrics and times."""
    out = []
    for (ds, method), g in df.groupby(["dataset", "method"], sort=True):
        ok = g["error"].isna()
        rec = {"dataset": ds, "method": method, "n": int(ok.sum()), "errors": int((~ok).sum())}
        for col in ("mask_iou", "shape_iou", "chamfer_mm", "segment_s", "complete_s", "build_s", "view_s"):
            vals = pd.to_numeric(g.loc[ok, col], errors="coerce").dropna()
            rec[col] = float(vals.mean()) if len(vals) else math.nan
        out.append(rec)
    return out


def run_complete(cfg: DictConfig) -> dict[str, Any]:
    """The command (see the module doc); returns {table, summary, output_dir}.

    `complete.train=true`: first train the `cnn` completer on `train_data` (fingan.perception.cnn;
    checkpoint <output dir>/checkpoints/last.pt, MLflow through `tracking`), then evaluate with it
    (`cnn` is added to the methods and `perception.completion.checkpoint` points at the new one)."""
    t_start = time.perf_counter()
    seed_everything(int(cfg.seed))
    tc = settings(CompletionTrainConfig, cfg.get("complete"))
    if tc.train:
        out = output_dir(cfg)
        tags = {"command": "complete"}
        with Tracker(cfg.get("tracking"), cfg, run_name=run_name_from_overrides(), tags=tags) as tr:
            ckpt = train_completion(cfg, out, tr)
            tr.log_artifact(ckpt, "checkpoints")
        cfg = cfg.copy()
        OmegaConf.update(cfg, "perception.completion.checkpoint", str(ckpt))
        if cfg.output_dir is None:
            OmegaConf.update(cfg, "output_dir", str(out))
        methods = list(cfg.perception.completion.methods)
        if "cnn" not in methods:
            OmegaConf.update(cfg, "perception.completion.methods", methods + ["cnn"], merge=False)
    pc = settings(PerceptionConfig, cfg.get("perception"))
    unknown = [m for m in pc.completion.methods if m not in COMPLETERS]
    if unknown:
        raise ValueError(
            f"perception.completion.methods: unknown {unknown}; known: {', '.join(sorted(COMPLETERS))}"
        )
    cam = settings(CameraConfig, cfg.get("camera"))
    names = cfg.get("names")
    objset = load_dataset(cfg.dataset, split=cfg.get("split"), names=None if names is None else list(names))
    rows: list[dict[str, Any]] = []
    with Renderer(cam.width, cam.height, cam.fov_deg, cam.near, cam.far) as renderer:
        bar = tqdm(
            range(len(objset.entries)), desc="complete", unit="obj", disable=not cfg.get("progress", True)
        )
        for i in bar:
            entry = objset.entries[i]
            try:
                obj = objset.load(i)
            except Exception as exc:  # noqa: BLE001 - an unloadable object keeps its rows
                rows += [
                    {"dataset": entry.dataset, "object": entry.name, "method": m, "error": _error(exc)}
                    for m in pc.completion.methods
                ]
                continue
            rows += evaluate_object(obj, i, cfg, renderer)
    df = pd.DataFrame(rows).reindex(columns=COLUMNS)
    for col in ("error", "build_error"):
        df[col] = df[col].astype(object).where(df[col].notna(), None)
    out = output_dir(cfg)
    with atomic_path(out / "completion.parquet") as tmp:
        df.to_parquet(tmp, index=False)
    with atomic_path(out / "completion.csv") as tmp:
        df.to_csv(tmp, index=False)
    summ = summary(df)
    metrics = {
        "objects": len(objset.entries),
        "rows": len(df),
        "errors": int(df["error"].notna().sum()),
        "build_errors": int(df["build_error"].notna().sum()),
        "summary": summ,
        "wall_s": time.perf_counter() - t_start,
    }
    write_run_record(cfg, out, metrics)
    for r in summ:
        log.info(
            "%s/%s: n=%d mask IoU %.3f shape IoU %.3f Chamfer %.1f mm, complete %.2f s, %d errors",
            r["dataset"],
            r["method"],
            r["n"],
            r["mask_iou"],
            r["shape_iou"],
            r["chamfer_mm"],
            r["complete_s"],
            r["errors"],
        )
    return {"table": df, "summary": summ, "output_dir": out}
