"""The paper's evaluation protocol for Multi-FinGAN and the annealing baseline (Lundell et al. 2021).

Per object of the chosen dataset split(s):

- ``method=multifingan`` (a checkpoint of `python -m fingan.train`): render the object from
  `eval.n_views` (paper: 5) viewpoints (`fingan.data.generation.render_object` with the render
  settings the checkpoint's training data used, a Fibonacci lattice turned by the seed
  `object_seed(eval.view_seed, name)`, so never the stored training or validation views), and per
  view sample `eval.grasps_per_view` (paper: 110) grasps: encode, classify, generate, refine,
  close and score (`fingan.model.sampling.sample_grasps`).
- ``method=annealing``: one planner run (`baseline` config, paper budget 75000 steps), every
  candidate closed and scored (`fingan.data.candidates.plan_and_score`; the palm placed by `refine.palm`
  as the samplers': with retreat, a candidate inside the object is first backed out to first
  contact; with contact, every candidate moves along its approach to first contact); view = -1.
- ``method=untrained``: Multi-FinGAN's sampling on the same fresh views with a freshly
  initialised model (no checkpoint; class prior q_c from `method.class_joints`): the class-mean
  spread and uniformly random palm-facing approaches, refined, closed and scored the same way.
- ``method=heuristic``: per view `eval.grasps_per_view` approach-to-first-contact grasps
  (`fingan.evaluation.heuristic`: uniform approach direction and roll, a uniform class's mean
  spread, the open hand moved from far out along its approach until it first touches, backed
  off by the contact tolerance), refined, closed and scored the same way; no image is used.

Sampling time ``time_s`` is measured the same way for both methods: the wall time (perf_counter)
of the one call that turns a ready object (mesh + SDF loaded) and, for Multi-FinGAN, one ready
rendered view into closed, scored grasps. Multi-FinGAN: encode + classify + generate + refine +
close + contacts + epsilon/volume/legacy + interpenetration of one view's grasps (untrained: the
same; heuristic: the first-contact search + refine + close + scores). Planner:
annealing + close + contacts + the same scores of all its candidates. Not timed: loading the
object and its SDF, rendering the views, loading the model, and one untimed warm-up call on the
first object (two grasps closed and scored, or sampled) that pays the process's one-off set-up
(the hand's cached sample tables, first-call kernels: ~10 s on a busy CPU) for both methods alike.
Every row of a view carries that
view's time; the per-object time is the mean over its views.

Ranking, columns and summary are `fingan.results`': within each (object, view), epsilon
descending, ties by interpenetration ascending, then the producer's order (the planner's
energy); ``rank`` 0 = best. All evaluated grasps are kept in ``grasps.parquet``
(`GRASP_COLUMNS`); ``summary.csv`` holds per object the means over its `eval.top_k` (paper: 10)
best grasps by epsilon across all its views (the report's `per_object_means` computes the same
numbers from the rows with the same `summarize`), the per-object time and the force-closure rate
(fraction of those top-k grasps with epsilon > 0).

A failing object is recorded (``run.json`` metrics ``failed``) and skipped. Finished objects are
kept in ``<run>/objects/`` and reused when the run is repeated with the same config
(`eval.resume`), so an interrupted evaluation resumes where it stopped.
"""

from __future__ import annotations

import json
import logging
import math
import time
import traceback
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import pandas as pd
import torch
from omegaconf import DictConfig, OmegaConf

from ..checks import check_config
from ..data.candidates import plan_and_score
from ..data.generation import render_object
from ..geometry import pose_matrix
from ..grasp import evaluate_grasps
from ..hand import cached_hand
from ..jobs import config_hash
from ..model import build_model
from ..model.checkpoint import checkpoint_file, load_checkpoint
from ..model.classes import GRASP_CLASSES
from ..model.refinement import refine_settings, with_overrides
from ..model.sampling import sample_grasps
from ..objects import ObjectLoadError, load_dataset, select_names
from ..paths import safe_filename
from ..results import GRASP_COLUMNS, empty_table, grasp_table, rank_per_view, summarize
from ..runtime import (
    atomic_path,
    atomic_write_text,
    output_dir,
    remove_stale_temporaries,
    seed_everything,
    write_run_record,
)
from ..schemas import EvalConfig, GraspConfig, RankingLimits, TrainConfig, settings
from ..tracking import Tracker, run_name_from_overrides
from .heuristic import class_joint_table, heuristic_grasps

