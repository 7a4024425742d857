"""Training Multi-FinGAN: data, the WGAN-GP loop, checkpoints (exact resume), validation.

`run_train(cfg)` (conf/train.yaml, `python -m fingan.train`) is the command; `train(cfg, out_dir)`
the loop; `fingan.model.checkpoint.load_checkpoint(path)` rebuilds a trained model for sampling and
evaluation.

Data: a generated dataset folder (docs/conventions.md, "Generated dataset"; read by
`fingan.data.GraspDataset`), `data.root` or, when null, the newest
`data/cache/datasets/<dataset.name>-*` (`data.config_hash` picks one).
An item is one training grasp with one random training view of its object; an epoch is one
pass over the training grasps (in `train.batch_size` batches, capped by `max_steps_per_epoch`).

Initial translation t_init (config `train.t_init`): "center" is the paper's, t_init = the object centre; the default
"approach" backs the hand off along r0's approach direction until the palm centre is the
object's max radius from the centre (`fingan.model.sampling.initial_translation`): with the
palm frame at the centre the palm faces away from it (L_orient = 2, a stationary point) and the
hand starts inside the object. "first_contact" puts the palm where the open hand first touches the
object along r0's approach (the heuristic baseline's search, `first_contact_standoff`), so the
network learns corrections over the heuristic.

Train/test mismatch: r0 is the ground truth plus noise in training, uniform at test time;
`train.uniform_r0_fraction` of every batch's rows get a uniform r0 instead, and those rows enter
only the self-supervised geometric losses (L_cont, L_int, L_orient; not the critic nor L_disc,
which compare with the ground truth) and, with `loss.w_nearest` > 0, L_nearest: the pose of the
label grasp of the row's object and class nearest in rotation to that r0 (`nearest_label`).

Checkpoint selection (`val.select`): "last" keeps the last epoch; "execution" also writes
checkpoints/best.pt at every validation that raises the validation top-k epsilon under the
execution ranking (only grasps within `ranking.max_penetration_mm`, `fingan.results`), so
penetration never buys a selection; `fingan.model.checkpoint.checkpoint_file` reads best.pt
from a run folder that has one.

Frames: the image fixes a grasp only relative to the camera, so the networks work in the camera
frame of the item's view: T_camera_palm = inv(T_world_camera) @ T_object_palm (world = object
frame), t_init = the object centre in the camera frame, r0 = the camera-frame ground truth plus
Gaussian noise (`model.r0.train_sigma`). The generated (t, r) map back to the object frame
(T_world_camera @ T_camera_palm) for the refinement layer, the SDF losses and the scores; the
critic compares camera-frame grasps (q, t - t_init, r).

Iteration (the released code's schedule): every iteration draws a batch, runs the generator and
the refinement layer once, updates the critic (L_critic + w_gp L_gp) on the detached refined
grasps, and every `n_critic`-th iteration also updates encoder + classifier + generator on the
generator losses (`fingan.model.losses.generator_losses`).

Resume: checkpoints hold the model, both optimisers and schedulers, epoch and step, every RNG
state (Python, NumPy, torch and the loop's own generator), V_cont and the metric history, so a
resumed run continues bit for bit (`resume=true` reads <out_dir>/checkpoints/last.pt). Resuming
with another `model`/`encoder` or `loss` config than the checkpoint's is refused (the loss would
give the results the wrong ablation label) unless `resume_force=true`.

Checkpoint files (format 2, docs/conventions.md): only tensors and plain data (the config as a
plain dict, names, numbers), read with `torch.load(weights_only=True)`, so loading one never runs
code from it; `<name>.sha256` beside each one is written after it and checked on every load.
"""

from __future__ import annotations

