"""Multi-FinGAN's losses: analytic cases on a sphere field, weights, and the ablation configs."""

from __future__ import annotations

import math
import os

os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

import pytest
import torch

from fingan.geometry import pose_matrix
from fingan.model.losses import (
    LossWeights,
    contact_loss,
    contact_prone_mask,
    critic_losses,
    generator_losses,
    hand_surface_distance,
    interpenetration_loss,
    nearest_label,
    nearest_label_loss,
    orientation_loss,
)

R = 0.04  # sphere radius (m), centred at the origin


class SphereField:
    """Exact signed distance of a sphere (the `query(points, batch_index)` protocol)."""

    def query(self, points, batch_index=None):
        n = points.norm(dim=-1)
        return n - R, points / n.clamp_min(1e-9)[..., None]


@pytest.fixture(scope="module")
def hand():
    from fingan.hand import load_hand

    return load_hand("bh280")


def _facing(standoff: float, B: int = 1) -> torch.Tensor:
    """Palm normal along -x towards the origin, palm surface `standoff` m from the centre on +x."""
    r = torch.tensor([[0.0, -math.pi / 2, 0.0]]).expand(B, 3)  # about y: palm +z -> -x
    t = torch.tensor([[standoff + 0.0795, 0.0, 0.0]]).expand(B, 3)
    return pose_matrix(t, r)


def test_orientation_loss_analytic(hand):
    c = torch.zeros(1, 3)
    pose = _facing(0.1)
    assert hand.approach_direction(pose)[0].tolist() == pytest.approx([-1, 0, 0], abs=1e-6)
    assert float(orientation_loss(hand, pose, c)) == pytest.approx(0.0, abs=1e-6)
    # palm facing away from the centre: 1 - (-1) = 2
    away = pose.clone()
    away[:, :3, :3] = pose_matrix(torch.zeros(1, 3), torch.tensor([[0.0, math.pi / 2, 0]]))[:, :3, :3]
    assert float(orientation_loss(hand, away, c)) == pytest.approx(2.0, abs=1e-5)
    # centre displaced sideways by the palm distance: 45 degrees
    d = float((hand.palm_center(pose) - c).norm())
    side = torch.tensor([[0.0, d, 0.0]])
    assert float(orientation_loss(hand, pose, c + side)) == pytest.approx(1 - math.cos(math.pi / 4), abs=1e-5)


def test_interpenetration_zero_when_clear_positive_and_exact_when_inside(hand):
    field = SphereField()
    q = torch.zeros(1, 7)
    clear = _facing(0.05)
    d = hand_surface_distance(hand, field, clear, q)
    assert float(d.min()) > 0
    assert float(interpenetration_loss(d, hand.surface_area)) == 0.0
    # push the palm 1.5 cm into the sphere: samples inside count with their area
    inside = _facing(R - 0.015)
    d = hand_surface_distance(hand, field, inside, q)
    ref = sum(float(hand.surface_area[i]) * max(0.0, -float(d[0, i])) for i in range(d.shape[1]))
    ref /= float(hand.surface_area.sum())
    got = float(interpenetration_loss(d, hand.surface_area))
    assert got > 0 and got == pytest.approx(ref, rel=1e-5)
    # deeper is worse
    deeper = hand_surface_distance(hand, field, _facing(R - 0.025), q)
    assert float(interpenetration_loss(deeper, hand.surface_area)) > got
    # generator_losses normalises by the contact-prone area instead of the whole hand's
    v = torch.zeros(d.shape[1], dtype=torch.bool)
    v[::7] = True
    terms = generator_losses(
        LossWeights(), hand=hand, field=field, pose=inside, q=q, center=torch.zeros(1, 3), v_cont=v
    )
    scale = float(hand.surface_area.sum() / hand.surface_area[v].sum())
    assert float(terms["L_int"]) == pytest.approx(got * scale, rel=1e-5)


def test_contact_loss_is_mean_abs_distance_of_v_cont(hand):
    field = SphereField()
    d = hand_surface_distance(hand, field, _facing(0.05, B=2), torch.zeros(2, 7))
    v = torch.zeros(d.shape[1], dtype=torch.bool)
    v[::7] = True
    assert float(contact_loss(d, v)) == pytest.approx(float(d[:, v].abs().mean()), rel=1e-6)
    assert float(contact_loss(d, torch.zeros_like(v))) == 0.0


