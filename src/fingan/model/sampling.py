"""Test-time sampling with a (trained) Multi-FinGAN: image -> N grasps, refined, closed, scored.

Frames (the same as training, `fingan.model.training`): the network works in the camera frame of
the view (OpenCV axes), because the image only determines the grasp relative to the camera.
With world = object frame (docs/conventions.md), T_camera_object = inv(T_world_camera); the
generator gets t_init = the object centre in the camera frame and a uniform random r0, and its
camera-frame grasp (t, r) maps back to the object frame as T_object_palm = T_world_camera @
T_camera_palm, where the refinement layer, the close-hand primitive and the scores work.

`sample_grasps(model, hand, obj, views, n, seed)` is what `python -m fingan.sample` (`fingan.sample`)
and the evaluation stage (`method=multifingan`) call.
"""

from __future__ import annotations

import time
from typing import Any, Callable, Mapping

import numpy as np
import torch
from torch import Tensor

from ..geometry import axis_angle_to_matrix, invert_pose, matrix_to_axis_angle, pose_matrix, transform_points
from ..grasp import GraspRecord, evaluate_grasps
from ..grasp.approach import approach_standoff, place_palm
from ..schemas import GraspConfig, TrainConfig, settings
from .generator import sample_r0_test
from .refinement import refine_fingers, refine_settings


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
    """Object centres (B, 3) object frame -> (B, 3) camera frame (the generator's t_init)."""
    return transform_points(invert_pose(T_world_camera), center[:, None])[:, 0]


def initial_translation(hand, t_center: Tensor, r0: Tensor, standoff: Tensor | float | None) -> Tensor:
    """The generator's t_init (B, 3): the object centre (`standoff=None`, the paper), or the hand
    position that puts the palm centre `standoff` m (B,) from the centre on the approach ray of r0,
    palm facing it: t_init = c - R(r0) (palm_center_local + standoff * approach_local).

    Why: with the palm frame's origin at the object centre the palm faces away from it (L_orient
    at its maximum 2, a stationary point) and the hand sits inside the object; backing off along
    the approach direction starts the residuals from a facing, touching-free grasp.
    """
    if standoff is None:
        return t_center
    R = axis_angle_to_matrix(r0)
    s = torch.as_tensor(standoff, dtype=t_center.dtype, device=t_center.device).expand(t_center.shape[0])
    local = hand.palm_center_local.to(t_center) + s[:, None] * hand.approach_local.to(t_center)
    return t_center - (R @ local[..., None]).squeeze(-1)


T_INIT_MODES = ("center", "approach", "first_contact")  # or a standoff in metres


def initial_standoff(
    mode: Any, max_radius: Tensor, contact: Callable[[], Tensor] | None = None
) -> Tensor | None:
    """`train.t_init` setting (how t_init is built) -> the per-grasp standoff (B,) m or None: "center"
    (the paper's), "approach" (palm centre at the object's max radius), "first_contact" (the
    standoff at which the open hand first touches the object along r0's approach, backed off by
    the contact tolerance: `contact()` computes it, `first_contact_standoff`), or metres."""
    if mode is None or str(mode) == "center":
        return None
    if str(mode) == "approach":
        return max_radius
    if str(mode) == "first_contact":
        if contact is None:
            raise ValueError("t_init=first_contact needs the object's SDF to find the first contact")
        return contact().to(max_radius)
    try:
        return torch.full_like(max_radius, float(mode))
    except ValueError:
        raise ValueError(f"t_init={mode!r}: use one of {T_INIT_MODES} or a standoff in metres") from None


@torch.no_grad()
def first_contact_standoff(
    hand,
    grids,
    obj_index: Tensor,
    center: Tensor,
    R: Tensor,
    spread: Tensor,
    max_radius: Tensor,
    backoff: float,
) -> Tensor:
    """(B,) m: the palm-centre distance from each grasp's object centre at which the open hand
    (fingers at their lower limits, `spread` (B,) rad) with rotation R (B, 3, 3) (object frame)
    first touches the object approaching its centre, `backoff` m back
    (`fingan.grasp.approach.approach_standoff`, the heuristic baseline's search); a grasp
    whose approach misses the object gets max_radius (B,) ("approach"). grids: one SDF per object,
    obj_index (B,) long; center (B, 3) m. One search per distinct object in the batch."""
    q = hand.joint_lower.to(hand.dtype).repeat(R.shape[0], 1)
    q[:, 0] = spread.to(hand.dtype)
    q = hand.clamp_joints(q)
    out = max_radius.to(hand.dtype).clone()
    for o in torch.unique(obj_index).tolist():
        rows = (obj_index == o).nonzero().squeeze(-1)
        dist, contact = approach_standoff(
            hand,
            grids[o],
            center[rows[0]].to(hand.dtype),
            R[rows].to(hand.dtype),
            q[rows],
            float(max_radius[rows[0]]),
            backoff=backoff,
        )
        out[rows] = torch.where(contact.hit, dist, out[rows])
    return out


def _views_tensors(views: Mapping[str, Any]) -> dict[str, Any]:
    """rgb (V, H, W, 3), depth (V, H, W), mask (V, H, W), T_world_camera (V, 4, 4); one view may drop V."""
    need = ("rgb", "T_world_camera")
    missing = [k for k in need if k not in views or views[k] is None]
    if missing:
        raise ValueError(
            f"sample_grasps: views need {list(need)} (+ depth, mask for RGB-D encoders); missing {missing}"
        )
    T = torch.as_tensor(np.asarray(views["T_world_camera"]), dtype=torch.float32)
    rgb = np.asarray(views["rgb"])
    single = rgb.ndim == 3
    out = {"rgb": rgb[None] if single else rgb, "T_world_camera": T[None] if T.dim() == 2 else T}
    for k in ("depth", "mask"):
        v = views.get(k)
        out[k] = None if v is None else (np.asarray(v)[None] if single else np.asarray(v))
    return out


