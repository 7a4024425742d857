"""Penetration depth, required squeeze force, object masses and the execution ranking."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import torch
import trimesh

from fingan.geometry import axis_angle_to_matrix
from fingan.grasp.fields import MultiObjectField
from fingan.grasp.interpenetration import cell_table, interpenetration_volume
from fingan.grasp.penetration import hand_depth, object_depth, penetration_depth
from fingan.grasp.scoring import GRAVITY, required_force
from fingan.objects import SDFGrid, build_object
from fingan.objects.mesh import ObjectLoadError
from fingan.results import rank_per_view, ranking_score, summarize, top_k
from fingan.schemas import RankingLimits


@pytest.fixture(scope="module")
def hand():
    from fingan.hand import cached_hand
    from fingan.hand.model import hand_config

    return cached_hand(hand_config("bh280"))


@pytest.fixture(scope="module")
def cup():
    """A cup with 3 mm walls, open at the top (radius 50 mm, height 120 mm)."""
    outer = trimesh.creation.cylinder(radius=0.05, height=0.12, sections=64)
    inner = trimesh.creation.cylinder(radius=0.047, height=0.12, sections=64)
    inner.apply_translation([0, 0, 0.003])
    mesh = outer.difference(inner)
    assert mesh.is_watertight
    return build_object(mesh.vertices, mesh.faces, name="cup", cache=False, mass=0.2)


def palm_into_wall(hand, depth: float) -> torch.Tensor:
    """(1, 4, 4): the palm facing the cup's side wall (approach -x), its surface `depth` m past the
    wall's outer face (x = 0.05)."""
    R = axis_angle_to_matrix(torch.tensor([0.0, -math.pi / 2, 0.0], dtype=torch.float64)).float()
    T = torch.eye(4)
    T[:3, :3] = R
    approach = R @ hand.approach_local.float()
    T[:3, 3] = torch.tensor([0.05 - depth, 0.0, 0.02]) - approach * float(hand.palm_center_local[2])
    return T[None]


def test_palm_through_a_thin_wall_reads_its_depth(hand, cup):
    q = torch.zeros(1, hand.dof)
    for d in (0.005, 0.010):
        T = palm_into_wall(hand, d)
        depth = float(penetration_depth(hand, cup, T, q))
        assert depth == pytest.approx(d, abs=5e-4)
        # seen from the hand alone, the overlap is at most half the 3 mm wall: the object side is needed
        assert float(hand_depth(hand, cup, T, q)) <= 0.0016
    clear = palm_into_wall(hand, -0.002)
    assert float(penetration_depth(hand, cup, clear, q)) == 0.0
    assert float(interpenetration_volume(hand, cup, clear, q)) == 0.0


def test_depths_match_a_per_grasp_reference(hand, cup):
    """The batched depths equal a loop over grasps and links with the same SDF grids."""
    g = torch.Generator().manual_seed(3)
    B = 6
    T = palm_into_wall(hand, 0.006).repeat(B, 1, 1)
    T[:, :3, 3] += (torch.rand(B, 3, generator=g) - 0.5) * 0.03
    q = hand.joint_lower + (hand.joint_upper - hand.joint_lower) * torch.rand(B, hand.dof, generator=g) * 0.5
    tab = cell_table(hand)
    pts = cup.surface_points
    for b in range(B):
        links = hand.link_transforms(T[b : b + 1], q[b : b + 1])[0]
        ref = 0.0
        for li in range(links.shape[0]):
            local = (pts - links[li, :3, 3]) @ links[li, :3, :3]
            ref = max(ref, float((-tab.link_sdf[li].distance(local)).clamp_min(0).max()))
        assert float(object_depth(hand, pts, T[b : b + 1], q[b : b + 1])) == pytest.approx(ref, abs=1e-7)
        hp = torch.cat(
            [
                hand.surface_positions(T[b : b + 1], q[b : b + 1]),
                hand.interior_points(T[b : b + 1], q[b : b + 1]),
                hand.feature_points(T[b : b + 1], q[b : b + 1]),
            ],
            1,
        )
        href = float((-cup.sdf.distance(hp[0])).clamp_min(0).max())
        assert float(hand_depth(hand, cup, T[b : b + 1], q[b : b + 1])) == pytest.approx(href, abs=1e-7)
    batched = penetration_depth(hand, cup, T, q)
    assert batched.shape == (B,)


