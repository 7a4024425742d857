"""The evaluation's non-learned baselines: method=heuristic (approach to first contact) and
method=untrained (a freshly initialised Multi-FinGAN), fingan.evaluation.heuristic / protocol.

The documented result columns on a primitive; the heuristic's hands at first contact (the open
hand's surface and feature samples within [0, backoff + tolerance] of the surface, and touching just past it);
the batched search against a slow per-grasp reference; reproducibility with the seed."""

from __future__ import annotations

import json
import os

os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

import numpy as np
import pandas as pd
import pytest
import torch
from omegaconf import OmegaConf

from fingan.evaluation import run_evaluate
from fingan.geometry import axis_angle_to_matrix
from fingan.evaluation.heuristic import class_joint_table, first_contact, heuristic_grasps
from fingan.grasp.approach import (
    approach_to_contact,
    place_palm,
    contact_group_bounds,
    contact_point_groups,
    contact_points,
    fingers_to_first_contact,
    guarded_approach,
    retreat_to_contact,
)
from fingan.hand import cached_hand
from fingan.model.sampling import refine_and_score
from fingan.model.classes import GRASP_CLASSES
from fingan.objects import PrimitiveSpec, build_object, primitive_mesh
from fingan.results import GRASP_COLUMNS, SUMMARY_COLUMNS
from fingan.runtime import compose

BACKOFF = 0.002


@pytest.fixture(scope="module")
def setup():
    cfg = compose("evaluate", ["profile=tiny", "tracking=none", "method=heuristic"])
    hand = cached_hand(cfg.hand)
    objs = {}
    for spec in (
        PrimitiveSpec("box", "box", (0.06, 0.05, 0.09)),
        PrimitiveSpec("capsule", "capsule", (0.045, 0.11)),
    ):
        m = primitive_mesh(spec)
        objs[spec.name] = build_object(m.vertices, m.faces, name=spec.name, dataset="test")
    q_c = class_joint_table(None, cfg.method.labels)
    return cfg, hand, objs, q_c


def _sample(setup, name, n, seed, **kw):
    cfg, hand, objs, q_c = setup
    return heuristic_grasps(
        hand, objs[name], n, seed, class_joints=q_c, backoff=BACKOFF, score=False, refine_cfg=cfg.refine, **kw
    )


def _min_sdf(hand, obj, pose, q):
    """(B,) the smallest object distance of the hand samples a first-contact search moves."""
    return obj.sdf.distance(contact_points(hand, pose, q)).amin(-1)


@pytest.mark.parametrize("name", ["box", "capsule"])
def test_heuristic_hands_are_at_first_contact(setup, name):
    cfg, hand, objs, q_c = setup
    obj = objs[name]
    out = _sample(setup, name, 48, 3)
    hit = out["contact"].hit
    assert hit.all()  # the approach line through the centre of a convex solid always hits it
    d = hand.approach_direction(out["pose"])
    # the open hand before the refinement: within [0, backoff + small] of the surface, nowhere inside;
    # small = 0.1 x the grid pitch: trilinear interpolation of the grid is not exactly 1-Lipschitz
    # (near edges, backing off 2 mm raises the interpolated distance by up to ~2.15 mm)
    dist = _min_sdf(hand, obj, out["pose"], out["q_open"])
    assert float(dist.min()) >= 0.0
    assert float(dist.max()) <= BACKOFF + 0.1 * obj.sdf.pitch
    # ... and moving on by the backoff + 0.1 mm it penetrates: the position was the first contact
    on = out["pose"].clone()
    on[:, :3, 3] += (BACKOFF + 1e-4) * d
    assert float(_min_sdf(hand, obj, on, out["q_open"]).max()) < 0.0
    # the class prior: each grasp's spread is its class's mean spread, the fingers open
    cls = out["classes"]
    assert torch.allclose(out["q_open"][:, 0], q_c[cls, 0].clamp(0, float(hand.joint_upper[0])))
    assert (out["q_open"][:, 1:] == hand.joint_lower[1:]).all()
    # approach directions and rolls are spread over the sphere (not one direction)
    assert float(d.mean(0).norm()) < 0.5