import logging
import math
import random
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from ..checks import check_config
from ..data.dataset import GraspDataset, _resolve_path, resolve_dataset_root
from ..grasp import MultiObjectField
from ..hand import cached_hand
from ..jobs import run_job
from ..results import admissible, record_ranks
from ..runtime import (
    atomic_torch_save,
    output_dir,
    remove_stale_temporaries,
    seed_everything,
    sha256_sidecar,
    write_run_record,
    write_sha256_sidecar,
)
from ..geometry import axis_angle_to_matrix
from ..schemas import DataConfig, GraspConfig, RankingLimits, settings
from ..tracking import Tracker, run_name_from_overrides
from .checkpoint import (
    CHECKPOINT_FORMAT,
    CHECKPOINT_VERSION,
    CheckpointError,
    config_differences,
    load_weights,
    read_checkpoint,
)
from .classifier import multilabel_metrics
from .classes import NUM_CLASSES
from .generator import sample_r0_test
from .losses import (
    LossWeights,
    class_contact_prone_masks,
    contact_groups,
    contact_loss,
    contact_prone_mask,
    critic_losses,
    generator_losses,
    group_contact_masks,
    nearest_label,
    nearest_label_loss,
)
from .network import MultiFinGAN, build_model
from .refinement import refine_fingers
from .sampling import (
    center_in_camera,
    first_contact_standoff,
    grasp_to_camera,
    grasp_to_object,
    initial_standoff,
    initial_translation,
    sample_core,
)

log = logging.getLogger(__name__)

# What a finished training job must still hold to be skipped (fingan.jobs.run_job checksums).
TRAIN_OUTPUTS: tuple[str, ...] = ("checkpoints/last.pt", "checkpoints/last.pt.sha256")
# Config groups whose difference refuses a resume (resume_force=true overrides) / only warns.
RESUME_REFUSED = ("model", "encoder", "loss")
RESUME_WARNED = ("refine", "hand")


def _lr_factor(epoch: int, epochs: int, decay_epochs: int) -> float:
    """Constant, then linear decay to 0 over the last `decay_epochs` (factor for epoch index `epoch`)."""
    start = epochs - decay_epochs
    if decay_epochs <= 0 or epoch < start:
        return 1.0
    return max(0.0, 1.0 - (epoch - start) / decay_epochs)