def test_culled_depths_equal_brute_force_on_random_grasps(hand, cup):
    """The culls (field box on the hand side, cells and link boxes on the object side) drop
    nothing: random grasps, clear, touching and deep, read as every sample looked up."""
    g = torch.Generator().manual_seed(5)
    B = 48
    R = axis_angle_to_matrix((torch.randn(B, 3, generator=g) * 2.0).double()).float()
    T = torch.eye(4).repeat(B, 1, 1)
    T[:, :3, :3] = R
    standoff = 0.03 + 0.2 * torch.rand(B, generator=g)  # palm from 20 mm inside the wall to far out
    T[:, :3, 3] = -(R @ hand.approach_local.float()) * (standoff + float(hand.palm_center_local[2]))[:, None]
    q = hand.joint_lower + (hand.joint_upper - hand.joint_lower) * torch.rand(B, hand.dof, generator=g)
    tab = cell_table(hand)
    links = hand.link_transforms(T, q)  # (B, L, 4, 4)
    pts = cup.depth_points
    local = (
        torch.einsum("sj,blji->blsi", pts, links[..., :3, :3])
        - torch.einsum("blj,blji->bli", links[..., :3, 3], links[..., :3, :3])[:, :, None]
    )  # (B, L, S, 3): R^T (p - t)
    obj_ref = (
        torch.stack(
            [
                (-tab.link_sdf[li].distance(local[:, li].reshape(-1, 3))).reshape(B, -1)
                for li in range(links.shape[1])
            ],
            1,
        )
        .clamp_min(0)
        .amax(dim=(1, 2))
    )
    hp = hand.solid_samples(links)
    hand_ref = (-cup.sdf.distance(hp.reshape(-1, 3))).reshape(B, -1).clamp_min(0).amax(1)
    assert (obj_ref > 0).sum() >= 10 and (obj_ref == 0).sum() >= 5  # both kinds are in the batch
    assert torch.allclose(object_depth(hand, pts, T, q), obj_ref, atol=1e-7, rtol=0)
    assert torch.allclose(hand_depth(hand, cup, T, q), hand_ref, atol=1e-7, rtol=0)
    # a batch over several objects (here the cup and a copy shifted 1 m away: every grasp on it is
    # clear) culls with each grasp's own object box
    far = SDFGrid(cup.sdf.values, cup.sdf.gradient, cup.sdf.origin + 1.0, cup.sdf.pitch)
    which = torch.arange(B) % 2
    multi = MultiObjectField([cup.sdf, far], which)
    assert torch.allclose(
        hand_depth(hand, multi, T, q), torch.where(which == 0, hand_ref, 0.0), atol=1e-7, rtol=0
    )
    assert torch.allclose(
        penetration_depth(hand, cup, T, q), torch.maximum(obj_ref, hand_ref), atol=1e-7, rtol=0
    )


def test_object_depth_keeps_single_points_at_link_corners(hand):
    """One object point at a time, just inside a link next to its corners and edges (where its
    cell's centre can lie outside the link's box): each reads its own depth, none is culled."""
    T = torch.eye(4)[None]
    q = (0.5 * (hand.joint_lower + hand.joint_upper))[None]
    links = hand.link_transforms(T, q)[0]
    tab = cell_table(hand)
    verts = hand.solid_samples(links[None])[0, hand.solid_sample_link == 0][-400:]  # palm features
    centre = verts.mean(0)
    pts = verts + 0.0003 * (centre - verts) / (centre - verts).norm(dim=-1, keepdim=True)
    local = (pts - links[0, :3, 3]) @ links[0, :3, :3]
    ref = (-tab.link_sdf[0].distance(local)).clamp_min(0)
    got = torch.stack([object_depth(hand, p[None], T, q)[0] for p in pts])
    assert (ref > 0).sum() >= 50
    assert torch.all(got >= ref - 1e-7)  # other links may hold a point deeper, never less


def test_depth_sees_a_tilted_palm_edge_and_a_rim_between_area_samples(hand):
    """Against a dense reference (20k samples on every link) and an exact corner: a palm tilted
    onto a slab's face reaches deepest with a link's edge, and a cube's corner pressed onto the palm
    reaches deepest at the corner; both fall between ~5 mm area samples, not between the feature
    samples and mesh vertices that `penetration_depth` adds."""
    slab = build_object(*_mesh(trimesh.creation.box(extents=[0.3, 0.3, 0.04])), name="slab", cache=False)
    R = axis_angle_to_matrix(torch.tensor([2.6, 0.5, 0.3], dtype=torch.float64)).float()  # palm down, tilted
    T = torch.eye(4)[None].clone()
    T[0, :3, :3] = R
    q = hand.joint_lower[None].clone()
    q[0, 1:4] = 0.8  # fingers half closed: a proximal link's edge is lowest
    lowest = float(_dense_hand_points(hand, T, q)[:, 2].min())
    T[0, 2, 3] = 0.02 - 0.003 - lowest  # the hand's lowest point 3 mm into the slab's top face (z = 0.02)
    ref = float((-slab.sdf.distance(_dense_hand_points(hand, T, q))).clamp_min(0).max())
    assert ref == pytest.approx(0.003, abs=2e-4)
    assert float(penetration_depth(hand, slab, T, q)) == pytest.approx(ref, abs=2.5e-4)
    area_only = float((-slab.sdf.distance(hand.surface_positions(T, q)[0])).clamp_min(0).max())
    assert area_only < ref - 5e-4  # what the area samples alone saw

    # a cube standing on a corner, the corner pressed 3 mm into the palm face
    cube = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    cube.apply_transform(trimesh.geometry.align_vectors([1.0, 1.0, 1.0], [0.0, 0.0, 1.0]))
    # 512 area samples: ~4 mm apart on this small cube, as 2048 are on a 10 cm object
    corner = build_object(*_mesh(cube), name="corner", cache=False, surface_samples=512)
    top = float(cube.vertices[:, 2].max())
    T = torch.eye(4)[None].clone()
    T[0, :3, :3] = axis_angle_to_matrix(torch.tensor([math.pi, 0.0, 0.0], dtype=torch.float64)).float()
    T[0, 2, 3] = (
        top - 0.003 + float(hand.palm_center_local[2])
    )  # palm facing down, its surface 3 mm below the corner
    q = hand.joint_lower[None].clone()
    assert float(penetration_depth(hand, corner, T, q)) == pytest.approx(0.003, abs=2e-4)  # at the vertex
    assert float(object_depth(hand, corner.surface_points, T, q)) < 0.0025