def _reference_travel(sdf, pts, d, max_travel, step=2.5e-4):
    """Slow reference for one grasp: the min SDF on a dense grid of travels, the first touching
    one, then plain bisection of that interval."""
    s = torch.arange(0.0, float(max_travel) + step, step, dtype=pts.dtype)
    D = torch.cat([sdf.distance(pts[None] + c[:, None, None] * d).amin(-1) for c in s.split(256)])
    idx = (D <= 0).nonzero()
    if len(idx) == 0:
        return None
    k = int(idx[0])
    if k == 0:
        return 0.0
    lo, hi = float(s[k - 1]), float(s[k])
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if float(sdf.distance(pts + mid * d).min()) <= 0:
            hi = mid
        else:
            lo = mid
    return lo


def test_batched_first_contact_matches_a_per_grasp_reference(setup):
    cfg, hand, objs, q_c = setup
    obj = objs["capsule"]
    out = _sample(setup, "capsule", 6, 11)
    d = hand.approach_direction(out["pose"])
    # start 5 cm behind the final poses (the search from there must end 5 cm - backoff further on)
    start = out["pose"].clone()
    start[:, :3, 3] -= 0.05 * d
    pts = contact_points(hand, start, out["q_open"])
    got = first_contact(obj.sdf, pts, d, 0.15)
    assert got.hit.all()
    for b in range(len(d)):
        ref = _reference_travel(obj.sdf, pts[b], d[b], 0.15)
        assert ref is not None
        assert abs(float(got.travel[b]) - ref) < 1e-4, (b, float(got.travel[b]), ref)
    assert torch.allclose(got.travel, torch.full_like(got.travel, 0.05 + BACKOFF), atol=1e-4)
    # the same search bounded by the samples' group spheres (far groups: one query each)
    grouped = first_contact(obj.sdf, pts, d, 0.15, groups=contact_point_groups(hand))
    assert grouped.hit.all() and torch.allclose(grouped.travel, got.travel, atol=1e-4)
    # and with the spheres placed from the link-frame cache instead of computed from the samples
    T = hand.link_transforms(start, out["q_open"])
    cached = first_contact(
        obj.sdf, pts, d, 0.15, groups=contact_point_groups(hand), bounds=contact_group_bounds(hand, T)
    )
    assert cached.hit.all() and torch.allclose(cached.travel, got.travel, atol=1e-4)
    # a direction that leads away from the object: a miss within the travel limit
    away = first_contact(obj.sdf, pts[:2], -d[:2], 0.05)
    assert not away.hit.any() and (away.travel == 0).all()


def test_guarded_approach_stops_at_the_first_contact_or_the_plan(setup):
    """A robot's guarded move: planned poses 6 mm past the open hand's first contact stop at the
    contact (clear there, touching 0.1 mm on), 6 mm short; poses 2 mm before it reach the plan."""
    cfg, hand, objs, q_c = setup
    obj = objs["box"]
    out = _sample(setup, "box", 12, 5)  # open hands BACKOFF before their first contact
    d = hand.approach_direction(out["pose"])
    deep = out["pose"].clone()
    deep[:, :3, 3] += (BACKOFF + 0.006) * d
    q_closed = out["q_open"].clone()
    q_closed[:, 1:4] = 1.2  # the joints passed in: only the spread counts, the hand moves open
    stop = guarded_approach(hand, obj.sdf, deep, q_closed, 0.1)
    assert stop.hit.all()
    assert torch.allclose(stop.short, torch.full_like(stop.short, 0.006), atol=2e-4)
    assert torch.allclose(stop.pose[:, :3, :3], deep[:, :3, :3])
    assert torch.allclose(stop.pose[:, :3, 3], deep[:, :3, 3] - stop.short[:, None] * d, atol=1e-6)
    assert float(_min_sdf(hand, obj, stop.pose, out["q_open"]).min()) >= -1e-5
    on = stop.pose.clone()
    on[:, :3, 3] += 1e-4 * d
    assert float(_min_sdf(hand, obj, on, out["q_open"]).max()) < 0.0
    # planned short of the contact: the hand gets there untouched
    clear = guarded_approach(hand, obj.sdf, out["pose"], q_closed, 0.1)
    assert not clear.hit.any() and (clear.short == 0).all()
    assert torch.equal(clear.pose, hand.pose_matrix(out["pose"]).to(hand.dtype))
    with pytest.raises(ValueError, match="distance"):
        guarded_approach(hand, obj.sdf, deep, q_closed, 0.0)