def test_contact_prone_mask_matches_brute_force(hand):
    field = SphereField()
    # grasps at several standoffs: samples close to the sphere in some of them
    poses = torch.cat([_facing(R + s) for s in (0.001, 0.003, 0.02, 0.04, 0.002)])
    q = torch.zeros(5, 7)
    mask, rate = contact_prone_mask(hand, field, poses, q, threshold=0.005, fraction=0.4, chunk=2)
    d = hand_surface_distance(hand, field, poses, q)
    ref_rate = (d.abs() <= 0.005).float().mean(0)
    assert torch.allclose(rate, ref_rate)
    assert torch.equal(mask, ref_rate >= 0.4) and 0 < int(mask.sum()) < mask.numel()


def test_generator_total_is_the_weighted_sum_and_zero_weights_drop_out(hand):
    field = SphereField()
    B = 3
    t = torch.tensor([[-0.13, 0.01, 0.0]]).repeat(B, 1).requires_grad_(True)
    r = torch.tensor([[0.0, -math.pi / 2, 0.0]]).repeat(B, 1)
    q = torch.full((B, 7), 0.3)
    logits = torch.randn(B, 7)
    labels = (torch.rand(B, 7) > 0.5).float()
    d_fake = torch.randn(B)
    v = torch.zeros(hand.surface_area.shape[0], dtype=torch.bool)
    v[:50] = True
    kw = dict(
        hand=hand,
        field=field,
        pose=pose_matrix(t, r),
        q=q,
        center=torch.zeros(B, 3),
        v_cont=v,
        d_fake=d_fake,
        logits=logits,
        labels=labels,
    )
    w = LossWeights()
    out = generator_losses(w, **kw)
    ref = sum(getattr(w, f"w_{k}") * out[f"L_{k}"] for k in ("class", "disc", "cont", "int", "orient"))
    assert float(out["L_nearest"]) == 0.0  # no uniform-r0 rows given
    near = generator_losses(LossWeights(w_nearest=2.0), **kw, nearest=torch.tensor(0.25))
    assert float(near["total"]) == pytest.approx(float(out["total"] + 0.5), rel=1e-5)
    assert float(out["total"].detach()) == pytest.approx(float(ref.detach()), rel=1e-6)
    no_cont = generator_losses(LossWeights(w_cont=0.0), **kw)
    assert float(no_cont["L_cont"]) == pytest.approx(float(out["L_cont"]))  # still logged
    assert float(no_cont["total"]) == pytest.approx(float(out["total"] - 100 * out["L_cont"]), rel=1e-5)


def test_critic_losses_gp_and_sign():
    torch.manual_seed(0)
    critic = torch.nn.Linear(13, 1)
    f = lambda x: critic(x).squeeze(-1)  # noqa: E731
    real, fake = torch.randn(8, 13), torch.randn(8, 13)
    out = critic_losses(LossWeights(), f, real, fake, generator=torch.Generator().manual_seed(0))
    assert float(out["L_critic"]) == pytest.approx(float(f(fake).mean() - f(real).mean()), rel=1e-5)
    # a linear critic has the same gradient everywhere: gp = (|w| - 1)^2
    assert float(out["L_gp"]) == pytest.approx((float(critic.weight.norm()) - 1) ** 2, rel=1e-4)
    assert float(out["total"]) == pytest.approx(float(out["L_critic"] + 10 * out["L_gp"]), rel=1e-5)
    assert float(critic_losses(LossWeights(w_gp=0.0), f, real, fake)["L_gp"]) == 0.0


WEIGHTS = ("w_class", "w_disc", "w_gp", "w_cont", "w_int", "w_orient")


def test_paper_weights_and_each_ablation_zeroes_exactly_its_loss():
    from fingan.runtime import compose

    base = compose("train", ["loss=default"]).loss
    assert [base[k] for k in WEIGHTS] == [1, 1, 10, 100, 100, 1] and base.variant == "none"
    assert LossWeights.from_cfg(base) == LossWeights()
    for term in ("int", "cont", "orient", "disc"):
        c = compose("train", [f"loss=no_{term}"]).loss
        assert c.variant == f"no_{term}"
        diff = [k for k in WEIGHTS if c[k] != base[k]]
        assert diff == [f"w_{term}"] and c[f"w_{term}"] == 0.0