def _dense_hand_points(hand, T, q, n: int = 20_000) -> torch.Tensor:
    """(L n, 3): n area samples on every link solid (trimesh), placed by the hand's FK (one grasp)."""
    links = hand.link_transforms(T, q)[0]
    out = []
    for li, name in enumerate(hand.link_names):
        p = torch.as_tensor(
            trimesh.sample.sample_surface(hand.link_meshes[name], n, seed=li)[0], dtype=torch.float32
        )
        out.append(p @ links[li, :3, :3].T + links[li, :3, 3])
    return torch.cat(out)


def _mesh(m):
    return np.asarray(m.vertices), np.asarray(m.faces)


def test_required_force_by_hand():
    eps = torch.tensor([0.1, 0.25, 0.0])
    f = required_force(0.5, eps)
    assert f[0].item() == pytest.approx(0.5 * GRAVITY / 0.1, rel=1e-6)
    assert f[1].item() == pytest.approx(0.5 * 9.81 / 0.25, rel=1e-6)
    assert math.isinf(f[2].item())
    assert torch.isnan(required_force(float("nan"), eps)).all()


def test_masses_measured_or_from_density():
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    measured = build_object(box.vertices, box.faces, name="b", cache=False, mass=0.411)
    assert measured.mass == 0.411 and measured.info["mass_source"] == "measured"
    dense = build_object(box.vertices, box.faces, name="b", cache=False, density=400.0)
    assert dense.mass == pytest.approx(400.0 * 1e-3) and dense.info["mass_source"] == "density"
    with pytest.raises(ObjectLoadError, match="dataset.masses"):
        build_object(box.vertices, box.faces, name="b", cache=False, mass=-1.0)


def test_ycb_config_carries_published_masses():
    from fingan.schemas import compose_config, dataset_settings

    cfg = compose_config("evaluate", ["dataset=ycb"])
    masses = dataset_settings(cfg.dataset).masses
    assert masses["003_cracker_box"] == 0.411 and masses["006_mustard_bottle"] == 0.603
    assert all(0.001 < m < 2.0 for m in masses.values())