def test_fingers_stop_one_step_before_their_first_contact(setup):
    """fingers_to_first_contact against a per-finger loop over the same path: each finger ends at
    the last clear step before it first touches the box, or at the target when it never does."""
    cfg, hand, objs, q_c = setup
    obj = objs["box"]
    out = _sample(setup, "box", 8, 7)
    pose, q_open = out["pose"], out["q_open"]
    q_to = q_open.clone()
    q_to[:, 1:] = hand.joint_upper[1:]  # closed to the limits: through the box unless stopped
    steps = 12
    got = fingers_to_first_contact(hand, obj.sdf, pose, q_open, q_to, steps)
    assert torch.equal(got[:, 0], q_to[:, 0].to(got))
    link = torch.cat([hand.surface_link, hand.feature_link])
    stopped = 0
    for b in range(len(pose)):
        for f in hand.fingers:
            ids = [hand.link_names.index(f.proximal_link), hand.link_names.index(f.distal_link)]
            mine = torch.isin(link, torch.tensor(ids))
            want = q_to[b].clone()
            for k in range(steps + 1):
                qk = q_open[b] + (k / steps) * (q_to[b] - q_open[b])
                qk[0] = q_to[b, 0]
                d = obj.sdf.distance(contact_points(hand, pose[b : b + 1], qk[None])[0, mine])
                if float(d.min()) <= 0:
                    want = q_open[b] + (max(k - 1, 0) / steps) * (q_to[b] - q_open[b])
                    stopped += 1
                    break
            j = [f.proximal_q, f.distal_q]
            assert torch.allclose(got[b, j], want[j].to(got), atol=1e-6), (b, f.name)
    assert stopped >= len(pose)  # most fingers meet the box on the way to the limits
    with pytest.raises(ValueError, match="steps"):
        fingers_to_first_contact(hand, obj.sdf, pose, q_open, q_to, 0)


def test_cached_group_spheres_hold_every_sample_of_their_group(setup):
    """contact_group_bounds: each group's sphere, placed by the links' transforms, contains all
    of the group's contact_points at any pose and joint angles (the bound a first contact relies
    on); the spheres are tight (some sample lies on each one)."""
    cfg, hand, objs, q_c = setup
    g = torch.Generator().manual_seed(3)
    B = 8
    pose = torch.eye(4).repeat(B, 1, 1)
    pose[:, :3, :3] = axis_angle_to_matrix(torch.randn(B, 3, generator=g))
    pose[:, :3, 3] = torch.randn(B, 3, generator=g) * 0.1
    lo, hi = hand.joint_lower, hand.joint_upper
    q = lo + (hi - lo) * torch.rand(B, len(lo), generator=g)
    pts = contact_points(hand, pose, q)
    centre, radius = contact_group_bounds(hand, hand.link_transforms(pose, q))
    groups = contact_point_groups(hand)
    gap = (pts - centre[:, groups]).norm(dim=-1) - radius[:, groups]  # (B, N) <= 0 inside
    assert float(gap.max()) <= 0.0
    farthest = torch.full(radius.shape, -1.0).scatter_reduce(1, groups.expand(B, -1), gap, "amax")
    assert float(farthest.min()) > -1e-5  # each sphere touches its farthest sample