def test_approach_t_init_faces_the_centre_at_the_standoff(hand):
    from fingan.geometry import matrix_to_axis_angle, random_rotations
    from fingan.model.sampling import initial_translation

    B = 16
    r0 = matrix_to_axis_angle(random_rotations(B, generator=torch.Generator().manual_seed(0)))
    c = torch.randn(B, 3) * 0.1
    standoff = torch.linspace(0.03, 0.08, B)
    t_init = initial_translation(hand, c, r0, standoff)
    pose = pose_matrix(t_init, r0)
    assert float(orientation_loss(hand, pose, c)) == pytest.approx(0.0, abs=1e-5)
    assert torch.allclose((hand.palm_center(pose) - c).norm(dim=-1), standoff, atol=1e-6)
    assert torch.equal(initial_translation(hand, c, r0, None), c)  # the paper's t_init


# ----------------------------------------------------------------------------------------------
# Levers against penetration (issue 16): the contact band, the depth barrier, the per-group L_cont
# ----------------------------------------------------------------------------------------------


def test_contact_counting_excludes_samples_deeper_than_the_band(hand):
    from fingan.grasp.contacts import find_contacts
    from fingan.runtime import compose
    from fingan.schemas import GraspConfig, RankingLimits, settings

    field = SphereField()
    q = torch.zeros(1, 7)
    deep = _facing(R - 0.010)  # the palm surface 10 mm inside the sphere
    every = find_contacts(hand, field, deep, q, band_in=None)
    band = find_contacts(hand, field, deep, q, band_in=0.002)
    d_every, d_band = every.depth[every.mask], band.depth[band.mask]
    assert float(d_every.min()) < -0.008  # the old rule seeds contacts at the deepest samples
    assert bool((d_band >= -0.002 - 1e-6).all()) and bool((d_band <= 0.002 + 1e-6).all())
    # every counted sample is one the brute-force band test accepts: re-query the contact seeds
    seeds = band.points[band.mask] + band.depth[band.mask][:, None] * band.normals[band.mask]
    assert torch.allclose(field.query(seeds)[0], d_band, atol=1e-5)
    # a hand that only touches (1 mm in) has the same contacts under both rules
    touch = _facing(R - 0.001)
    a, b = (
        find_contacts(hand, field, touch, q, band_in=None),
        find_contacts(hand, field, touch, q, band_in=0.002),
    )
    assert torch.equal(a.mask, b.mask) and torch.allclose(a.depth, b.depth)
    # the scores' default band is the execution ranking's admissible depth
    g = settings(GraspConfig, compose("evaluate", []).grasp)
    assert g.contact_band_in == pytest.approx(RankingLimits().max_penetration_mm / 1000)
    with pytest.raises(ValueError, match="band_in must be >= 0"):
        find_contacts(hand, field, touch, q, band_in=-0.001)


def test_barrier_gradient_grows_with_depth_and_area_term_does_not():
    depths = torch.tensor([0.0005, 0.001, 0.002, 0.004, 0.008])
    # one penetrating sample per grasp (the others outside): d L / d depth per grasp
    B, N = len(depths), 6
    dist = torch.full((B, N), 0.01)
    dist[:, 0] = -depths
    dist.requires_grad_(True)
    area = torch.full((N,), 1e-5)
    (g_bar,) = torch.autograd.grad(
        interpenetration_loss(dist, area, form="barrier", barrier_depth=0.002), dist
    )
    (g_area,) = torch.autograd.grad(interpenetration_loss(dist, area, form="area"), dist)
    push_bar, push_area = -g_bar[:, 0] * B, -g_area[:, 0] * B  # per grasp, undo the batch mean
    assert bool((push_bar[1:] > push_bar[:-1]).all())  # deeper -> a stronger push out
    # a squared hinge: the push is 2 D / d0, D the depth once it is well past the soft-max's
    # temperature (0.5 mm: shallower, the weight spreads over the samples outside and D < depth)
    assert torch.allclose(push_bar[-2:], 2 * depths[-2:] / 0.002, rtol=2e-2)
    assert torch.allclose(push_area, push_area[0].expand(B))  # the paper's term: the same at any depth
    assert float(g_bar[:, 1:].abs().max()) < 1e-6  # samples outside get no push
    # the barrier follows the deepest sample, not the penetrating area: one deep sample costs what it costs
    many = torch.full((1, N), -0.001)
    one = torch.full((1, N), 0.01)
    one[0, 0] = -0.004
    assert float(interpenetration_loss(one, area, form="barrier")) > float(
        interpenetration_loss(many, area, form="barrier")
    )
    both = interpenetration_loss(one, area, form="both")
    assert float(both) == pytest.approx(
        float(
            interpenetration_loss(one, area, form="area") + interpenetration_loss(one, area, form="barrier")
        )
    )
    with pytest.raises(ValueError, match="form must be one of"):
        interpenetration_loss(one, area, form="volume")