class Trainer:
    """State of one training run; `fit()` runs the remaining epochs."""

    def __init__(self, cfg: DictConfig, out_dir: Path, *, data: GraspDataset | None = None, hand=None):
        self.cfg, self.out_dir = cfg, Path(out_dir)
        self.tc = cfg.train
        self.device = torch.device(str(self.tc.get("device", "cpu")))
        seed_everything(int(cfg.seed))
        self.gen = torch.Generator().manual_seed(int(cfg.seed) + 1)
        self.root = resolve_dataset_root(cfg) if data is None else data.root
        dcfg = settings(DataConfig, cfg.data)
        self.data = data or GraspDataset(
            self.root,
            split=dcfg.split,
            views="train",
            dataset_cfg=cfg.dataset,
            val_views=dcfg.val_views,
            max_objects=dcfg.max_objects,
        )
        self.hand = hand or cached_hand(cfg.hand)
        self.weights = LossWeights.from_cfg(cfg.loss)
        self.refine_cfg = OmegaConf.to_container(cfg.refine, resolve=True)
        self.model: MultiFinGAN = build_model(cfg.model, cfg.encoder).to(self.device)
        self.model.set_class_joints(self.data.class_joint_means)
        g_params = [
            p
            for m in (self.model.encoder, self.model.classifier, self.model.generator)
            for p in m.parameters()
            if p.requires_grad
        ]
        betas = tuple(float(b) for b in self.tc.betas)
        self.opt_g = torch.optim.Adam(g_params, lr=float(self.tc.lr), betas=betas)
        self.opt_d = torch.optim.Adam(
            self.model.critic.parameters(), lr=float(self.tc.lr_critic or self.tc.lr), betas=betas
        )
        E, D = int(self.tc.epochs), int(self.tc.lr_decay_epochs)
        self.sched_g = torch.optim.lr_scheduler.LambdaLR(self.opt_g, lambda e: _lr_factor(e, E, D))
        self.sched_d = torch.optim.lr_scheduler.LambdaLR(self.opt_d, lambda e: _lr_factor(e, E, D))
        self.epoch, self.step = 0, 0
        self.history: list[dict[str, float]] = []
        self.v_cont: torch.Tensor | None = None
        self.v_cont_rate: torch.Tensor | None = None
        self.v_cont_class: torch.Tensor | None = None  # (C, N) per-class V_cont (loss.cont_form=softmin)
        self.best: dict[str, float] | None = None  # the selected checkpoint's validation (val.select)
        self.q_real: torch.Tensor | None = None  # (G, 7) the training grasps' joints as the critic sees them
        self._images: torch.Tensor | None = None
        self._radius = torch.tensor([float(o.max_radius) for o in self.data.objects])
        self._train_views = [self.data.views_of(i, False) for i in range(len(self.data.object_names))]

    # -- setup --------------------------------------------------------------------------------
    def images(self) -> torch.Tensor:
        """Preprocessed images of every view (V, C, S, S), computed once (preprocess is deterministic)."""
        if self._images is None:
            chunks, enc, n = [], self.model.encoder, 64
            for s in range(0, len(self.data.rgb), n):
                chunks.append(
                    enc.preprocess(
                        self.data.rgb[s : s + n], self.data.depth[s : s + n], self.data.mask[s : s + n]
                    ).cpu()
                )
            self._images = torch.cat(chunks)
        return self._images

    def compute_v_cont(self) -> None:
        d = self.data
        field = MultiObjectField(d.grids, d.grasp_object)
        self.v_cont, self.v_cont_rate = contact_prone_mask(
            self.hand,
            field,
            d.grasp_pose,
            d.grasp_q,
            threshold=self.weights.contact_threshold,
            fraction=self.weights.contact_fraction,
        )
        log.info(
            "V_cont: %d of %d hand surface samples are contact-prone",
            int(self.v_cont.sum()),
            self.v_cont.numel(),
        )
        if self.weights.cont_form == "softmin":
            self.v_cont_class = class_contact_prone_masks(
                self.hand,
                field,
                d.grasp_pose,
                d.grasp_q,
                d.grasp_class,
                NUM_CLASSES,
                threshold=self.weights.contact_threshold,
                fraction=self.weights.contact_fraction,
                fallback=self.v_cont,
            )

    def group_masks(self) -> torch.Tensor | None:
        """(C, G, N) the per-class, per-group contact-prone samples (None unless cont_form=softmin)."""
        if self.v_cont_class is None:
            return None
        return group_contact_masks(self.v_cont_class, contact_groups(self.hand))

    def compute_q_real(self) -> None:
        """The critic's real joints: with `train.critic_real_q: refined` (default) each training
        grasp's fingers re-closed by the refinement layer, exactly as the generated grasps' are
        (from open to `refine.offset`), so the critic compares poses and spreads, not the planner's
        closing against the refinement's (a difference the generator could only chase by pushing
        the hand into the object); `raw`: the dataset's closed joints as they are."""
        d = self.data
        mode = str(self.tc.get("critic_real_q", "refined"))
        if mode == "raw":
            self.q_real = d.grasp_q.clone()
            return
        if mode != "refined":
            raise ValueError(f"train.critic_real_q must be 'refined' or 'raw', got {mode!r}")
        field = MultiObjectField(d.grids, d.grasp_object)
        self.q_real = refine_fingers(
            self.hand, field, d.grasp_pose, d.grasp_q, self.refine_cfg
        ).q_closed.detach()

    # -- checkpoints --------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """The checkpoint: tensors and plain data only (format 2, loadable with weights_only=True)."""
        kind, keys, pos, has_gauss, gauss = np.random.get_state()
        return {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "loss_variant": str(self.cfg.loss.get("variant", "")),
            "config": OmegaConf.to_container(self.cfg, resolve=True),
            "data_root": str(self.root),
            "object_names": self.data.object_names,
            "dataset_config": (self.data.manifest.get("config") or {}).get("dataset"),
            "model": self.model.state_dict(),
            "opt_g": self.opt_g.state_dict(),
            "opt_d": self.opt_d.state_dict(),
            "sched_g": self.sched_g.state_dict(),
            "sched_d": self.sched_d.state_dict(),
            "epoch": self.epoch,
            "step": self.step,
            "history": self.history,
            "v_cont": self.v_cont,
            "v_cont_rate": self.v_cont_rate,
            "v_cont_class": self.v_cont_class,
            "best": self.best,
            "rng": {
                "python": random.getstate(),
                "torch": torch.get_rng_state(),
                "loop": self.gen.get_state(),
                "numpy": {
                    "kind": str(kind),
                    "keys": torch.from_numpy(np.asarray(keys, dtype=np.int64)),
                    "pos": int(pos),
                    "has_gauss": int(has_gauss),
                    "gauss": float(gauss),
                },
            },
        }

    def save(self, path: Path) -> Path:
        """Write the checkpoint atomically, then its `.sha256` beside it."""
        atomic_torch_save(self.state_dict(), path)
        write_sha256_sidecar(path)
        return path

    def load(self, path: Path) -> None:
        """Resume from `path`: refused (CheckpointError, one sentence) when the checkpoint is damaged
        or foreign, or was trained with another model/encoder or loss config (resume_force=true
        resumes anyway where the weights fit)."""
        ck = read_checkpoint(path, device=self.device)
        old = ck["config"]
        force = bool(self.cfg.get("resume_force", False))
        for key in RESUME_REFUSED + RESUME_WARNED:
            diff = config_differences(old.get(key), OmegaConf.to_container(self.cfg[key], resolve=True), key)
            if not diff:
                continue
            if key in RESUME_WARNED or force:
                log.warning(
                    "resuming %s with a different `%s` config than it was trained with: %s",
                    path,
                    key,
                    "; ".join(diff),
                )
                continue
            why = (
                f"the resumed model, trained partly with loss {ck.get('loss_variant')!r}, would be reported as "
                f"{str(self.cfg.loss.get('variant', ''))!r}"
                if key == "loss"
                else "its weights belong to that model"
            )
            raise CheckpointError(
                f"cannot resume {path}: it was trained with a different `{key}` config "
                f"({'; '.join(diff)}) and {why}; resume with the checkpoint's `{key}`, train in a "
                "new run folder, or set resume_force=true"
            )
        load_weights(self.model, ck["model"], path)
        self.opt_g.load_state_dict(ck["opt_g"])
        self.opt_d.load_state_dict(ck["opt_d"])
        self.sched_g.load_state_dict(ck["sched_g"])
        self.sched_d.load_state_dict(ck["sched_d"])
        self.epoch, self.step, self.history = int(ck["epoch"]), int(ck["step"]), list(ck["history"])
        self.v_cont, self.v_cont_rate = ck["v_cont"], ck["v_cont_rate"]
        self.v_cont_class, self.best = ck.get("v_cont_class"), ck.get("best")
        if self.v_cont_class is None and self.weights.cont_form == "softmin":
            self.compute_v_cont()
        rng = ck["rng"]
        n = rng["numpy"]
        random.setstate(_as_tuples(rng["python"]))
        np.random.set_state(
            (n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["gauss"])
        )
        torch.set_rng_state(rng["torch"])
        self.gen.set_state(rng["loop"])

    # -- one iteration ------------------------------------------------------------------------
    def _batch(self, g: torch.Tensor) -> dict[str, torch.Tensor]:
        d = self.data
        obj = d.grasp_object[g]
        # one random training view of each grasp's object
        counts = torch.tensor([len(self._train_views[o]) for o in obj.tolist()])
        pick = (torch.rand(len(g), generator=self.gen) * counts).long().clamp_max(counts - 1)
        v = torch.stack([self._train_views[o][k] for o, k in zip(obj.tolist(), pick.tolist())])
        T_wc = d.T_world_camera[v]
        t_gt, r_gt = grasp_to_camera(T_wc, d.grasp_pose[g])
        return {
            "g": g,
            "v": v,
            "obj": obj,
            "T_wc": T_wc,
            "t_gt": t_gt,
            "r_gt": r_gt,
            "q_gt": d.grasp_q[g],
            "t_center": center_in_camera(T_wc, d.center[obj]),
            "center": d.center[obj],
            "radius": self._radius[obj],
            "cls": d.grasp_class[g],
            "labels": d.feasible[obj],
            "img": self.images()[v],
        }

    def train_step(self, g: torch.Tensor) -> dict[str, float]:
        m, dev = self.model, self.device
        if self.q_real is None:
            self.compute_q_real()
        b = {k: v.to(dev) for k, v in self._batch(g).items()}
        g_step = (self.step + 1) % int(self.tc.n_critic) == 0
        r0 = m.training_r0(b["r_gt"], generator=self.gen)
        # rows with a test-time (uniform) r0: only the self-supervised geometric losses see them
        uni = self._uniform_rows(len(g))
        if bool(uni.any()):
            r0 = torch.where(uni[:, None], sample_r0_test(len(g), generator=self.gen, dtype=r0.dtype), r0)
        t_init = initial_translation(self.hand, b["t_center"], r0, self._standoff(b, r0))
        b["t_init"] = t_init
        gt = ~uni  # rows whose r0 comes from the ground truth: the critic's and L_disc's
        cond = m.critic.context_fc is not None
        with torch.set_grad_enabled(g_step):
            feature = m.encode(b["img"])
            logits = m.classifier(feature)
            out = m.generate(feature, b["cls"], b["t_init"], r0)
            pose = grasp_to_object(b["T_wc"], out.t, out.r)
            field = MultiObjectField(self.data.grids, b["obj"])
            ref = refine_fingers(self.hand, field, pose, out.q, self.refine_cfg)
            fake = m.critic.grasp_features(ref.q, out.t, out.r, b["t_init"])
        real = m.critic.grasp_features(self.q_real[g].to(dev), b["t_gt"], b["r_gt"], b["t_init"])
        ctx = feature.detach() if cond else None
        cl = critic_losses(
            self.weights,
            m.critic,
            real[gt],
            fake.detach()[gt],
            generator=self.gen,
            context=None if ctx is None else ctx[gt],
        )
        self.opt_d.zero_grad(set_to_none=True)
        cl["total"].backward()
        self.opt_d.step()
        logs = {"critic/" + k: float(v.detach()) for k, v in cl.items()}
        if g_step:
            d_fake = m.critic(fake[gt], feature[gt].detach()) if cond else m.critic(fake[gt])
            nearest = self._nearest_loss(b, r0, pose, uni) if self.weights.w_nearest != 0.0 else None
            gl = generator_losses(
                self.weights,
                hand=self.hand,
                field=field,
                pose=pose,
                q=ref.q,
                center=b["center"],
                v_cont=self.v_cont,
                d_fake=d_fake,
                logits=logits,
                labels=b["labels"],
                classes=b["cls"],
                group_masks=self.group_masks(),
                finger_allowance=float(self.refine_cfg["t_d"]),
                nearest=nearest,
            )
            self.opt_g.zero_grad(set_to_none=True)
            gl["total"].backward()
            self.opt_g.step()
            logs.update({"gen/" + k: float(v.detach()) for k, v in gl.items()})
        self.step += 1
        return logs

    def _nearest_loss(
        self, b: dict[str, torch.Tensor], r0: torch.Tensor, pose: torch.Tensor, uni: torch.Tensor
    ) -> torch.Tensor:
        """L_nearest of a batch: its uniform-r0 rows' generated poses (object frame) against the
        label grasp of the row's object and class nearest in rotation to r0 (`nearest_label`)."""
        d = self.data
        R0 = b["T_wc"][uni, :3, :3] @ axis_angle_to_matrix(r0[uni].detach())
        k = nearest_label(
            R0.cpu(),
            b["obj"][uni].cpu(),
            b["cls"][uni].cpu(),
            d.grasp_pose[:, :3, :3],
            d.grasp_object,
            d.grasp_class,
        )
        ok = k >= 0
        rows = pose[uni][ok.to(pose.device)]
        return nearest_label_loss(
            rows, d.grasp_pose[k[ok]].to(pose), t_scale=float(self.model.critic.t_scale)
        )

    def _uniform_rows(self, B: int) -> torch.Tensor:
        """(B,) bool: the rows that get a uniform r0 (`train.uniform_r0_fraction`, rounded down; at
        least one row is kept on the ground truth for the critic). No draw when the fraction is 0."""
        n = min(int(float(self.tc.get("uniform_r0_fraction") or 0.0) * B), B - 1)
        uni = torch.zeros(B, dtype=torch.bool)
        if n > 0:
            uni[torch.randperm(B, generator=self.gen)[:n]] = True
        return uni.to(self.device)

    def _standoff(self, b: dict[str, torch.Tensor], r0: torch.Tensor) -> torch.Tensor | None:
        """The t_init standoff (B,) m of a batch (`train.t_init`, `initial_standoff`)."""
        contact = (
            lambda: first_contact_standoff(  # noqa: E731
                self.hand,
                self.data.grids,
                b["obj"].cpu(),
                b["center"].cpu(),
                b["T_wc"][:, :3, :3].cpu() @ axis_angle_to_matrix(r0.detach().cpu()),
                self.model.class_prior(b["cls"])[:, 0].detach().cpu(),
                b["radius"].cpu(),
                float(settings(GraspConfig, self.cfg.get("grasp")).contact_tolerance),
            )
        )
        return initial_standoff(self.tc.get("t_init"), b["radius"], contact)

    def run_epoch(self) -> dict[str, float]:
        G = len(self.data.grasp_pose)
        bs = int(self.tc.batch_size)
        perm = torch.randperm(G, generator=self.gen)
        n_steps = math.ceil(G / bs)
        if self.tc.get("max_steps_per_epoch"):
            n_steps = min(n_steps, int(self.tc.max_steps_per_epoch))
        sums: dict[str, list[float]] = {}
        for i in range(n_steps):
            idx = perm[i * bs : (i + 1) * bs]
            if len(idx) == 0:
                break
            for k, v in self.train_step(idx).items():
                sums.setdefault(k, []).append(v)
        self.sched_g.step()
        self.sched_d.step()
        self.epoch += 1
        out = {k: float(np.mean(v)) for k, v in sums.items()}
        out["lr"] = float(self.opt_g.param_groups[0]["lr"])
        return out

    # -- validation ---------------------------------------------------------------------------
    @torch.no_grad()
    def validate(self) -> dict[str, float]:
        """Held-out views of the training objects: classification accuracy/F1 on every val view;
        on `val.n_views` of them `val.grasps_per_view` sampled grasps each (uniform r0), refined:
        contact distance (L_cont's, mm) and, closed by the real primitive (`evaluate_grasps`),
        interpenetration (cm^3), contacts and the mean top-k epsilon per view."""
        vc, d, m = self.cfg.val, self.data, self.model
        val_idx = d.view_val.nonzero().squeeze(-1)
        if len(val_idx) == 0:
            return {}
        m.eval()
        try:
            feats = m.encode(self.images()[val_idx].to(self.device))
            logits = m.classifier(feats).cpu()
        finally:
            m.train()
        met = multilabel_metrics(logits, d.feasible[d.view_object[val_idx]])
        out = {"val/accuracy": met["accuracy"], "val/f1": met["f1"], "val/exact_match": met["exact_match"]}
        n_views = min(int(vc.n_views), len(val_idx))
        if n_views <= 0 or int(vc.grasps_per_view) <= 0:
            return out
        # views spread over the objects: round-robin over objects, deterministic
        by_obj = [val_idx[d.view_object[val_idx] == o] for o in range(len(d.object_names))]
        chosen = [
            by_obj[o][j]
            for j in range(max(len(x) for x in by_obj))
            for o in range(len(by_obj))
            if j < len(by_obj[o])
        ][:n_views]
        k = int(vc.top_k)
        limits = settings(RankingLimits, self.cfg.get("ranking"))
        eps_top, eps_all, inter, ncon, cdist, fc = [], [], [], [], [], []
        eps_exe, inter_exe, depth_exe, depth_top, exe_rate = [], [], [], [], []
        for j, v in enumerate(chosen):
            v = int(v)
            o = int(d.view_object[v])
            obj = d.objects[o]
            views = {
                "rgb": d.rgb[v],
                "depth": d.depth[v],
                "mask": d.mask[v],
                "T_world_camera": d.T_world_camera[v],
            }
            res = sample_core(
                m,
                self.hand,
                obj,
                views,
                int(vc.grasps_per_view),
                seed=int(self.cfg.seed) + 1000 * j + v,
                grasp_cfg=self.cfg.grasp,
                refine_cfg=self.refine_cfg,
                t_init_mode=self.tc.get("t_init"),
            )
            rec = res["record"]
            pts, _ = self.hand.surface_points(res["pose"], res["q_refined"])
            dist = obj.sdf.query(pts)[0]
            cdist.append(float(contact_loss(dist, self.v_cont)) * 1000)
            rank = record_ranks(rec, torch.zeros(len(rec), dtype=torch.long))
            eps_top.append(float(rec.epsilon[rank < k].mean()))
            depth_top.append(float(rec.penetration_depth_mm[rank < k].mean()))
            # the execution ranking (results.record_ranks): only grasps within the depth limit count;
            # a view with fewer than k admissible grasps counts the missing ones as epsilon 0
            ex = record_ranks(rec, torch.zeros(len(rec), dtype=torch.long), "execution", limits)
            top = (ex >= 0) & (ex < k)
            eps_exe.append(float(rec.epsilon[top].sum()) / k)
            inter_exe.append(float(rec.interpenetration_cm3[top].mean()) if bool(top.any()) else 0.0)
            depth_exe.append(float(rec.penetration_depth_mm[top].mean()) if bool(top.any()) else 0.0)
            exe_rate.append(
                float(np.mean(admissible(rec.penetration_depth_mm, rec.required_force_n, limits)))
            )
            eps_all.append(float(rec.epsilon.mean()))
            fc.append(float((rec.epsilon > 0).float().mean()))
            inter.append(float(rec.interpenetration_cm3.mean()))
            ncon.append(float(rec.n_contacts.float().mean()))
        out.update(
            {
                f"val/epsilon_top{k}": float(np.mean(eps_top)),
                "val/epsilon_mean": float(np.mean(eps_all)),
                "val/force_closure": float(np.mean(fc)),
                "val/interpenetration_cm3": float(np.mean(inter)),
                "val/n_contacts": float(np.mean(ncon)),
                "val/contact_distance_mm": float(np.mean(cdist)),
                f"val/penetration_depth_mm_top{k}": float(np.mean(depth_top)),
                f"val/epsilon_top{k}_execution": float(np.mean(eps_exe)),
                f"val/interpenetration_cm3_top{k}_execution": float(np.mean(inter_exe)),
                f"val/penetration_depth_mm_top{k}_execution": float(np.mean(depth_exe)),
                "val/admissible_rate": float(np.mean(exe_rate)),
            }
        )
        return out

    def select_metric(self) -> str | None:
        """The validation metric `val.select` picks checkpoints by (None: `last`, no selection)."""
        mode = str(self.cfg.val.get("select", "last"))
        if mode == "last":
            return None
        if mode != "execution":
            raise ValueError(f"val.select must be 'last' or 'execution', got {mode!r}")
        return f"val/epsilon_top{int(self.cfg.val.top_k)}_execution"

    def _maybe_select(self, metrics: dict[str, float], ck_dir: Path) -> None:
        """Save checkpoints/best.pt when the selection metric improved (ties keep the earlier one)."""
        key = self.select_metric()
        if key is None or key not in metrics:
            return
        if self.best is None or metrics[key] > self.best["value"]:
            self.best = {"epoch": int(metrics.get("epoch", self.epoch)), "value": float(metrics[key])}
            self.save(ck_dir / "best.pt")

    # -- the loop -----------------------------------------------------------------------------
    def fit(self, tracker=None) -> dict[str, float]:
        if self.v_cont is None:
            self.compute_v_cont()
        ck_dir = self.out_dir / "checkpoints"
        E = int(self.tc.epochs)
        budget = self.tc.get("epochs_per_run")
        stop = E if not budget else min(E, self.epoch + int(budget))
        every = int(self.tc.checkpoint_every)
        val_every = int(self.cfg.val.every)
        last: dict[str, float] = {}
        bar = tqdm(
            total=E,
            initial=self.epoch,
            desc="train",
            unit="epoch",
            disable=not self.cfg.get("progress", True),
            dynamic_ncols=True,
        )
        t_start = time.perf_counter()
        if val_every > 0 and self.epoch == 0 and self.cfg.val.get("at_start", True) and not self.history:
            # the untrained model's numbers, the baseline every later validation is read against
            t1 = time.perf_counter()
            m0 = {**self.validate(), "epoch": 0}
            m0["val_s"] = time.perf_counter() - t1
            self.history.append(m0)
            self._maybe_select(m0, ck_dir)
            if tracker is not None:
                tracker.log_metrics({k.replace("/", "_"): v for k, v in m0.items()}, step=0)
        try:
            while self.epoch < stop:
                t_epoch = time.perf_counter()
                metrics = self.run_epoch()
                metrics["epoch_s"] = time.perf_counter() - t_epoch
                final = self.epoch == E
                if val_every > 0 and (self.epoch % val_every == 0 or final):
                    t1 = time.perf_counter()
                    metrics.update(self.validate())
                    metrics["val_s"] = time.perf_counter() - t1
                metrics["epoch"] = self.epoch
                self.history.append(metrics)
                self._maybe_select(metrics, ck_dir)
                last = metrics
                if tracker is not None:
                    tracker.log_metrics({k.replace("/", "_"): v for k, v in metrics.items()}, step=self.epoch)
                if self.epoch % every == 0 or self.epoch == stop:
                    self.save(ck_dir / "last.pt")
                bar.update(1)
                bar.set_postfix(
                    {
                        k.split("/")[-1]: f"{v:.3g}"
                        for k, v in metrics.items()
                        if k
                        in (
                            "gen/total",
                            "critic/wasserstein",
                            "val/f1",
                            f"val/epsilon_top{self.cfg.val.top_k}",
                        )
                    }
                )
        finally:
            bar.close()
        last = dict(last)
        last["train_s"] = time.perf_counter() - t_start
        return last