def test_retreat_backs_a_palm_inside_out_to_first_contact(setup):
    """refine.palm=retreat: heuristic hands (at first contact, BACKOFF short) pushed 1-8 mm further
    along their approach come back, along the approach only, to a first contact: the open hand
    nowhere inside, touching BACKOFF further on, never behind where they were (most exactly there;
    the others at a nearer contact: samples of an open hand can leave an edge as it moves on).
    Hands that were clear stay exactly where they are."""
    cfg, hand, objs, q_c = setup
    obj = objs["box"]
    out = _sample(setup, "box", 24, 5)
    d = hand.approach_direction(out["pose"])
    push = torch.linspace(0.001, 0.008, 24)
    inside = out["pose"].clone()
    inside[:, :3, 3] += (BACKOFF + push[:, None]) * d
    assert float(_min_sdf(hand, obj, inside, out["q_open"]).max()) < 0.0  # every hand starts inside
    back, moved = retreat_to_contact(hand, obj.sdf, inside, out["q_open"], backoff=BACKOFF)
    assert torch.all(moved <= BACKOFF + push + 1e-4) and torch.all(moved > 0)
    assert int(((moved - BACKOFF - push).abs() < 1e-4).sum()) >= 12  # back where they were
    assert torch.allclose(back[:, :3, 3], inside[:, :3, 3] - moved[:, None] * d, atol=1e-6)
    assert torch.equal(back[:, :3, :3], inside[:, :3, :3])  # along the approach only
    assert float(_min_sdf(hand, obj, back, out["q_open"]).min()) >= 0.0
    on = back.clone()
    on[:, :3, 3] += (BACKOFF + 1e-4) * d
    assert float(_min_sdf(hand, obj, on, out["q_open"]).max()) < 0.0  # a contact just ahead
    same, none = retreat_to_contact(hand, obj.sdf, out["pose"], out["q_open"], backoff=BACKOFF)
    assert torch.equal(same, out["pose"]) and (none == 0).all()
    # the shared tail with palm=retreat scores the retreated poses; an unknown mode is named
    pose, _, rec = refine_and_score(hand, obj, inside, out["q_open"], refine_cfg={"palm": "retreat"})
    assert torch.allclose(pose, back) and torch.allclose(rec.pose, back.float())
    with pytest.raises(ValueError, match="refine.palm"):
        refine_and_score(hand, obj, inside, out["q_open"], refine_cfg={"palm": "push"})


def test_approach_to_contact_moves_every_open_hand_to_first_contact(setup):
    """refine.palm=contact: heuristic hands (at first contact, BACKOFF short) pulled back 1-60 mm
    along their approach come forward, along the approach only, to a first contact BACKOFF short
    (never past where they were; the open hand nowhere inside and touching BACKOFF further on);
    pulled back beyond max_travel they stay; hands inside back out exactly as `retreat_to_contact`
    moves them; a hand facing away from the object stays where it is."""
    cfg, hand, objs, q_c = setup
    obj = objs["box"]
    out = _sample(setup, "box", 24, 5)
    q = out["q_open"]
    d = hand.approach_direction(out["pose"])
    pull = torch.linspace(0.001, 0.06, 24)
    far = out["pose"].clone()
    far[:, :3, 3] -= pull[:, None] * d
    near, travel = approach_to_contact(hand, obj.sdf, far, q, backoff=BACKOFF, max_travel=0.1)
    assert torch.all(travel > 0) and torch.all(travel <= pull + 1e-4)
    assert int(((travel - pull).abs() < 1e-4).sum()) >= 12  # most back where they were
    assert torch.allclose(near[:, :3, 3], far[:, :3, 3] + travel[:, None] * d, atol=1e-6)
    assert torch.equal(near[:, :3, :3], far[:, :3, :3])  # along the approach only
    assert float(_min_sdf(hand, obj, near, q).min()) >= 0.0
    ahead = near.clone()
    ahead[:, :3, 3] += (BACKOFF + 1e-4) * d
    assert float(_min_sdf(hand, obj, ahead, q).max()) < 0.0  # a contact just ahead
    # a travel limit shorter than the gap: nothing reached, nothing moved
    short, none = approach_to_contact(hand, obj.sdf, far[12:], q[12:], backoff=BACKOFF, max_travel=0.02)
    assert torch.equal(short, far[12:]) and (none == 0).all()
    # inside: the retreat, unchanged
    inside = out["pose"].clone()
    inside[:, :3, 3] += (BACKOFF + 0.004) * d
    back, moved = retreat_to_contact(hand, obj.sdf, inside, q, backoff=BACKOFF)
    same, neg = approach_to_contact(hand, obj.sdf, inside, q, backoff=BACKOFF)
    assert torch.equal(same, back) and torch.equal(neg, -moved)
    # facing away: the palm turned about its own x axis by pi, approach pointing out of the box
    flip = out["pose"].clone()
    flip[:, :3, :3] = flip[:, :3, :3] @ torch.diag(torch.tensor([1.0, -1.0, -1.0]))
    flip[:, :3, 3] -= 0.05 * d
    assert float(_min_sdf(hand, obj, flip, q).min()) > BACKOFF
    stay, zero = approach_to_contact(hand, obj.sdf, flip, q, backoff=BACKOFF, max_travel=0.1)
    assert torch.equal(stay, flip) and (zero == 0).all()
    with pytest.raises(ValueError, match="refine.palm"):
        place_palm(hand, obj.sdf, far, q, "push", backoff=BACKOFF, max_travel=0.1)