log = logging.getLogger(__name__)

# What a finished evaluation job must still hold to be skipped (fingan.jobs.run_job checksums).
EVALUATE_OUTPUTS: tuple[str, ...] = ("grasps.parquet", "summary.csv")


def evaluation_inputs(cfg: DictConfig) -> list[Path]:
    """The files an evaluation reads whose content its config does not pin: the checkpoint
    (fingan.jobs.run_job redoes a finished evaluation when it changed)."""
    if str(cfg.method.name) != "multifingan" or not cfg.get("checkpoint"):
        return []
    return [checkpoint_file(cfg.checkpoint)]


def object_seed(seed: int, name: str) -> int:
    """A per-object seed in [0, 2^31) from a run seed and the object's name (stable across runs)."""
    return (int(seed) * 1_000_003 + zlib.crc32(str(name).encode())) % (2**31)


# ----------------------------------------------------------------------------------------------
# Methods
# ----------------------------------------------------------------------------------------------


@dataclass
class ViewResult:
    """The grasps one method produced for one (object, view): record (GraspRecord, producer order),
    classes (B,) class names ("" when the method has none), time_s the timed call (module doc),
    timings the method's own split of it (s)."""

    view: int
    record: Any
    classes: list[str]
    time_s: float
    timings: dict[str, float] = field(default_factory=dict)


class AnnealingMethod:
    """The GraspIt!-style planner: one run per object, every candidate closed and scored. Its palm is
    placed by `refine.palm` as the samplers' (`fingan.grasp.approach.place_palm`): with retreat, a
    candidate whose open hand overlaps the object by up to the planner's collision tolerance is
    backed out to first contact before it is closed; with contact, every candidate's open hand
    moves along its approach to first contact (GraspIt's approach to contact), forward or back."""

    name = "annealing"

    def __init__(self, cfg: DictConfig):
        self.cfg = cfg
        self.hand = cached_hand(cfg.hand)
        self.variant = ""
        rs = refine_settings(with_overrides(None, cfg.get("refine")))  # checks the values
        self.palm, self.approach_travel = str(rs["palm"]), float(rs["approach_travel"])
        self.backoff = float(settings(GraspConfig, cfg.grasp).contact_tolerance)

    def run(self, obj, seed: int) -> list[ViewResult]:
        t = time.perf_counter()
        sc = plan_and_score(
            self.hand,
            obj,
            self.cfg.baseline,
            self.cfg.grasp,
            seed=int(seed),
            eval_batch=self.cfg.eval.get("eval_batch", 128),
            palm=self.palm,
            backoff=self.backoff,
            approach_travel=self.approach_travel,
        )
        dt = time.perf_counter() - t
        return [
            ViewResult(
                view=-1,
                record=sc.record,
                classes=[""] * len(sc),
                time_s=dt,
                timings={
                    "plan_s": sc.plan_s,
                    "score_s": sc.score_s,
                    "n_evaluations": float(sc.plan.n_evaluations),
                },
            )
        ]

    def warmup(self, obj) -> None:
        """Untimed: close and score two grasps, so one-off per-process set-up (the hand's cached
        sample tables, first-call kernels) is not charged to the first object's time."""
        _warm_scores(self.hand, obj, self.cfg.grasp)

    def describe(self) -> dict[str, Any]:
        b = self.cfg.baseline
        return {
            "method": self.name,
            "steps": int(b.steps),
            "k0": int(b.get("k0", 0)),
            "n_chains": int(b.n_chains),
            "keep_best": int(b.keep_best),
            "palm": self.palm,
            **({"approach_travel": self.approach_travel} if self.palm == "contact" else {}),
        }


def checkpoint_sampler(checkpoint: Any, refine_overrides: Any = None) -> tuple[Any, dict, Any, dict, Any]:
    """What sampling from a trained checkpoint needs (`sample_grasps`'s arguments besides the views):
    (model, checkpoint dict, the checkpoint's hand, its refinement settings with the command's
    `refine.*` overrides on top, its `train.t_init`)."""
    model, ck = load_checkpoint(checkpoint)
    tcfg = ck["config"]
    refine_cfg = with_overrides(tcfg.get("refine"), refine_overrides)  # refine.*: as in sample
    t_init_mode = (tcfg.get("train") or {}).get("t_init", TrainConfig.t_init)  # the default's one home
    return model, ck, cached_hand(tcfg["hand"]), refine_cfg, t_init_mode


