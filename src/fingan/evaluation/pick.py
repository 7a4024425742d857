"""The paper's real-robot experiment (Table III) in simulation: `python -m fingan.pick`.

Per object of `dataset` / `split` (scene seed = `seed` + the object's index, as `fingan.complete`):
1. render: the object dropped and settled on a table, one RGB-D view from the D435 at 45 degrees
   (`fingan.perception.render_scene`);
2. segment without ground truth (`segment_depth`);
3. complete the segmented cloud with each `pick.shapes` entry (a completer of
   `fingan.perception.COMPLETERS`, or `true_mesh`: the true mesh as it settled, so the cost of
   perception shows) and build the grasp object from the completed mesh (SDF, samples, centre);
   the world frame (table top at z = 0) is the completed object's frame;
4. grasps on the completed shape, `pick.grasps` (paper: 20) per method: `multifingan` (a
   checkpoint; the RGB-D view cropped around the segmented object as the training renders frame it,
   t0 = the completed shape's centre) or `annealing` (the planner at `baseline`'s budget, its best
   `pick.grasps` states kept);
5. scored on the completed shape (`evaluate_grasps`);
6. fitted above the table (`fit_above_table`, unless `pick.reach.fit_backoffs=[]`: each grasp slid
   back along its approach, the fingers opened and closed against the object and the table) and
   ranked by the paper's rule: reachable (`fingan.evaluation.reachability`: hand clear of the table
   over the approach and closing, the palm on the camera's side), then `pick.rank_by` (execution:
   within the penetration-depth limit, highest epsilon);
7. the chosen grasp executed on the TRUE object on the table (`fingan.sim.simulate_grasp`, the `sim`
   group's protocol, with the table), and scored on the true mesh as well (true_epsilon, true_depth_mm).
   `pick.execution=guarded` (default) executes it as a robot would: a guarded move
   (`fingan.grasp.approach.guarded_approach`: the open hand from the pre-grasp along the approach,
   stopped at its first contact with the true object or at the plan; `approach_short_mm` says how far
   short) and each finger from open toward the planned closure, stopped before its first contact
   (`fingers_to_first_contact`); the protocol starts from there. A grasp planned on a completion
   that under-fills the unseen side then closes on the object instead of starting inside it
   (`invalid_grasp`); `planned` starts the protocol from the scored pose and joints.

Every stage's wall time is recorded per row: render_s, segment_s, complete_s (completion and
surface), build_s (the grasp object), grasp_s (the paper's "grasp evaluation time": generating
and scoring the grasps), reach_s (the fit and the reachability test), sim_s. Outcomes (`sim_reason`): the simulator's, or
`perception_failed` (segmentation / completion / build raised: the robot has nothing to plan on),
`no_grasp` (no reachable admissible grasp); both count as failures. `error` (the planner, the network
or the simulator raised) is not an outcome and no rate counts it.

Writes `pick.parquet` / `pick.csv` (one row per object, shape and method), the Table III of the
paper's form (`pick_table.md` / `.tex`) and `figure1.png` (`fingan.report.pick`), and `run.json`. Finished objects are kept in
`<run>/objects/` and reused when the run is repeated with the same config (`pick.resume`).
"""

from __future__ import annotations

import json
import logging
import math
import time
import traceback
from typing import Any

import numpy as np
import pandas as pd
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from ..baseline.planning import palm_facing_poses
from ..data.candidates import plan_and_score
from ..geometry import matrix_to_axis_angle
from ..grasp import evaluate_grasps
from ..grasp.approach import fingers_to_first_contact, guarded_approach
from ..hand import cached_hand
from ..jobs import config_hash
from ..model.sampling import sample_grasps
from ..objects import load_dataset
from ..perception import (
    COMPLETERS,
    PartialView,
    chamfer_mm,
    complete,
    completed_object,
    mask_iou,
    render_scene,
    segment_depth,
    volumetric_iou,
)
from ..perception.scene import SceneView
from ..paths import safe_filename
from ..render import Renderer
from ..report.pick import pick_texts, stored_views, write_pick_report
from ..results import check_rank_by, grasp_table, ranking_score, top_k
from ..runtime import (
    atomic_path,
    atomic_write_text,
    output_dir,
    remove_stale_temporaries,
    seed_everything,
    write_run_record,
)
from ..schemas import (
    CameraConfig,
    PerceptionConfig,
    PickConfig,
    RankingLimits,
    settings,
)
from ..sim import HandSpec, SimObject, SimSettings, Table, simulate_grasp
from ..sim.scene import rotation_between
from ..tracking import Tracker, run_name_from_overrides
from .protocol import checkpoint_sampler
from .reachability import fit_above_table, reachability, workspace_rotations