def refine_and_score(
    hand,
    obj,
    pose: Tensor,
    q: Tensor,
    *,
    grasp_cfg: Mapping | None = None,
    refine_cfg: Mapping | None = None,
    score: bool = True,
    timings: dict[str, float] | None = None,
):
    """The test-time tail every sampler shares (Multi-FinGAN, the heuristic and untrained baselines):
    the palm placed by `refine.palm` (`place_palm`: with retreat, palms inside the object backed out
    to first contact; with contact, every open hand moved to first contact; `grasp.contact_tolerance`
    short of it); the refinement layer
    (`refine_fingers`, `refine_cfg`); then closing and scoring (`evaluate_grasps`, `grasp_cfg`) of
    B grasps on one object.

    pose (B, 4, 4) T_object_palm; q (B, 7) rad coarse joints. Returns (pose (B, 4, 4) the palm
    poses refined and scored, Refined, GraspRecord or None when `score=False`); `timings` (if
    given) gets palm_s (with palm=retreat or contact), refine_s, score_s and the score's own split
    (`score.<stage>`), seconds."""
    tm = timings if timings is not None else {}
    pose = pose.to(hand.dtype)
    rs = refine_settings(refine_cfg)
    if rs["palm"] != "keep":
        t = time.perf_counter()
        backoff = float(settings(GraspConfig, grasp_cfg).contact_tolerance)
        pose, _ = place_palm(
            hand, obj.sdf, pose, q, rs["palm"], backoff=backoff, max_travel=float(rs["approach_travel"])
        )
        tm["palm_s"] = time.perf_counter() - t
    t = time.perf_counter()
    ref = refine_fingers(hand, obj.sdf, pose, q.to(hand.dtype), refine_cfg)
    tm["refine_s"] = time.perf_counter() - t
    record = None
    if score:
        t = time.perf_counter()
        record = evaluate_grasps(hand, obj, pose.cpu(), ref.q.cpu(), grasp_cfg)
        tm["score_s"] = time.perf_counter() - t
        for k, val in record.timings.items():
            tm[f"score.{k}"] = val
    return pose, ref, record


@torch.no_grad()
def sample_core(
    model,
    hand,
    obj,
    views: Mapping[str, Any],
    n: int = 110,
    seed: int = 0,
    *,
    grasp_cfg: Mapping | None = None,
    refine_cfg: Mapping | None = None,
    class_choice: str | None = None,
    score: bool = True,
    t_init_mode: Any = TrainConfig.t_init,
    r0: Tensor | None = None,
) -> dict[str, Any]:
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
        if r0 is None:
            r0 = sample_r0_test(V * n, generator=gen, dtype=feature.dtype).to(dev)
        elif tuple(r0.shape) != (V * n, 3):
            raise ValueError(f"sample_grasps: r0 must be ({V * n}, 3), got {tuple(r0.shape)}")
        else:
            r0 = r0.to(dev, feature.dtype)
        radius = torch.full((V * n,), float(obj.max_radius), device=dev)
        contact = (
            lambda: first_contact_standoff(  # noqa: E731
                hand,
                [obj.sdf],
                torch.zeros(V * n, dtype=torch.long),
                center.cpu(),
                T_wc[:, :3, :3].cpu() @ axis_angle_to_matrix(r0.cpu()),
                model.class_prior(classes)[:, 0].cpu(),
                radius.cpu(),
                float(settings(GraspConfig, grasp_cfg).contact_tolerance),
            )
        )
        standoff = initial_standoff(t_init_mode, radius, contact)
        t_init = initial_translation(hand, center_in_camera(T_wc, center), r0, standoff)
        out = model.generate(feature.repeat_interleave(n, 0), classes, t_init, r0)
        pose = grasp_to_object(T_wc, out.t, out.r)
        tm["generate_s"] = time.perf_counter() - t
        pose, ref, record = refine_and_score(
            hand, obj, pose, out.q, grasp_cfg=grasp_cfg, refine_cfg=refine_cfg, score=score, timings=tm
        )
        tm["total_s"] = time.perf_counter() - t_start
    finally:
        model.train(was_training)
    return {
        "record": record,
        "classes": classes.cpu(),
        "logits": logits.cpu(),
        "pose": pose.cpu(),
        "q_coarse": out.q.cpu(),
        "q_refined": ref.q.cpu(),
        "view": torch.arange(V).repeat_interleave(n),
        "timings": tm,
    }


def sample_grasps(
    model,
    hand,
    obj,
    views: Mapping[str, Any],
    n: int = 110,
    seed: int = 0,
    *,
    grasp_cfg: Mapping | None = None,
    refine_cfg: Mapping | None = None,
    class_choice: str | None = None,
    t_init_mode: Any = TrainConfig.t_init,
    r0: Tensor | None = None,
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
    (with the score's own split) and total). t_init_mode: how the generator's t_init was built in
    training (the checkpoint's `train.t_init`: "approach", "center" or a standoff in metres).
    r0: (V*n, 3) the generator's initial rotations (camera frame, axis-angle); None = uniform on SO(3).
    """
    out = sample_core(
        model,
        hand,
        obj,
        views,
        n,
        seed,
        grasp_cfg=grasp_cfg,
        refine_cfg=refine_cfg,
        class_choice=class_choice,
        t_init_mode=t_init_mode,
        r0=r0,
    )
    return out["record"], out["classes"], out["timings"]