class MultiFinGANMethod:
    """A trained Multi-FinGAN (`python -m fingan.train` checkpoint) on freshly rendered views."""

    name = "multifingan"

    def __init__(self, cfg: DictConfig):
        if not cfg.get("checkpoint"):
            raise ValueError(
                "method=multifingan needs checkpoint=<training run folder or checkpoints/last.pt> "
                "(train one with `python -m fingan.train`), or use method=annealing"
            )
        self.cfg = cfg
        self.model, self.ck, self.hand, self.refine_cfg, self.t_init_mode = checkpoint_sampler(
            cfg.checkpoint, cfg.get("refine")
        )
        self.variant = str((self.ck["config"].get("loss") or {}).get("variant", "none"))
        self.render_cfg, self.train_seed, self.render_source = self._render_settings()
        self.n_views = int(cfg.eval.n_views)
        self.n = int(cfg.eval.grasps_per_view)
        if self.n_views < 1 or self.n < 1:
            raise ValueError(f"eval.n_views={self.n_views} and eval.grasps_per_view={self.n} must be >= 1")

    def _render_settings(self) -> tuple[DictConfig, int | None, str]:
        """(render config, the training data's seed or None, source): the render config the
        checkpoint's training data recorded in its manifest (so images match what the encoder saw;
        source = the manifest's path), else this config's `render` (source "config");
        `method.render` entries override single keys."""
        manifest = Path(str((self.ck or {}).get("data_root", ""))) / "manifest.json"
        base, seed, source = None, None, "config"
        from_ck = self.ck is not None and self.cfg.method.get("render_from", "checkpoint") == "checkpoint"
        if from_ck and manifest.is_file():
            try:
                mcfg = json.loads(manifest.read_text()).get("config") or {}
                base, seed = mcfg.get("render"), mcfg.get("seed")
                if base is not None:  # a manifest without render settings: this config's, named so below
                    source = str(manifest)
            except (OSError, json.JSONDecodeError):
                base = None
        if base is None:
            base = OmegaConf.to_container(self.cfg.render, resolve=True)
        over = (
            OmegaConf.to_container(self.cfg.method.render, resolve=True)
            if self.cfg.method.get("render")
            else {}
        )
        return OmegaConf.create({**base, **over}), seed, source

    def view_seed(self, name: str) -> int:
        s = object_seed(int(self.cfg.eval.view_seed), name)
        if self.train_seed is not None and s == object_seed(int(self.train_seed), name):
            s = (s + 1) % (2**31)  # the dataset's own lattice: never evaluate on the training views
        return s

    def run(self, obj, seed: int) -> list[ViewResult]:
        rcfg = self.render_cfg.copy()
        rcfg.n_views = self.n_views
        views = render_object(obj, rcfg, self.view_seed(obj.name))
        out = []
        for v in range(len(views)):
            one = {
                "rgb": views.rgb[v],
                "depth": views.depth[v],
                "mask": views.mask[v],
                "T_world_camera": views.T_world_camera[v],
            }
            t = time.perf_counter()
            rec, classes, tm = sample_grasps(
                self.model,
                self.hand,
                obj,
                one,
                self.n,
                int(seed) + v,
                grasp_cfg=self.cfg.grasp,
                refine_cfg=self.refine_cfg,
                class_choice=self.cfg.method.get("class_choice"),
                t_init_mode=self.t_init_mode,
            )
            dt = time.perf_counter() - t
            out.append(
                ViewResult(
                    view=v,
                    record=rec,
                    classes=[GRASP_CLASSES[int(c)] for c in classes],
                    time_s=dt,
                    timings={k: float(x) for k, x in tm.items() if not k.startswith("score.")},
                )
            )
        return out

    def warmup(self, obj) -> None:
        """Untimed: sample two grasps from a canonical view (see AnnealingMethod.warmup)."""
        rcfg = self.render_cfg.copy()
        rcfg.n_views = 1
        views = render_object(obj, rcfg, None)
        one = {
            "rgb": views.rgb[0],
            "depth": views.depth[0],
            "mask": views.mask[0],
            "T_world_camera": views.T_world_camera[0],
        }
        sample_grasps(
            self.model,
            self.hand,
            obj,
            one,
            2,
            0,
            grasp_cfg=self.cfg.grasp,
            refine_cfg=self.refine_cfg,
            t_init_mode=self.t_init_mode,
        )

    def describe(self) -> dict[str, Any]:
        return {
            "method": self.name,
            "checkpoint": self.ck.get("path"),
            "variant": self.variant,
            "epoch": int(self.ck.get("epoch", -1)),
            "n_views": self.n_views,
            "grasps_per_view": self.n,
            "render_from": self.render_source,
            "render": OmegaConf.to_container(self.render_cfg, resolve=True),
        }