def _table(n_views=2, per_view=6, seed=0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = []
    for obj in ("a", "b"):
        for v in range(n_views):
            for _ in range(per_view):
                rows.append(
                    dict(
                        method="m",
                        variant="none",
                        dataset="d",
                        split="s",
                        object=obj,
                        view=v,
                        epsilon=rng.uniform(0, 0.3),
                        legacy_epsilon=rng.uniform(0, 1),
                        interpenetration_cm3=rng.uniform(0, 3),
                        n_contacts=int(rng.integers(0, 6)),
                        penetration_depth_mm=rng.uniform(0, 6),
                        required_force_n=rng.uniform(5, 100),
                        time_s=1.0,
                    )
                )
    df = pd.DataFrame(rows)
    df.loc[df["object"] == "b", "penetration_depth_mm"] += 10.0  # b has no executable grasp
    return df


def test_execution_ranking_never_picks_a_deep_grasp():
    df = _table()
    lim = RankingLimits(max_penetration_mm=2.0)
    top = top_k(df, 3, ["object"], "execution", limits=lim)
    assert (top["penetration_depth_mm"] <= 2.0).all() and len(top) > 0
    assert set(top["object"]) == {"a"}
    # among the admissible ones, the highest epsilon comes first
    a = df[(df["object"] == "a") & (df["penetration_depth_mm"] <= 2.0)]
    assert top["epsilon"].iloc[0] == a["epsilon"].max()
    rank = rank_per_view(df, "execution", lim)
    assert (rank[df["penetration_depth_mm"] > 2.0] == -1).all()
    ok = df["penetration_depth_mm"] <= 2.0
    for _, g in df[ok].assign(rank=rank[ok]).groupby(["object", "view"]):
        assert sorted(g["rank"]) == list(range(len(g)))
        assert g.sort_values("rank")["epsilon"].is_monotonic_decreasing
    # the force limit drops grasps that need more than the hand can squeeze
    strict = RankingLimits(max_penetration_mm=2.0, force_limit=True, max_force_n=40.0)
    assert (top_k(df, 5, ["object"], "execution", limits=strict)["required_force_n"] <= 40.0).all()
    assert (
        ranking_score(df, "execution", strict).notna().sum()
        < ranking_score(df, "execution", lim).notna().sum()
    )


def test_summary_under_the_execution_ranking():
    df = _table()
    s = summarize(df, 3, ("object",), "execution").set_index("object")
    assert (
        s.loc["b", "n_topk"] == 0 and s.loc["b", "epsilon"] == 0.0 and s.loc["b", "force_closure_rate"] == 0
    )
    assert math.isnan(s.loc["b", "interpenetration_cm3"])
    assert s.loc["a", "n_topk"] == min(3, int((df[df["object"] == "a"]["penetration_depth_mm"] <= 2).sum()))
    assert s.loc["a", "penetration_depth_mm"] <= 2.0
    by_eps = summarize(df, 3, ("object",), "epsilon").set_index("object")
    assert by_eps.loc["b", "n_topk"] == 3 and by_eps.loc["b", "penetration_depth_mm"] > 10


def test_execution_ranking_needs_the_depth_column():
    df = _table().drop(columns=["penetration_depth_mm"])
    with pytest.raises(ValueError, match="rerun the evaluation"):
        top_k(df, 3, ["object"], "execution")


def test_roc_auc_matches_the_pairwise_definition():
    from fingan.report.calibration import roc_auc

    rng = np.random.default_rng(1)
    score = np.round(rng.normal(size=60), 1)  # ties on purpose
    y = rng.random(60) < 1 / (1 + np.exp(-2 * score))
    pos, neg = score[y], score[~y]
    ref = np.mean([(p > n) + 0.5 * (p == n) for p in pos for n in neg])
    assert roc_auc(score, y) == pytest.approx(ref, abs=1e-12)
    assert roc_auc(np.array([1.0, 2.0, 3.0]), np.array([False, False, True])) == 1.0
    assert roc_auc(np.array([np.inf, 1.0]), np.array([True, False])) == 1.0
    assert math.isnan(roc_auc(np.array([1.0, 2.0]), np.array([True, True])))


def test_calibration_bins_and_auc():
    from fingan.report.calibration import calibration_auc, calibration_bins

    df = pd.DataFrame(
        {
            "method": "m",
            "sim_engine": "pybullet",
            "sim_protocol": "lift_rotate",
            "sim_success": [True, True, False, False, True, False],
            "sim_error": False,
            "epsilon": [0.25, 0.35, 0.02, 0.0, 0.12, 0.04],
            "required_force_n": [10.0, 8.0, 300.0, np.inf, 25.0, 80.0],
            "penetration_depth_mm": [0.1, 0.2, 5.0, 9.0, 1.5, 0.3],
        }
    )
    auc = calibration_auc(df).iloc[0]
    assert auc["n"] == 6 and auc["success_rate"] == 0.5
    assert auc["auc_epsilon"] == 1.0 and auc["auc_required_force_n"] == 1.0
    assert auc["auc_penetration_depth_mm"] == pytest.approx(
        8 / 9
    )  # only the 0.3 mm failure beats the 1.5 mm success
    bins = calibration_bins(df)
    eps = bins[bins["predictor"] == "epsilon"].set_index("bin")
    assert eps.loc["[0, 0.05)", "n"] == 3 and eps.loc["[0, 0.05)", "successes"] == 0
    assert eps.loc["≥ 0.3", "rate"] == 1.0
    force = bins[bins["predictor"] == "required_force_n"].set_index("bin")
    assert force.loc["≥ 200", "n"] == 2  # inf lands in the open last bin
    assert bins.groupby("predictor")["n"].sum().eq(6).all()
    # a grasp that two inputs simulated (a top-1 run and a top-10 run) counts once
    df["object"], df["rank"] = ["a", "a", "b", "b", "c", "c"], [0, 1, 0, 1, 0, 1]
    twice = pd.concat([df, df.iloc[[0, 2]]], ignore_index=True)
    assert calibration_auc(twice).iloc[0]["n"] == 6
    assert calibration_auc(twice.assign(rank=range(8))).iloc[0]["n"] == 8  # different grasps stay