def test_planner_candidates_retreat_like_the_samplers(setup, tmp_path):
    """method=annealing with refine.palm=retreat (`plan_and_score(palm="retreat")`): the same plan
    (same seed); each candidate that overlaps the box moved back along its approach only, to
    `BACKOFF` short of its first contact; the others left where they are. With palm="contact" the
    overlapping ones move the same way, and every clear one either moves forward to a first contact
    `BACKOFF` short or, when nothing is ahead within the travel (or it already touches), stays."""
    from fingan.data.candidates import plan_and_score, surface_facing_poses

    cfg, hand, objs, q_c = setup
    obj = objs["box"]
    tol = 0.008  # a lenient planner started with palms 2 mm inside, so that candidates overlap the box
    base = OmegaConf.merge(cfg.baseline, {"collision": {"tolerance": tol}})
    start = surface_facing_poses(hand, obj, -0.002)
    keep = plan_and_score(hand, obj, base, cfg.grasp, seed=3, initial_pose=start)
    back = plan_and_score(
        hand, obj, base, cfg.grasp, seed=3, initial_pose=start, palm="retreat", backoff=BACKOFF
    )
    assert len(keep) == len(back) > 0 and torch.equal(keep.plan.poses, back.plan.poses)
    plan = back.plan
    before = plan.poses[keep.order]  # planner order -> each run's rank order
    after = back.record.pose[torch.argsort(back.order)][keep.order].to(before)
    q_open = hand.open_fingers(plan.q[keep.order].to(hand.dtype))
    inside = _min_sdf(hand, obj, before.to(hand.dtype), q_open) < 0
    assert bool(inside.any())  # the planner tolerates overlap, so the test has something to move
    assert torch.allclose(after[:, :3, :3], before[:, :3, :3])
    d = hand.approach_direction(before.to(hand.dtype)).to(before)
    shift = after[:, :3, 3] - before[:, :3, 3]
    moved = -(shift * d).sum(-1)
    assert torch.allclose(shift, -moved[:, None] * d, atol=1e-6)  # along the approach only
    assert bool((moved[~inside].abs() < 1e-7).all())  # clear hands stay
    assert bool((moved[inside] > 0).all())
    assert float(_min_sdf(hand, obj, after.to(hand.dtype), q_open).min()) >= -1e-6
    ahead = after.clone()
    ahead[:, :3, 3] += (BACKOFF + 1e-4) * d
    touching = _min_sdf(hand, obj, ahead[inside].to(hand.dtype), q_open[inside]) < 0
    assert bool(touching.all())  # at first contact
    contact = plan_and_score(
        hand, obj, base, cfg.grasp, seed=3, initial_pose=start, palm="contact", backoff=BACKOFF
    )
    assert torch.equal(contact.plan.poses, plan.poses)
    placed = contact.record.pose[torch.argsort(contact.order)][keep.order].to(before)
    assert torch.allclose(placed[inside], after[inside], atol=1e-6)  # overlapping: the retreat
    step = ((placed - before)[:, :3, 3] * d).sum(-1)
    assert torch.allclose(placed[:, :3, 3], before[:, :3, 3] + step[:, None] * d, atol=1e-6)
    fwd = ~inside & (step > 1e-7)
    assert bool(fwd.any()) and bool((step[~inside] > -1e-7).all())  # clear ones only go forward
    ahead = placed.clone()
    ahead[:, :3, 3] += (BACKOFF + 1e-4) * d
    assert bool((_min_sdf(hand, obj, ahead[fwd].to(hand.dtype), q_open[fwd]) < 0).all())
    assert float(_min_sdf(hand, obj, placed[fwd].to(hand.dtype), q_open[fwd]).min()) >= -1e-6
    with pytest.raises(ValueError, match="refine.palm"):  # the planner checks the mode as the samplers do
        run_evaluate(
            compose("evaluate", ["profile=tiny", "tracking=none", "method=annealing", "refine.palm=push"]),
            tmp_path,
        )