class UntrainedMethod(MultiFinGANMethod):
    """The untrained Multi-FinGAN (conf/method/untrained.yaml): `MultiFinGANMethod`'s views and
    sampling (`sample_grasps`) with a freshly initialised model (weights seeded by `seed`) whose
    class prior q_c is set (`class_joint_table`); the hand is this config's `hand`, the
    refinement layer `RefineConfig` with the command's `refine.*` overrides, the views rendered with
    this config's `render` (+ `method.render`)."""

    name = "untrained"

    def __init__(self, cfg: DictConfig):
        self.cfg = cfg
        m = cfg.method
        with torch.random.fork_rng():  # the initial weights depend on the seed alone
            torch.manual_seed(int(cfg.seed))
            self.model = build_model(m.model, m.encoder)
        self.model.set_class_joints(class_joint_table(m.get("class_joints"), m.labels))
        self.ck = None
        self.hand = cached_hand(cfg.hand)
        self.variant = ""
        self.refine_cfg = with_overrides(None, cfg.get("refine"))
        self.t_init_mode = m.get("t_init", TrainConfig.t_init)
        self.render_cfg, self.train_seed, self.render_source = self._render_settings()
        self.n_views = int(cfg.eval.n_views)
        self.n = int(cfg.eval.grasps_per_view)
        if self.n_views < 1 or self.n < 1:
            raise ValueError(f"eval.n_views={self.n_views} and eval.grasps_per_view={self.n} must be >= 1")

    def describe(self) -> dict[str, Any]:
        return {
            "method": self.name,
            "init_seed": int(self.cfg.seed),
            "class_joints": self.cfg.method.get("class_joints"),
            "t_init": self.t_init_mode,
            "n_views": self.n_views,
            "grasps_per_view": self.n,
            "render": OmegaConf.to_container(self.render_cfg, resolve=True),
        }


class HeuristicMethod:
    """Approach to first contact (conf/method/heuristic.yaml, `fingan.evaluation.heuristic`):
    eval.n_views x eval.grasps_per_view grasps per object, seeded per view like Multi-FinGAN's
    (seed + view; the views render nothing: the sampler uses no image)."""

    name = "heuristic"

    def __init__(self, cfg: DictConfig):
        self.cfg = cfg
        m = cfg.method
        self.hand = cached_hand(cfg.hand)
        self.variant = ""
        self.refine_cfg = with_overrides(None, cfg.get("refine"))
        self.class_joints = class_joint_table(m.get("class_joints"), m.labels)
        tol = float(settings(GraspConfig, cfg.grasp).contact_tolerance)
        self.search = {
            "backoff": tol if m.get("backoff") is None else float(m.backoff),
            "margin": float(m.margin),
            "min_step": float(m.min_step),
            "max_steps": int(m.max_steps),
            "safety": float(m.safety),
            "precision": float(m.precision),
        }
        self.n_views = int(cfg.eval.n_views)
        self.n = int(cfg.eval.grasps_per_view)
        if self.n_views < 1 or self.n < 1:
            raise ValueError(f"eval.n_views={self.n_views} and eval.grasps_per_view={self.n} must be >= 1")

    def _sample(self, obj, n: int, seed: int) -> dict[str, Any]:
        return heuristic_grasps(
            self.hand,
            obj,
            n,
            seed,
            class_joints=self.class_joints,
            grasp_cfg=self.cfg.grasp,
            refine_cfg=self.refine_cfg,
            **self.search,
        )

    def run(self, obj, seed: int) -> list[ViewResult]:
        out = []
        for v in range(self.n_views):
            t = time.perf_counter()
            res = self._sample(obj, self.n, int(seed) + v)
            dt = time.perf_counter() - t
            out.append(
                ViewResult(
                    view=v,
                    record=res["record"],
                    classes=[GRASP_CLASSES[int(c)] for c in res["classes"]],
                    time_s=dt,
                    timings={k: float(x) for k, x in res["timings"].items() if not k.startswith("score.")},
                )
            )
        return out

    def warmup(self, obj) -> None:
        """Untimed: two grasps (see AnnealingMethod.warmup)."""
        self._sample(obj, 2, 0)

    def describe(self) -> dict[str, Any]:
        return {
            "method": self.name,
            "class_joints": self.cfg.method.get("class_joints"),
            "n_views": self.n_views,
            "grasps_per_view": self.n,
            **self.search,
        }


