"""Multi-FinGAN's losses (DexGraspNet style: each term in a dict beside the weighted total).

Generator side (`generator_losses`):  total = w_class L_class + w_disc L_disc + w_cont L_cont
+ w_int L_int + w_orient L_orient; critic side (`critic_losses`): total = L_critic + w_gp L_gp.

- L_class: BCE of the grasp-type logits against the object's feasible classes (multi-hot).
- L_disc: -E[D(fake)] on the refined generated grasps (WGAN generator loss).
- L_gp: WGAN-GP gradient penalty, critic step only.
- L_cont (`cont_form: mean`, the paper): mean |SDF| (m) of the hand's contact-prone surface samples
  V_cont (`contact_prone_mask`: the samples within `contact_threshold` (5 mm) of the object in at
  least `contact_fraction` (8 %) of the training grasps) to the object. No single grasp brings it
  to zero (palm and all fingertips at once), and pressing the palm in lowers it.
  `cont_form: softmin` (`group_contact_loss`): per grasp class and per group (the palm, each
  finger), the V_cont samples of that class's training grasps in that group; for each group a
  soft-min over its samples of the distance outside the contact band [-cont_band_in, allowance]
  (allowance: `cont_tolerance` for the palm, the refinement's `t_d` for the fingers, whose refined
  clearance is (offset, t_d] and which the closing primitive then brings onto the surface), the
  mean over the class's groups. Zero for a grasp whose every expected group touches, and deeper
  than the band costs like a gap.
- L_int: for the hand's surface samples inside the object (SDF < 0), the area-weighted mean depth
  (m): sum_i a_i relu(-SDF_i) / sum_i a_i, a_i = `hand.surface_area` (m^2), per grasp, then the
  batch mean (`int_form: area`, the paper). Its gradient is the penetrating area, the same at any
  depth. `int_form: barrier`: the squared hinge sum_i a_i relu(-SDF_i)^2 / (sum_i a_i d0), d0 =
  `int_barrier_depth` (equal to the area term at depth d0, its gradient grows with the depth);
  `both`: their sum.
- L_orient: 1 - a.o, a the approach direction (palm normal), o the unit vector from the palm
  centre to the object centre (`center`), batch mean.
- L_nearest (`w_nearest`, 0 = off, not in the paper): on the rows trained with a test-time
  (uniform) r0 (`train.uniform_r0_fraction`), the distance of the generated pose to the label
  grasp of the same object and class whose rotation is nearest to r0 (`nearest_label`,
  `nearest_label_loss`). With the paper's r0 (ground truth + noise) the generator only learns to
  correct a nearly right rotation, so at test time (uniform r0) its approaches stay uniform; this
  term teaches it to carry any r0 to the nearest good grasp.
All geometry is in the object frame: pose (B, 4, 4) T_object_palm and q (B, 7) = q* from the
refinement layer; the field answers `query(points, batch_index)` (fingan.grasp.MultiObjectField).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import torch
import torch.nn.functional as F
from torch import Tensor

from ..schemas import LossConfig
from .classifier import classification_loss
from .wgan import critic_loss, generator_adversarial_loss, gradient_penalty

WEIGHT_KEYS = ("w_class", "w_disc", "w_gp", "w_cont", "w_int", "w_orient", "w_nearest")
INT_FORMS = ("area", "barrier", "both")
CONT_FORMS = ("mean", "softmin")


@dataclass(frozen=True)
class LossWeights:
    """The paper's weights by default (1, 1, 10, 100, 100, 1): `conf/loss/*.yaml`, whose schema
    (`fingan.schemas.LossConfig`) holds the defaults."""

    w_class: float = LossConfig.w_class
    w_disc: float = LossConfig.w_disc
    w_gp: float = LossConfig.w_gp
    w_cont: float = LossConfig.w_cont
    w_int: float = LossConfig.w_int
    w_orient: float = LossConfig.w_orient
    contact_threshold: float = LossConfig.contact_threshold
    contact_fraction: float = LossConfig.contact_fraction
    int_form: str = LossConfig.int_form
    int_barrier_depth: float = LossConfig.int_barrier_depth
    cont_form: str = LossConfig.cont_form
    cont_tau: float = LossConfig.cont_tau
    cont_band_in: float = LossConfig.cont_band_in
    cont_tolerance: float = LossConfig.cont_tolerance
    w_nearest: float = LossConfig.w_nearest

    def __post_init__(self) -> None:
        if self.int_form not in INT_FORMS:
            raise ValueError(f"loss.int_form must be one of {INT_FORMS}, got {self.int_form!r}")
        if self.cont_form not in CONT_FORMS:
            raise ValueError(f"loss.cont_form must be one of {CONT_FORMS}, got {self.cont_form!r}")
        if not (self.int_barrier_depth > 0 and self.cont_tau > 0):
            raise ValueError(
                f"loss.int_barrier_depth and loss.cont_tau must be > 0 m, got "
                f"{self.int_barrier_depth} and {self.cont_tau}"
            )

    @classmethod
    def from_cfg(cls, cfg: Mapping | None) -> "LossWeights":
        if cfg is None:
            return cls()
        d = dict(cfg)
        known = set(cls.__dataclass_fields__)
        return cls(
            **{k: str(v) if k in ("int_form", "cont_form") else float(v) for k, v in d.items() if k in known}
        )


def _batch_index(points: Tensor) -> Tensor:
    """(B, N, 3) -> (B, N) long: the grasp each point belongs to."""
    B, N = points.shape[:2]
    return torch.arange(B, device=points.device)[:, None].expand(B, N)


def hand_surface_distance(hand, field, pose: Tensor, q: Tensor) -> Tensor:
    """Signed distance (B, N) m of the hand's surface samples to each grasp's object (differentiable)."""
    pts, _ = hand.surface_points(pose, q)
    return field.query(pts, _batch_index(pts))[0]


def contact_loss(dist: Tensor, v_cont: Tensor) -> Tensor:
    """L_cont: dist (B, N) signed distances of the hand surface samples, v_cont (N,) bool -> scalar m."""
    if not bool(v_cont.any()):
        return dist.new_zeros(())
    return dist[:, v_cont.to(dist.device)].abs().mean()


def interpenetration_loss(
    dist: Tensor,
    area: Tensor,
    norm_area: Tensor | float | None = None,
    *,
    form: str = "area",
    barrier_depth: float = LossConfig.int_barrier_depth,
) -> Tensor:
    """L_int: dist (B, N) signed distances, area (N,) m^2 per sample -> scalar m, averaged over the batch.

    form "area" (the paper): the area-weighted depth of the samples inside, sum_i a_i relu(-d_i) /
    norm_area (its gradient in d_i is -a_i / norm_area at every depth); "barrier":
    `penetration_barrier` (a squared hinge on each grasp's soft-max depth, its gradient grows with
    the depth); "both": their sum. norm_area (m^2): None = the whole hand surface."""
    if form not in INT_FORMS:
        raise ValueError(f"interpenetration_loss: form must be one of {INT_FORMS}, got {form!r}")
    a = area.to(dist)
    norm = a.sum() if norm_area is None else torch.as_tensor(norm_area, dtype=dist.dtype, device=dist.device)
    depth = F.relu(-dist)
    out = dist.new_zeros(())
    if form in ("area", "both"):
        out = out + (depth * a).sum(-1).div(norm).mean()
    if form in ("barrier", "both"):
        out = out + penetration_barrier(dist, barrier_depth)
    return out


def penetration_barrier(dist: Tensor, barrier_depth: float, tau: float = 5e-4) -> Tensor:
    """The squared hinge on each grasp's penetration depth: dist (B, N) m -> scalar m, the batch mean
    of D_b^2 / barrier_depth, D_b = sum_i w_i relu(-d_i), w = softmax(relu(-d) / tau) over the
    grasp's samples (a soft maximum of the depth, -> the deepest sample as tau -> 0: what
    `penetration_depth_mm` and the execution ranking limit). Its gradient, 2 D_b / barrier_depth,
    grows with the depth (equal to the area term's unit push at D_b = barrier_depth / 2)."""
    depth = F.relu(-dist)
    w = torch.softmax(depth / float(tau), dim=-1)
    D = (w * depth).sum(-1)
    return D.square().div(float(barrier_depth)).mean()


def contact_groups(hand) -> Tensor:
    """(G, N) bool over the hand's surface samples: row 0 the palm (every link outside the fingers),
    then one row per finger (`hand.fingers[f].surface_mask`: knuckle, proximal and distal links)."""
    fingers = torch.stack([f.surface_mask for f in hand.fingers])
    return torch.cat([~fingers.any(0, keepdim=True), fingers])


def group_contact_masks(v_cont_class: Tensor, groups: Tensor) -> Tensor:
    """(C, N) per-class V_cont and (G, N) groups -> (C, G, N) bool: class c's contact-prone samples
    in group g (a group with no such sample is not expected to touch in class c)."""
    return v_cont_class[:, None, :] & groups[None].to(v_cont_class.device)


def group_contact_loss(
    dist: Tensor,
    classes: Tensor,
    masks: Tensor,
    allowance: Tensor,
    *,
    band_in: float = LossConfig.cont_band_in,
    tau: float = LossConfig.cont_tau,
) -> Tensor:
    """L_cont per finger and class: dist (B, N) m, classes (B,) long, masks (C, G, N) bool
    (`group_contact_masks`), allowance (G,) m the upper end of each group's contact band -> scalar m.

    For grasp b and each group g expected in its class: x_i = relu(d_i - allowance_g) +
    relu(-d_i - band_in), the distance outside the band [-band_in, allowance_g]; the group's term is
    the soft-min sum_i w_i x_i, w = softmax(-x / tau) over the group's samples (between the min and
    the mean; -> min as tau -> 0); the grasp's loss is the mean over its expected groups, the batch
    mean over grasps that expect any group (a class with none contributes 0)."""
    m = masks.to(dist.device)[classes]  # (B, G, N)
    allow = allowance.to(dist)
    x = F.relu(dist[:, None, :] - allow[None, :, None]) + F.relu(-dist[:, None, :] - float(band_in))
    logits = (-x / float(tau)).masked_fill(~m, float("-inf"))
    has = m.any(-1)  # (B, G)
    w = torch.softmax(logits.masked_fill(~has[..., None], 0.0), dim=-1)
    per_group = (w * x.masked_fill(~m, 0.0)).sum(-1)  # (B, G)
    n = has.sum(-1)
    per_grasp = (per_group * has).sum(-1) / n.clamp_min(1)
    valid = n > 0
    if not bool(valid.any()):
        return dist.new_zeros(())
    return per_grasp[valid].mean()


def orientation_loss(hand, pose: Tensor, center: Tensor) -> Tensor:
    """L_orient: pose (B, 4, 4) T_object_palm, center (B, 3) object centre, object frame -> scalar.

    1 - a.o with a the approach direction and o = unit(center - palm centre); 0 when the palm faces
    the centre, 2 when it faces away."""
    a = hand.approach_direction(pose)
    o = F.normalize(center.to(a) - hand.palm_center(pose), dim=-1, eps=1e-9)
    return (1.0 - (a * o).sum(-1)).mean()


def nearest_label(
    R0: Tensor, obj: Tensor, cls: Tensor, label_R: Tensor, label_obj: Tensor, label_cls: Tensor
) -> Tensor:
    """(B,) long: per row, the label grasp of its object and class whose rotation is nearest to R0
    (the largest trace(R0^T R_k), i.e. the smallest geodesic angle); -1 where there is none.

    R0 (B, 3, 3) and label_R (G, 3, 3) in one frame (the object's); obj, cls (B,) long; label_obj,
    label_cls (G,) long."""
    score = torch.einsum("bij,gij->bg", R0.to(label_R), label_R)
    ok = (label_obj[None] == obj[:, None]) & (label_cls[None] == cls[:, None])
    best = score.masked_fill(~ok, float("-inf")).argmax(1)
    return torch.where(ok.any(1), best, torch.full_like(best, -1))


def nearest_label_loss(pose: Tensor, target: Tensor, t_scale: float = 0.1) -> Tensor:
    """Mean over rows of ||R - R*||_F^2 / 8 (0 at R*, 1 at the farthest rotation) + ||t - t*||^2 /
    t_scale^2 (t_scale m): pose, target (B, 4, 4) in one frame; 0 for B = 0."""
    if pose.shape[0] == 0:
        return pose.new_zeros(())
    rot = ((pose[:, :3, :3] - target[:, :3, :3].to(pose)) ** 2).sum((-2, -1)) / 8.0
    trans = ((pose[:, :3, 3] - target[:, :3, 3].to(pose)) ** 2).sum(-1) / float(t_scale) ** 2
    return (rot + trans).mean()


def _cont_area(hand, v_cont: Tensor):
    """The contact-prone area (m^2), the whole hand's when V_cont is empty."""
    a = hand.surface_area
    v = v_cont.to(a.device)
    return a[v].sum() if bool(v.any()) else a.sum()


def generator_losses(
    weights: LossWeights,
    *,
    hand,
    field,
    pose: Tensor,
    q: Tensor,
    center: Tensor,
    v_cont: Tensor,
    d_fake: Tensor | None = None,
    logits: Tensor | None = None,
    labels: Tensor | None = None,
    classes: Tensor | None = None,
    group_masks: Tensor | None = None,
    finger_allowance: float | None = None,
    nearest: Tensor | None = None,
) -> dict[str, Tensor]:
    """The generator-side terms and their weighted `total` (scalars).

    pose (B, 4, 4) T_object_palm and q (B, 7) the refined grasp in the object frame (gradient to
    t, r through `pose`, to q_r through the straight-through q); center (B, 3) object centres;
    v_cont (N,) bool contact-prone samples; d_fake (B,) critic scores of the same grasps (None:
    L_disc = 0); logits (B, C) / labels (B, C) multi-hot (None: L_class = 0). Terms with weight 0
    are still computed for logging, but detached from the total's graph. `cont_form: softmin`
    needs classes (B,) long (the grasps' classes), group_masks (C, G, N) (`group_contact_masks`)
    and finger_allowance (m, the refinement's t_d). nearest: L_nearest (`nearest_label_loss` on the
    batch's uniform-r0 rows; None = 0).
    """
    dist = hand_surface_distance(hand, field, pose, q)
    zero = dist.new_zeros(())
    if weights.cont_form == "softmin":
        if classes is None or group_masks is None or finger_allowance is None:
            raise ValueError("loss.cont_form=softmin needs classes, group_masks and finger_allowance")
        allow = torch.full((group_masks.shape[1],), float(finger_allowance))
        allow[0] = weights.cont_tolerance  # the palm
        cont = group_contact_loss(
            dist, classes, group_masks, allow, band_in=weights.cont_band_in, tau=weights.cont_tau
        )
    else:
        cont = contact_loss(dist, v_cont)
    terms = {
        "class": classification_loss(logits, labels) if logits is not None else zero,
        "disc": generator_adversarial_loss(d_fake) if d_fake is not None else zero,
        "cont": cont,
        # normalised by the contact-prone area: a millimetre of penetration of the hand costs what a
        # millimetre of gap of V_cont costs in L_cont (over the whole hand area it would be ~10x cheaper,
        # and the L1 contact term would settle with half of V_cont inside the object)
        "int": interpenetration_loss(
            dist,
            hand.surface_area,
            _cont_area(hand, v_cont),
            form=weights.int_form,
            barrier_depth=weights.int_barrier_depth,
        ),
        "orient": orientation_loss(hand, pose, center),
        "nearest": nearest if nearest is not None else zero,
    }
    total = zero
    for k, v in terms.items():
        w = getattr(weights, f"w_{k}")
        if w != 0.0:
            total = total + w * v
    out = {f"L_{k}": v for k, v in terms.items()}
    out["total"] = total
    return out


def critic_losses(
    weights: LossWeights,
    critic,
    real: Tensor,
    fake: Tensor,
    *,
    generator: torch.Generator | None = None,
    context: Tensor | None = None,
) -> dict[str, Tensor]:
    """Critic step: real/fake (B, D) critic inputs (`GraspCritic.grasp_features`, fake detached here).

    Returns `L_critic` = E[D(fake)] - E[D(real)], `L_gp` and `total` = L_critic + w_gp L_gp, plus
    `wasserstein` = -L_critic (the critic's estimate of the distance, detached)."""
    fake = fake.detach()
    d_real = critic(real) if context is None else critic(real, context)
    d_fake = critic(fake) if context is None else critic(fake, context)
    lc = critic_loss(d_real, d_fake)
    gp = (
        gradient_penalty(critic, real, fake, generator=generator, context=context)
        if weights.w_gp != 0.0
        else lc.new_zeros(())
    )
    return {"L_critic": lc, "L_gp": gp, "total": lc + weights.w_gp * gp, "wasserstein": (-lc).detach()}


@torch.no_grad()
def contact_prone_mask(
    hand,
    field,
    pose: Tensor,
    q: Tensor,
    *,
    threshold: float = 0.005,
    fraction: float = 0.08,
    chunk: int = 256,
) -> tuple[Tensor, Tensor]:
    """V_cont: the hand surface samples within `threshold` (m, |SDF|) of the object in at least
    `fraction` of the given grasps.

    pose (G, 4, 4) T_object_palm and q (G, 7) the training grasps (closed joints), field with
    `query(points, batch_index)` over those G grasps (e.g. MultiObjectField(grids, object_index)).
    Returns (mask (N,) bool, rate (N,) float: the fraction of grasps where each sample is near).
    Chunked over grasps (`chunk`) to bound memory.
    """
    G = pose.shape[0]
    if G == 0:
        raise ValueError("contact_prone_mask needs at least one training grasp")
    count = torch.zeros(hand.surface_area.shape[0], dtype=torch.float64)
    for s in range(0, G, chunk):
        e = min(G, s + chunk)
        pts, _ = hand.surface_points(pose[s:e].to(hand.dtype), q[s:e].to(hand.dtype))
        idx = torch.arange(s, e)[:, None].expand(pts.shape[:-1])
        d = field.query(pts, idx)[0]
        count += (d.abs() <= threshold).sum(0).double().cpu()
    rate = (count / G).float()
    return rate >= fraction, rate


@torch.no_grad()
def class_contact_prone_masks(
    hand,
    field,
    pose: Tensor,
    q: Tensor,
    grasp_class: Tensor,
    num_classes: int,
    *,
    threshold: float = 0.005,
    fraction: float = 0.08,
    min_grasps: int = 3,
    fallback: Tensor | None = None,
) -> Tensor:
    """(C, N) bool: `contact_prone_mask` over each class's training grasps (grasp_class (G,) long);
    a class with fewer than `min_grasps` grasps gets `fallback` (N,) (default: the mask over all)."""
    if fallback is None:
        fallback = contact_prone_mask(hand, field, pose, q, threshold=threshold, fraction=fraction)[0]
    out = fallback[None].repeat(int(num_classes), 1)
    for c in range(int(num_classes)):  # a loop over the 7 classes, each one batched
        idx = (grasp_class == c).nonzero().squeeze(-1)
        if len(idx) < int(min_grasps):
            continue
        sub = _SubField(field, idx)
        out[c] = contact_prone_mask(hand, sub, pose[idx], q[idx], threshold=threshold, fraction=fraction)[0]
    return out


class _SubField:
    """The rows `rows` of a batched field (`query(points, batch_index)`), renumbered 0..len-1."""

    def __init__(self, field, rows: Tensor):
        self.field, self.rows = field, rows

    def query(self, points: Tensor, batch_index: Tensor):
        return self.field.query(points, self.rows.to(batch_index.device)[batch_index])


def loss_weights_dict(weights: LossWeights) -> dict[str, float]:
    """The six weights as a plain dict (logging, run records)."""
    return {k: getattr(weights, k) for k in WEIGHT_KEYS}