def test_generation_places_the_planner_palm_like_the_evaluation(setup):
    """generate.palm=contact (`label_object(palm="contact")`): the same class-seeded runs (same
    seed, same candidates tried), each candidate's open hand moved to first contact before it is
    closed, so every kept grasp starts clear of the object and most touch it BACKOFF ahead."""
    from fingan.data.labelling import label_object

    _, hand, objs, _ = setup
    obj = objs["box"]
    gen = compose("generate", ["profile=tiny", "grasp.contact_tolerance=0.002"])
    kw = dict(seed=0, classes=["power_sphere", "large_wrap"], max_grasps_per_class=None)
    keep = label_object(hand, obj, gen.baseline, gen.grasp, gen.labels, **kw)
    near = label_object(hand, obj, gen.baseline, gen.grasp, gen.labels, palm="contact", **kw)
    assert {c: s["tried"] for c, s in keep.stats.items()} == {c: s["tried"] for c, s in near.stats.items()}
    assert len(near) > 0
    q_open = hand.open_fingers(near.q_open.to(hand.dtype))
    pose = near.pose.to(hand.dtype)
    assert float(_min_sdf(hand, obj, pose, q_open).min()) >= -1e-6
    ahead = pose.clone()
    ahead[:, :3, 3] += (BACKOFF + 1e-4) * hand.approach_direction(pose)
    assert float((_min_sdf(hand, obj, ahead, q_open) < 0).float().mean()) >= 0.5
    with pytest.raises(ValueError, match="generate.palm"):
        label_object(hand, obj, gen.baseline, gen.grasp, gen.labels, palm="push", **kw)


def test_heuristic_is_reproducible_with_the_seed(setup):
    a = _sample(setup, "box", 16, 5)
    b = _sample(setup, "box", 16, 5)
    c = _sample(setup, "box", 16, 6)
    for k in ("pose", "q_open", "q_refined", "classes"):
        assert torch.equal(a[k], b[k]), k
    assert not torch.allclose(a["pose"], c["pose"])