def _warm_scores(hand, obj, cfg_grasp) -> None:
    c = obj.center_of_mass.detach().cpu().float()
    t = torch.stack(
        [
            c + torch.tensor([0.0, 0.0, -(float(obj.max_radius) + 0.09)]),
            c + torch.tensor([0.0, 0.0, float(obj.max_radius) + 0.09]),
        ]
    )
    r = torch.tensor([[0.0, 0.0, 0.0], [math.pi, 0.0, 0.0]])  # palm normal (+z) towards the centre
    evaluate_grasps(hand, obj, pose_matrix(t, r), torch.zeros(2, 7), cfg_grasp)


METHODS = {
    "annealing": AnnealingMethod,
    "multifingan": MultiFinGANMethod,
    "heuristic": HeuristicMethod,
    "untrained": UntrainedMethod,
}


def make_method(cfg: DictConfig):
    name = str(cfg.method.name)
    if name not in METHODS:
        raise ValueError(f"method={name} is unknown; choose one of {sorted(METHODS)} (conf/method/)")
    return METHODS[name](cfg)


# ----------------------------------------------------------------------------------------------
# Objects
# ----------------------------------------------------------------------------------------------


def _split_cap(max_objects: Any, split: str) -> int | None:
    if max_objects is None:
        return None
    if hasattr(max_objects, "get"):
        v = max_objects.get(split, None)
        return None if v is None else int(v)
    return int(max_objects)


def evaluation_objects(
    cfg_dataset: DictConfig, split: str = "all", max_objects: Any = None, names: Any = None
) -> Iterator[tuple[str, Any]]:
    """(split name, ObjectSet) for every split evaluated: `split` is a key of `dataset.splits` or
    "all" (each split in turn; an object is listed under the first split that holds it).
    max_objects: None (the dataset's own cap), an int, or {split: int}; names: explicit object
    names or patterns (then the caps do not apply)."""
    splits_cfg = cfg_dataset.get("splits") or {}
    keys = [str(k) for k in splits_cfg.keys()]
    if split in (None, "all"):
        wanted = keys
    elif str(split) in keys:
        wanted = [str(split)]
    else:
        raise ValueError(
            f"eval.split={split} is not a split of dataset {cfg_dataset.name} (have {keys}, or all)"
        )
    pool = None
    if names:
        pats = [str(names)] if isinstance(names, str) else [str(n) for n in names]
        pool = load_dataset(cfg_dataset, names=pats).names
    seen: set[str] = set()
    for s in wanted:
        dcfg = cfg_dataset.copy()
        if pool is not None:
            chosen = [n for n in select_names(pool, splits_cfg, s) if n not in seen]
            if not chosen:
                continue
            objs = load_dataset(dcfg, names=chosen)
        else:
            cap = _split_cap(max_objects, s)
            if cap is not None:
                OmegaConf.update(dcfg, "max_objects", cap, force_add=True)
            objs = load_dataset(dcfg, split=s)
            objs.entries = [e for e in objs.entries if e.name not in seen]
        seen.update(objs.names)
        if objs.entries or objs.skipped:
            yield s, objs


# ----------------------------------------------------------------------------------------------
# Rows
# ----------------------------------------------------------------------------------------------


def view_frame(
    vr: ViewResult, *, method: str, variant: str, dataset: str, split: str, obj: str
) -> pd.DataFrame:
    """One (object, view)'s grasps as rows of the grasps.parquet schema (GRASP_COLUMNS; rank still -1)."""
    return grasp_table(
        vr.record,
        GRASP_COLUMNS,
        method=method,
        variant=variant,
        dataset=dataset,
        split=split,
        object=obj,
        view=int(vr.view),
        rank=-1,
        time_s=float(vr.time_s),
        **{"class": [str(c) for c in vr.classes]},
    )