def test_group_contact_loss_is_zero_in_the_band_and_deep_costs_like_a_gap():
    from fingan.model.losses import group_contact_loss

    # 1 class, 2 groups (palm: samples 0-2, finger: 3-5), allowances 2 mm (palm) and 10 mm (finger)
    masks = torch.zeros(1, 2, 6, dtype=torch.bool)
    masks[0, 0, :3] = True
    masks[0, 1, 3:] = True
    allow = torch.tensor([0.002, 0.010])
    cls = torch.zeros(1, dtype=torch.long)
    kw = dict(band_in=0.002, tau=1e-5)
    touching = torch.tensor([[0.001, 0.03, 0.05, 0.008, 0.04, 0.06]])  # each group has one sample in its band
    assert float(group_contact_loss(touching, cls, masks, allow, **kw)) == pytest.approx(0.0, abs=1e-9)
    # the palm 10 mm away: (10 - 2) mm outside its band, averaged over the 2 groups; -> the min as tau -> 0
    gap = torch.tensor([[0.010, 0.03, 0.05, 0.008, 0.04, 0.06]])
    assert float(group_contact_loss(gap, cls, masks, allow, **kw)) == pytest.approx(0.008 / 2, rel=1e-4)
    # the palm 10 mm inside: (10 - 2) mm past the band's inner end, costed like that gap
    deep = torch.tensor([[-0.010, 0.03, 0.05, 0.008, 0.04, 0.06]])
    assert float(group_contact_loss(deep, cls, masks, allow, **kw)) == pytest.approx(0.008 / 2, rel=1e-4)
    # a class that expects no finger: only its palm counts
    palm_only = masks.clone()
    palm_only[0, 1] = False
    far_finger = torch.tensor([[0.001, 0.03, 0.05, 0.5, 0.5, 0.5]])
    assert float(group_contact_loss(far_finger, cls, palm_only, allow, **kw)) == pytest.approx(0.0, abs=1e-9)
    # the soft-min lies between the group's min and its mean
    soft = float(group_contact_loss(gap, cls, masks[:, :1], allow[:1], band_in=0.002, tau=0.01))
    x = torch.tensor([0.008, 0.028, 0.048])
    assert float(x.min()) < soft < float(x.mean())


def test_nearest_label_matches_brute_force_geodesic_angle_within_object_and_class():
    from fingan.geometry import random_rotations, rotation_angle

    g = torch.Generator().manual_seed(3)
    G, B = 40, 12
    label_R = random_rotations(G, generator=g, dtype=torch.float64)
    label_obj = torch.randint(0, 3, (G,), generator=g)
    label_cls = torch.randint(0, 2, (G,), generator=g)
    R0 = random_rotations(B, generator=g, dtype=torch.float64)
    obj = torch.randint(0, 3, (B,), generator=g)
    cls = torch.randint(0, 2, (B,), generator=g)
    obj[0], cls[0] = 7, 0  # an object without labels
    k = nearest_label(R0, obj, cls, label_R, label_obj, label_cls)
    assert int(k[0]) == -1
    for b in range(1, B):
        cand = [i for i in range(G) if label_obj[i] == obj[b] and label_cls[i] == cls[b]]
        if not cand:
            assert int(k[b]) == -1
            continue
        angles = [float(rotation_angle(R0[b].T @ label_R[i])) for i in cand]
        assert int(k[b]) == cand[min(range(len(cand)), key=angles.__getitem__)]


def test_nearest_label_loss_is_zero_at_the_target_and_one_at_the_farthest_rotation():
    target = pose_matrix(torch.tensor([[0.1, 0.0, 0.0]]), torch.tensor([[0.0, 0.0, 0.3]]))
    assert float(nearest_label_loss(target, target)) == 0.0
    # a half turn about any axis is the farthest rotation: ||R - R*||_F^2 = 8
    flipped = target @ pose_matrix(torch.zeros(1, 3), torch.tensor([[math.pi, 0.0, 0.0]]))
    assert float(nearest_label_loss(flipped, target)) == pytest.approx(1.0, abs=1e-6)
    shifted = target.clone()
    shifted[:, 0, 3] += 0.01  # 1 cm at t_scale 0.1 m: (0.1)^2
    assert float(nearest_label_loss(shifted, target, t_scale=0.1)) == pytest.approx(0.01, rel=1e-5)
    assert float(nearest_label_loss(target[:0], target[:0])) == 0.0