@pytest.mark.parametrize("method", ["heuristic", "untrained"])
def test_baseline_methods_write_the_documented_columns(tmp_path, method):
    cfg = compose(
        "evaluate",
        [
            "profile=tiny",
            "dataset=primitives",
            "tracking=none",
            f"method={method}",
            "eval.objects=[box_00]",
            "eval.n_views=2",
            "eval.grasps_per_view=6",
        ],
    )
    runs = []
    for i in range(2):
        out = tmp_path / f"run{i}"
        run_evaluate(cfg, out)
        runs.append(pd.read_parquet(out / "grasps.parquet"))
    df = runs[0]
    assert tuple(df.columns) == GRASP_COLUMNS
    assert len(df) == 12 and set(df["method"]) == {method}
    assert set(df["class"]) <= set(GRASP_CLASSES)
    for _, g in df.groupby("view"):
        assert sorted(g["rank"]) == list(range(6))
        assert np.all(np.diff(g.sort_values("rank")["epsilon"].to_numpy()) <= 0)
        assert g["time_s"].nunique() == 1 and g["time_s"].iloc[0] > 0
    assert np.isfinite(df["epsilon"]).all() and (df["interpenetration_cm3"] >= 0).all()
    s = pd.read_csv(tmp_path / "run0" / "summary.csv", keep_default_na=False)
    assert tuple(s.columns) == SUMMARY_COLUMNS and list(s["method"]) == [method]
    # the same config and seed give the same grasps (time aside)
    cols = [c for c in GRASP_COLUMNS if c != "time_s"]
    a, b = (r[cols].map(lambda v: tuple(v) if isinstance(v, np.ndarray) else v) for r in runs)
    pd.testing.assert_frame_equal(a, b)


def test_report_tests_multifingan_against_the_baselines(tmp_path):
    """Tables I-II and the statistics name the baselines; "Multi-FinGAN > heuristic" is tested."""
    from test_report_tables import ANN, MFG, _rows, results

    from fingan.report import ReportOptions, build_report

    # heuristic = the planner's numbers as a sampler (views 0, 0, 1); untrained: ε 0.05 lower still
    extra = pd.DataFrame(
        _rows("heuristic", "egad", "e", {k: (*v[:3], (v[3], v[3])) for k, v in ANN.items()})
        + _rows("untrained", "egad", "e", MFG, d_eps=-0.3)
    )
    df = pd.concat([results(), extra], ignore_index=True)
    rep = build_report(df, None, tmp_path, ReportOptions(top_k=2, min_pairs=3, figures=False))
    t1 = rep.tables["table1"]
    for col in (
        "Heuristic (first contact)",
        "Untrained Multi-FinGAN",
        "p vs Heuristic (first contact) (n pairs)",
    ):
        assert col in t1.columns, col
    assert "p (n pairs)" in t1.columns  # the planner's column keeps its name
    # EGAD ε: Multi-FinGAN 0.8, 0.7, 0.6, 0.5 vs heuristic 0.2, 0.2, 0.3, 0.1: 4 positive differences
    cell = t1.cell(0, "p vs Heuristic (first contact) (n pairs)", "EGAD")
    assert cell.text == "0.0625 (n=4)"
    stats = rep.tables["statistics"]
    h1 = [r[3].text for r in stats.rows]
    assert "Multi-FinGAN > Heuristic (first contact)" in h1 and "Multi-FinGAN > Untrained Multi-FinGAN" in h1
    t2 = rep.tables["table2"]
    names = [r[0].text for r in t2.rows]
    assert "Heuristic (first contact) (reference)" in names and "Untrained Multi-FinGAN (reference)" in names


def test_class_joint_table_reads_a_manifest_or_the_preshapes(setup, tmp_path):
    cfg, hand, objs, q_c = setup
    spread = [float(cfg.method.labels.preshapes[c].spread) for c in GRASP_CLASSES]
    assert q_c[:, 0].tolist() == pytest.approx(spread)  # null: the labels' preshapes
    table = (np.arange(49, dtype=np.float32).reshape(7, 7) / 100).tolist()
    (tmp_path / "manifest.json").write_text(json.dumps({"class_joint_means": table}))
    assert torch.allclose(class_joint_table(str(tmp_path), cfg.method.labels), torch.tensor(table))
    (tmp_path / "manifest.json").write_text(json.dumps({"classes": []}))
    with pytest.raises(ValueError, match="class_joint_means"):
        class_joint_table(str(tmp_path), cfg.method.labels)