log = logging.getLogger(__name__)

PICK_METHODS = ("multifingan", "annealing")
PICK_EXECUTIONS = ("guarded", "planned")
TRUE_SHAPE = "true_mesh"
PERCEPTION_FAILED = "perception_failed"
NO_GRASP = "no_grasp"
PICK_ERROR = "error"
PICK_COLUMNS = [
    "dataset",
    "object",
    "seed",
    "shape",
    "method",
    "n_grasps",
    "n_reachable",
    "n_admissible",
    "epsilon",
    "penetration_depth_mm",
    "required_force_n",
    "true_epsilon",
    "true_depth_mm",
    "min_height_mm",
    "backoff_mm",
    "approach_short_mm",
    "pose_t",
    "pose_r",
    "q",
    "sim_success",
    "sim_reason",
    "sim_detail",
    "sim_engine",
    "sim_protocol",
    "sim_collision",
    "mask_iou",
    "shape_iou",
    "chamfer_mm",
    "render_s",
    "segment_s",
    "complete_s",
    "build_s",
    "grasp_s",
    "reach_s",
    "sim_s",
    "error",
]


def _error(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


# --------------------------------------------------------------------------------------------
# the network's view of the scene


def object_crop(
    view: SceneView, mask: np.ndarray, center_world: np.ndarray, radius: float, fill: float
) -> dict[str, Any]:
    """The scene view as the training renders frame an object (`render.fill`: the bounding sphere's
    silhouette radius = `fill` x half the image): a square crop centred on the projection of
    `center_world` (3,) m, side 2 x projected radius / fill px (pixels beyond the image: background,
    depth 0, mask False), and the camera turned to look at the centre (so the object sits on the
    optical axis, as in training). Returns the `sample_grasps` view: rgb (S, S, 3), depth (S, S),
    mask (S, S), T_world_camera (4, 4)."""
    K, T_wc = view.camera.K, view.camera.T_world_camera
    c_cam = np.linalg.inv(T_wc) @ np.r_[np.asarray(center_world, dtype=np.float64), 1.0]
    z = float(c_cam[2])
    if z <= 0:
        raise ValueError("the object centre is behind the camera")
    u = K[0, 0] * c_cam[0] / z + K[0, 2]
    v = K[1, 1] * c_cam[1] / z + K[1, 2]
    half = max(4, int(math.ceil(K[1, 1] * float(radius) / z / float(fill))))
    H, W = view.depth.shape
    rows = np.arange(int(round(v)) - half, int(round(v)) + half)
    cols = np.arange(int(round(u)) - half, int(round(u)) + half)
    inside = (rows[:, None] >= 0) & (rows[:, None] < H) & (cols[None] >= 0) & (cols[None] < W)
    r, c = np.clip(rows, 0, H - 1)[:, None], np.clip(cols, 0, W - 1)[None]
    rgb = np.where(inside[..., None], view.rgb[r, c], 0).astype(np.uint8)
    depth = np.where(inside, view.depth[r, c], 0.0).astype(np.float32)
    crop_mask = inside & mask[r, c]
    T = np.asarray(T_wc, dtype=np.float64).copy()
    T[:3, :3] = T_wc[:3, :3] @ rotation_between(
        np.array([0.0, 0.0, 1.0]), c_cam[:3] / np.linalg.norm(c_cam[:3])
    )
    return {"rgb": rgb, "depth": depth, "mask": crop_mask, "T_world_camera": T}


# --------------------------------------------------------------------------------------------
# the methods


class PickMethods:
    """What every object needs, built once: the hands, the checkpoint, the settings."""

    def __init__(self, cfg: DictConfig):
        self.cfg = cfg
        self.pick = settings(PickConfig, cfg.get("pick"))
        bad = [m for m in self.pick.methods if m not in PICK_METHODS]
        if bad:
            raise ValueError(f"pick.methods: unknown {bad}; use {', '.join(PICK_METHODS)}")
        bad = [s for s in self.pick.shapes if s != TRUE_SHAPE and s not in COMPLETERS]
        if bad:
            known = ", ".join([TRUE_SHAPE, *sorted(COMPLETERS)])
            raise ValueError(f"pick.shapes: unknown {bad}; use {known}")
        if int(self.pick.grasps) < 1:
            raise ValueError(f"pick.grasps must be >= 1, got {self.pick.grasps}")
        check_rank_by(self.pick.rank_by, "pick.rank_by")
        if self.pick.execution not in PICK_EXECUTIONS:
            raise ValueError(f"pick.execution={self.pick.execution!r}: use {' or '.join(PICK_EXECUTIONS)}")
        self.limits = settings(RankingLimits, cfg.get("ranking"))
        self.hand = cached_hand(cfg.hand)
        self.hand_spec = HandSpec.from_cfg(cfg.hand)
        self.sim = SimSettings.from_cfg(cfg.sim)
        self.model = None
        if "multifingan" in self.pick.methods:
            if not cfg.get("checkpoint"):
                raise ValueError(
                    "pick.methods has multifingan: pass checkpoint=<training run folder or "
                    "checkpoints/last.pt> (`python -m fingan.train`), or pick.methods=[annealing]"
                )
            self.model, self.ck, self.model_hand, self.refine_cfg, self.t_init_mode = checkpoint_sampler(
                cfg.checkpoint, cfg.get("refine")
            )
            self.fill = float((self.ck["config"].get("render") or {}).get("fill", cfg.render.fill))

    def grasps(self, method: str, obj, view: SceneView, mask: np.ndarray, seed: int):
        """(GraspRecord of the method's grasps on the completed object `obj` (world frame), seconds).
        With `pick.reach.sample_in_workspace` both start from approaches in the robot's workspace
        (`workspace_rotations`): Multi-FinGAN's r0, the planner's initial palm-facing poses."""
        n = int(self.pick.grasps)
        reach = self.pick.reach
        centre = obj.center_of_mass.double().numpy()
        camera = view.camera.T_world_camera[:3, 3]
        gen = torch.Generator().manual_seed(int(seed) + 7919)  # apart from the samplers' own streams

        def rotations(k: int, g: torch.Generator) -> torch.Tensor:
            return workspace_rotations(
                self.hand, k, g, camera_position=camera, object_center=centre, cfg=reach
            )

        t = time.perf_counter()
        if method == "multifingan":
            crop = object_crop(view, mask, centre, obj.max_radius, self.fill)
            r0 = None
            if reach.sample_in_workspace:
                R_wc = torch.as_tensor(crop["T_world_camera"][:3, :3], dtype=torch.float64)
                r0 = matrix_to_axis_angle(R_wc.T @ rotations(n, gen).double()).float()
            record, _, _ = sample_grasps(
                self.model,
                self.model_hand,
                obj,
                crop,
                n,
                seed,
                grasp_cfg=self.cfg.grasp,
                refine_cfg=self.refine_cfg,
                t_init_mode=self.t_init_mode,
                r0=r0,
            )
        else:
            baseline = self.cfg.baseline.copy()
            OmegaConf.update(baseline, "keep_best", n)
            initial = None
            if reach.sample_in_workspace:
                standoff = float(baseline.init.standoff)
                c = obj.center_of_mass.float()

                def initial(k: int, g: torch.Generator) -> torch.Tensor:
                    return palm_facing_poses(self.hand, c, float(obj.max_radius) + standoff, rotations(k, g))

            record = plan_and_score(
                self.hand, obj, baseline, self.cfg.grasp, seed=seed, initial_pose=initial
            ).record
        return record, time.perf_counter() - t


# --------------------------------------------------------------------------------------------
# one object


def _shape_object(shape: str, view: SceneView, partial: PartialView, pc: PerceptionConfig, obj):
    """(grasp object of the shape in the world frame, the mesh, complete_s, build_s)."""
    t = time.perf_counter()
    if shape == TRUE_SHAPE:
        mesh = view.mesh_world
    else:
        mesh = complete(partial, shape, pc.completion).mesh
    complete_s = time.perf_counter() - t if shape != TRUE_SHAPE else 0.0
    t = time.perf_counter()
    built = completed_object(
        mesh,
        name=f"{obj.name}_{shape}",
        dataset=obj.dataset,
        mass=obj.mass if math.isfinite(obj.mass) else None,
    )
    return built, mesh, complete_s, time.perf_counter() - t


def pick_object(
    obj, index: int, cfg: DictConfig, ctx: PickMethods, renderer: Renderer, keep: dict | None = None
) -> list[dict[str, Any]]:
    """The rows of one object (one per shape and method); never raises. `keep` (a dict) receives the
    view for Figure 1: rgb, mask, and per completed shape its mesh (`<shape>_vertices`, `<shape>_faces`)."""
    pc = settings(PerceptionConfig, cfg.get("perception"))
    cam = settings(CameraConfig, cfg.get("camera"))
    pick = ctx.pick
    seed = int(cfg.seed) + int(index)
    # any draw from the global generators depends on this object's seed alone, not on the run's seed
    # or on the objects before it, so a run split into parts (seed = the part's offset) picks the same
    seed_everything(seed)
    base = {"dataset": obj.dataset, "object": obj.name, "seed": seed}
    combos = [(s, m) for s in pick.shapes for m in pick.methods]
    try:
        view = render_scene(obj.mesh, cam, pc.scene, seed=seed, renderer=renderer)
        base["render_s"] = float(view.info["settle_wall_s"] + view.info["render_s"])
        t = time.perf_counter()
        seg = segment_depth(view.depth, view.camera.K, pc.segment, seed=seed)
        base["segment_s"] = time.perf_counter() - t
        base["mask_iou"] = mask_iou(seg.mask, view.mask)
    except Exception as exc:  # noqa: BLE001 - one object never sinks the others
        return [
            {
                **base,
                "shape": s,
                "method": m,
                "sim_success": False,
                "sim_reason": PERCEPTION_FAILED,
                "error": _error(exc),
            }
            for s, m in combos
        ]
    partial = PartialView(seg.cloud, view.depth, seg.mask, view.camera, seg.plane)
    if keep is not None:
        keep.update(rgb=view.rgb, mask=seg.mask)
    table = Table(
        top_z=0.0,
        size=tuple(float(x) for x in pc.scene.table_size),
        thickness=float(pc.scene.table_thickness),
        friction=float(pc.scene.friction),
    )
    true_sim = SimObject.from_grasp_object(obj)
    T_world_object = view.T_world_object
    T_object_world = torch.as_tensor(np.linalg.inv(T_world_object), dtype=torch.float32)
    camera_position = view.camera.T_world_camera[:3, 3]
    rows: list[dict[str, Any]] = []
    for shape in pick.shapes:
        sbase = {**base, "shape": shape}
        try:
            shaped, mesh, complete_s, build_s = _shape_object(shape, view, partial, pc, obj)
            sbase.update(complete_s=complete_s, build_s=build_s)
            if keep is not None:
                keep.update(
                    {f"{shape}_vertices": np.asarray(mesh.vertices), f"{shape}_faces": np.asarray(mesh.faces)}
                )
            if shape != TRUE_SHAPE:
                m = pc.metrics
                sbase["shape_iou"] = volumetric_iou(mesh, view.mesh_world, m.iou_resolution)
                sbase["chamfer_mm"] = chamfer_mm(mesh, view.mesh_world, m.chamfer_samples, m.seed)
        except Exception as exc:  # noqa: BLE001 - nothing to plan on: the robot fails this pick
            for method in pick.methods:
                rows.append(
                    {
                        **sbase,
                        "method": method,
                        "sim_success": False,
                        "sim_reason": PERCEPTION_FAILED,
                        "error": _error(exc),
                    }
                )
            continue
        for method in pick.methods:
            row = {**sbase, "method": method}
            try:
                record, grasp_s = ctx.grasps(method, shaped, view, seg.mask, seed)
                row.update(grasp_s=grasp_s, n_grasps=len(record))
                t = time.perf_counter()
                if pick.reach.fit_backoffs:
                    record, reach, backoff = fit_above_table(
                        ctx.hand,
                        shaped,
                        record.pose,
                        record.q,
                        table_z=table.top_z,
                        camera_position=camera_position,
                        grasp_cfg=cfg.grasp,
                        cfg=pick.reach,
                        rank_by=pick.rank_by,
                        limits=ctx.limits,
                    )
                else:
                    reach = reachability(
                        ctx.hand,
                        record.pose,
                        record.q_closed,
                        record.q,
                        table_z=table.top_z,
                        object_center=shaped.center_of_mass.double().numpy(),
                        camera_position=camera_position,
                        cfg=pick.reach,
                    )
                    backoff = np.zeros(len(record))
                row["reach_s"] = time.perf_counter() - t
                df = grasp_table(record, view=0, reachable=reach.reachable)
                df = df.assign(method=method, variant="", dataset=obj.dataset, split="", object=obj.name)
                row["n_reachable"] = int(reach.reachable.sum())
                row["n_admissible"] = int(ranking_score(df, "execution", ctx.limits).notna().sum())
                # the paper's rule: among the reachable grasps, the best by the ranking
                best = top_k(df[df["reachable"]], 1, [], pick.rank_by, limits=ctx.limits)
                if len(best) == 0:
                    row.update(sim_success=False, sim_reason=NO_GRASP)
                    rows.append(row)
                    continue
                i = int(df.index.get_loc(best.index[0]))
                T_world_palm = record.pose[i].double()
                row.update(
                    epsilon=float(record.epsilon[i]),
                    penetration_depth_mm=float(record.penetration_depth_mm[i]),
                    required_force_n=float(record.required_force_n[i]),
                    min_height_mm=1000.0 * float(reach.min_height_m[i]),
                    backoff_mm=1000.0 * float(backoff[i]),
                    pose_t=T_world_palm[:3, 3].numpy().tolist(),
                    pose_r=matrix_to_axis_angle(T_world_palm[None, :3, :3])[0].numpy().tolist(),
                    q=record.q_closed[i].double().numpy().tolist(),
                )
                # the same grasp on the true object, in its own frame
                T_obj_palm = T_object_world @ record.pose[i : i + 1].float()
                true_rec = evaluate_grasps(
                    ctx.hand, obj, T_obj_palm, record.q_closed[i : i + 1], cfg.grasp, close=False
                )
                row.update(
                    true_epsilon=float(true_rec.epsilon[0]),
                    true_depth_mm=float(true_rec.penetration_depth_mm[0]),
                )
                if pick.simulate:
                    t = time.perf_counter()
                    T_exec, q_exec = T_obj_palm, record.q_closed[i : i + 1]
                    if pick.execution == "guarded":
                        # the world stops the hand and its fingers: the true object, not the shape
                        # the grasp was planned on
                        stop = guarded_approach(
                            ctx.hand, obj.sdf, T_obj_palm, record.q[i : i + 1], pick.reach.pregrasp_distance
                        )
                        T_exec = stop.pose
                        q_exec = fingers_to_first_contact(
                            ctx.hand, obj.sdf, T_exec, ctx.hand.open_fingers(record.q[i : i + 1]), q_exec
                        )
                        row["approach_short_mm"] = 1000.0 * float(stop.short[0])
                    T = T_exec[0].double().numpy()
                    res = simulate_grasp(
                        ctx.hand_spec,
                        true_sim,
                        T[:3, 3],
                        matrix_to_axis_angle(torch.as_tensor(T[None, :3, :3]))[0].numpy(),
                        q_exec[0].double().numpy(),
                        ctx.sim,
                        seed=seed,
                        T_world_object=T_world_object,
                        table=table,
                    )
                    row.update(
                        sim_s=time.perf_counter() - t,
                        sim_success=bool(res.success),
                        sim_reason=res.reason,
                        sim_detail=res.detail,
                        sim_engine=ctx.sim.engine,
                        sim_protocol=ctx.sim.protocol,
                        sim_collision=res.collision,
                    )
            except Exception as exc:  # noqa: BLE001 - a failing method keeps its row, as an error
                log.debug("pick %s/%s/%s: %s", obj.name, shape, method, traceback.format_exc())
                row.update(sim_success=False, sim_reason=PICK_ERROR, error=_error(exc))
            rows.append(row)
    return rows


# --------------------------------------------------------------------------------------------
# the command


def _frame(rows: list[dict[str, Any]]) -> pd.DataFrame:
    df = pd.DataFrame(rows).reindex(columns=PICK_COLUMNS)
    for col in (
        "error",
        "sim_detail",
        "sim_engine",
        "sim_protocol",
        "sim_collision",
        "sim_reason",
        "pose_t",
        "pose_r",
        "q",
    ):
        df[col] = df[col].astype(object).where(df[col].notna(), None)
    df["sim_success"] = df["sim_success"].fillna(False).astype(bool)
    return df


def run_pick(cfg: DictConfig) -> dict[str, Any]:
    """The command (see the module doc); returns {table (the rows), output_dir}."""
    t_start = time.perf_counter()
    seed_everything(int(cfg.seed))
    ctx = PickMethods(cfg)
    cam = settings(CameraConfig, cfg.get("camera"))
    names = cfg.get("names")
    objset = load_dataset(cfg.dataset, split=cfg.get("split"), names=None if names is None else list(names))
    out = output_dir(cfg)
    part = out / "objects"
    part.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(part)
    h = config_hash(cfg)
    if ctx.model is not None:
        h = f"{h}-{ctx.ck['sha256'][:16]}"
    stamp = part / "config_hash.txt"
    if not ctx.pick.resume or not stamp.is_file() or stamp.read_text().strip() != h:
        for p in part.glob("*"):
            p.unlink()
        atomic_write_text(stamp, h)
    frames: list[pd.DataFrame] = []
    tags = {"command": "pick", "dataset": str(cfg.dataset.name)}
    with Tracker(
        cfg.get("tracking"), cfg, run_name=f"pick:{run_name_from_overrides()}", tags=tags
    ) as tracker:
        with Renderer(cam.width, cam.height, cam.fov_deg, cam.near, cam.far) as renderer:
            bar = tqdm(
                range(len(objset.entries)), desc="pick", unit="obj", disable=not cfg.get("progress", True)
            )
            for i in bar:
                entry = objset.entries[i]
                pq = part / f"{safe_filename(entry.name)}.parquet"
                if pq.is_file():
                    try:
                        frames.append(pd.read_parquet(pq))
                        continue
                    except Exception:  # noqa: BLE001 - a truncated file: pick it again
                        log.warning("pick: unreadable finished object %s, picking it again", pq)
                try:
                    obj = objset.load(i)
                except Exception as exc:  # noqa: BLE001 - an unloadable object keeps its rows
                    rows = [
                        {
                            "dataset": entry.dataset,
                            "object": entry.name,
                            "shape": s,
                            "method": m,
                            "error": _error(exc),
                            "sim_reason": PICK_ERROR,
                        }
                        for s in ctx.pick.shapes
                        for m in ctx.pick.methods
                    ]
                else:
                    keep: dict[str, Any] = {}
                    rows = pick_object(
                        obj, i, cfg, ctx, renderer, keep if i < int(ctx.pick.figures) else None
                    )
                    if keep:
                        with atomic_path(part / f"{safe_filename(entry.name)}.view.npz") as tmp:
                            with open(tmp, "wb") as fh:
                                np.savez_compressed(fh, **keep)
                df = _frame(rows)
                with atomic_path(pq) as tmp:
                    df.to_parquet(tmp, index=False)
                frames.append(df)
                ok = df[df["sim_reason"] != PICK_ERROR]
                bar.set_postfix(success=f"{int(ok['sim_success'].sum())}/{len(ok)}")
        # one form for fresh and reused objects (parquet gives NaN for None, arrays for lists)
        df = _frame(pd.concat(frames, ignore_index=True).to_dict("records") if frames else [])
        with atomic_path(out / "pick.parquet") as tmp:
            df.to_parquet(tmp, index=False)
        figure_shape = next((sh for sh in ctx.pick.shapes if sh != TRUE_SHAPE), TRUE_SHAPE)
        views = stored_views(
            out, df["object"].drop_duplicates().tolist(), figure_shape, int(ctx.pick.figures)
        )
        ranking, setup = pick_texts(cfg)
        write_pick_report(
            df,
            out,
            ranking=ranking,
            setup=setup,
            hand=ctx.hand,
            views=views,
            figure_shape=figure_shape,
            figure_method=ctx.pick.methods[0],
        )
        metrics = _metrics(df)
        metrics.update(ranking_text=ranking, setup_text=setup, wall_s=time.perf_counter() - t_start)
        write_run_record(cfg, out, metrics)
        tracker.log_metrics(
            {k: v for k, v in metrics.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
        )
    log.info(
        "pick: %s",
        json.dumps({k: v for k, v in metrics.items() if k in ("objects", "rows", "errors", "wall_s")}),
    )
    return {"table": df, "output_dir": out}


def _metrics(df: pd.DataFrame) -> dict[str, Any]:
    """Success counts per (shape, method), errors excluded; the run's totals."""
    per = []
    for (shape, method), g in df.groupby(["shape", "method"], sort=True):
        ok = g[g["sim_reason"] != PICK_ERROR]
        per.append(
            {
                "shape": shape,
                "method": method,
                "n": int(len(ok)),
                "successes": int(ok["sim_success"].sum()),
                "errors": int(len(g) - len(ok)),
            }
        )
    return {
        "objects": int(df["object"].nunique()) if len(df) else 0,
        "rows": int(len(df)),
        "errors": int((df["sim_reason"] == PICK_ERROR).sum()) if len(df) else 0,
        "per_method": per,
    }