def _as_tuples(x: Any) -> Any:
    """random.setstate wants the nested tuples getstate gave (a checkpoint may hold lists)."""
    return tuple(_as_tuples(v) for v in x) if isinstance(x, (list, tuple)) else x


# ----------------------------------------------------------------------------------------------
# Command
# ----------------------------------------------------------------------------------------------


def _resume_path(cfg: DictConfig, out_dir: Path) -> Path | None:
    r = cfg.get("resume")
    if r is None or r is False or str(r).lower() in ("false", "none", "null", ""):
        return None
    if r is True or str(r).lower() == "true":
        p = out_dir / "checkpoints" / "last.pt"
    else:
        p = _resolve_path(str(r))
        if p.is_dir():
            p = p / "checkpoints" / "last.pt"
    if not p.is_file():
        raise FileNotFoundError(
            f"resume={r}: no checkpoint at {p} (resume=true reads <output dir>/checkpoints/"
            "last.pt: fix hydra.run.dir / output_dir, or pass resume=<path to last.pt>)"
        )
    return p


def train(cfg: DictConfig, out_dir: Path) -> dict[str, Any]:
    """Train (or resume) in `out_dir`; returns the last epoch's metrics (also in run.json)."""
    check_config(cfg, "train")
    torch.set_num_threads(int(cfg.train.get("threads") or torch.get_num_threads()))
    remove_stale_temporaries(Path(out_dir) / "checkpoints")  # a save a SIGKILL interrupted
    remove_stale_temporaries(Path(out_dir))
    trainer = Trainer(cfg, out_dir)
    rp = _resume_path(cfg, out_dir)
    if rp is not None:
        trainer.load(rp)
        log.info("resumed %s at epoch %d (step %d)", rp, trainer.epoch, trainer.step)
    with Tracker(cfg.tracking, cfg, run_name=run_name_from_overrides(), tags={"command": "train"}) as tr:
        metrics = trainer.fit(tr)
        last = out_dir / "checkpoints" / "last.pt"
        if not last.exists():
            trainer.save(last)
        tr.log_artifact(last, "checkpoints")
        if sha256_sidecar(last).is_file():
            tr.log_artifact(sha256_sidecar(last), "checkpoints")  # travels with it, checked on load
        metrics.update(
            {
                "epoch": trainer.epoch,
                "step": trainer.step,
                "checkpoint": str(last),
                "data_root": str(trainer.root),
                "v_cont": int(trainer.v_cont.sum()),
            }
        )
        if trainer.best is not None:
            metrics.update({"best_epoch": trainer.best["epoch"], "best_value": trainer.best["value"]})
        rec = write_run_record(cfg, out_dir, metrics)
        tr.log_artifact(rec)
    return metrics


def run_train(cfg: DictConfig) -> dict[str, Any]:
    """`python -m fingan.train`: `train` wrapped in `fingan.jobs.run_job` (skip-if-done, failure isolation)."""
    out = output_dir(cfg)
    return run_job(cfg, out, lambda: train(cfg, out), name="train", outputs=TRAIN_OUTPUTS)