# ----------------------------------------------------------------------------------------------
# The command
# ----------------------------------------------------------------------------------------------


def _finite(x: Any) -> float | None:
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _split_means(summary: pd.DataFrame) -> dict[str, float]:
    """Mean over objects of the per-object summary, per split (`<split>/<column>`) and overall."""
    cols = ["epsilon", "legacy_epsilon", "interpenetration_cm3", "n_contacts", "time_s", "force_closure_rate"]
    out: dict[str, float] = {}
    if len(summary) == 0:
        return out
    for c in cols:
        v = _finite(summary[c].mean())
        if v is not None:
            out[f"all/{c}"] = v
    for s, g in summary.groupby("split", sort=True):
        for c in cols:
            v = _finite(g[c].mean())
            if v is not None:
                out[f"{s or 'none'}/{c}"] = v
        out[f"{s or 'none'}/n_objects"] = float(len(g))
    return out


def run_evaluate(cfg: DictConfig, out_dir: str | Path | None = None) -> dict[str, Any]:
    """`python -m fingan.evaluate`: evaluate `cfg.method` on `cfg.dataset` (split `cfg.eval.split`)
    and write grasps.parquet, summary.csv and run.json to `out_dir` (default: the run folder,
    `fingan.runtime.output_dir`); log them to MLflow (`tracking`). Returns the run.json metrics."""
    if str(cfg.method.name) == AnnealingMethod.name:
        check_config(cfg, "baseline")
    seed_everything(int(cfg.seed))
    if cfg.eval.get("threads"):
        torch.set_num_threads(int(cfg.eval.threads))
    out = Path(out_dir) if out_dir is not None else output_dir(cfg)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)
    t_start = time.perf_counter()
    method = make_method(cfg)
    dataset = str(cfg.dataset.name)
    top_k = int(cfg.eval.top_k)
    rank_by = settings(EvalConfig, cfg.eval).rank_by
    limits = settings(RankingLimits, cfg.get("ranking"))

    # finished objects of an interrupted run with the same config are reused
    part = out / "objects"
    part.mkdir(exist_ok=True)
    remove_stale_temporaries(part)
    h = config_hash(cfg)
    if getattr(method, "ck", None) is not None:  # another checkpoint at the same path: not the same run
        h = f"{h}-{method.ck['sha256'][:16]}"
    stamp = part / "config_hash.txt"
    if not cfg.eval.get("resume", True) or not stamp.is_file() or stamp.read_text().strip() != h:
        for p in part.glob("*"):
            p.unlink()
        atomic_write_text(stamp, h)

    frames: list[pd.DataFrame] = []
    objects: dict[str, dict[str, Any]] = {}
    failed: dict[str, str] = {}
    skipped: dict[str, str] = {}
    warmed = False
    tags = {"command": "evaluate", "method": method.name, "dataset": dataset, "variant": method.variant}
    with Tracker(
        cfg.get("tracking"),
        cfg,
        run_name=f"evaluate-{method.name}-{dataset}:{run_name_from_overrides()}",
        tags=tags,
    ) as tracker:
        for split, objs in evaluation_objects(
            cfg.dataset, str(cfg.eval.split), cfg.eval.get("max_objects"), cfg.eval.get("objects")
        ):
            for n, _p, why in objs.skipped:
                skipped[f"{split}/{n}"] = str(why)
            for i, entry in enumerate(objs.entries):
                key = f"{split}/{entry.name}"
                base = part / safe_filename(f"{split}__{entry.name}")
                pq, js = base.with_suffix(".parquet"), base.with_suffix(".json")
                if pq.is_file() and js.is_file():
                    try:
                        done_df, done_info = pd.read_parquet(pq), json.loads(js.read_text())
                        frames.append(done_df)
                        objects[key] = done_info
                        continue
                    except Exception as exc:  # noqa: BLE001 - a truncated or foreign file: evaluate it again
                        log.warning(
                            "evaluate %s: unreadable finished object %s (%s: %s), evaluating it again",
                            key,
                            pq,
                            type(exc).__name__,
                            exc,
                        )
                t_obj = time.perf_counter()
                try:
                    obj = objs.load(i)
                    if not warmed:
                        method.warmup(obj)
                        warmed = True
                    seed = object_seed(int(cfg.seed), entry.name)
                    results = method.run(obj, seed)
                    df = pd.concat(
                        [
                            view_frame(
                                vr,
                                method=method.name,
                                variant=method.variant,
                                dataset=dataset,
                                split=split,
                                obj=entry.name,
                            )
                            for vr in results
                        ],
                        ignore_index=True,
                    )
                    df["rank"] = rank_per_view(df, rank_by, limits).to_numpy()
                    info = {
                        "status": "done",
                        "seed": seed,
                        "n_grasps": int(len(df)),
                        "seconds": 0.0,
                        "views": [
                            {"view": vr.view, "n": len(vr.record), "time_s": vr.time_s, **vr.timings}
                            for vr in results
                        ],
                    }
                except ObjectLoadError as exc:
                    skipped[key] = str(exc)
                    continue
                except Exception as exc:  # noqa: BLE001 - one bad object never sinks the run
                    failed[key] = f"{type(exc).__name__}: {exc}"
                    objects[key] = {
                        "status": "failed",
                        "error": failed[key],
                        "traceback": traceback.format_exc(),
                    }
                    log.error("evaluate %s %s failed: %s", method.name, key, failed[key])
                    continue
                info["seconds"] = time.perf_counter() - t_obj
                with atomic_path(pq) as tmp:
                    df.to_parquet(tmp, index=False)
                atomic_write_text(js, json.dumps(info, default=float))
                frames.append(df)
                objects[key] = info
                eps = df.loc[(df["rank"] >= 0) & (df["rank"] < top_k), "epsilon"]
                log.info(
                    "evaluate %s %s: %d grasps, %.1f s, best eps %.4f",
                    method.name,
                    key,
                    len(df),
                    info["seconds"],
                    float(eps.max()) if len(eps) else float("nan"),
                )

        frames = [f for f in frames if len(f)]
        grasps = pd.concat(frames, ignore_index=True)[list(GRASP_COLUMNS)] if frames else empty_table()
        grasps = grasps.sort_values(["split", "object", "view", "rank"], kind="stable").reset_index(drop=True)
        if top_k < 1:
            raise ValueError(f"eval.top_k must be >= 1, got {top_k}")
        summary = summarize(grasps, top_k, by=rank_by, limits=limits)
        gpath, spath = out / "grasps.parquet", out / "summary.csv"
        with atomic_path(gpath) as tmp:
            grasps.to_parquet(tmp, index=False)
        with atomic_path(spath) as tmp:
            summary.to_csv(tmp, index=False)
        means = _split_means(summary)
        metrics: dict[str, Any] = {
            **method.describe(),
            "dataset": dataset,
            "split": str(cfg.eval.split),
            "top_k": top_k,
            "rank_by": rank_by,
            "n_objects": int(len(summary)),
            "n_grasps": int(len(grasps)),
            "n_failed": len(failed),
            "n_skipped": len(skipped),
            "failed": failed,
            "skipped": skipped,
            "means": means,
            "seconds": time.perf_counter() - t_start,
            "torch_threads": torch.get_num_threads(),
            "grasps": str(gpath),
            "summary": str(spath),
            "objects": {k: {kk: vv for kk, vv in v.items() if kk != "traceback"} for k, v in objects.items()},
        }
        if failed:
            metrics["tracebacks"] = {
                k: v.get("traceback", "") for k, v in objects.items() if v.get("status") == "failed"
            }
        record = write_run_record(cfg, out, metrics)
        tracker.log_metrics(
            {k.replace("/", "_"): v for k, v in means.items()}
            | {"n_objects": len(summary), "n_failed": len(failed), "n_grasps": len(grasps)}
        )
        for p in (gpath, spath, record):
            tracker.log_artifact(p)
    print(
        f"evaluate {method.name}{'/' + method.variant if method.variant else ''} on {dataset} "
        f"(split {cfg.eval.split}): {len(summary)} objects, {len(grasps)} grasps, {len(failed)} failed, "
        f"{len(skipped)} skipped; top-{top_k} mean eps {means.get('all/epsilon', float('nan')):.4f}, "
        f"interpenetration {means.get('all/interpenetration_cm3', float('nan')):.3f} cm3, "
        f"time {means.get('all/time_s', float('nan')):.2f} s per view -> {out}"
    )
    return {k: v for k, v in metrics.items() if k not in ("objects", "tracebacks")}
