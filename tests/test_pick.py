"""The pick test (fingan.evaluation.pick, `python -m fingan.pick`): reachability at the table, the
execution ranking restricted to reachable grasps, the table in both physics engines, the network's
crop of the scene, and the command end to end on a primitive (profile=tiny)."""

from __future__ import annotations

import json
import os

os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

import numpy as np
import pandas as pd
import pytest
import torch
import trimesh

from fingan.evaluation.reachability import reachability
from fingan.geometry import matrix_to_axis_angle
from fingan.hand import load_hand
from fingan.results import ranking_score, top_k
from fingan.runtime import compose
from sim_settings import fast

PALM_Z = 0.0795  # palm frame origin to the palm surface along the approach (bh280)


@pytest.fixture(scope="module")
def hand():
    return load_hand("bh280", dtype=torch.float64)


def _palm(z: float, approach_down: bool, x: float = 0.0) -> torch.Tensor:
    """A palm at height z (origin) whose approach (+z of the palm frame) points down or up."""
    T = torch.eye(4, dtype=torch.float64)
    if approach_down:
        T[:3, :3] = torch.diag(torch.tensor([1.0, -1.0, -1.0], dtype=torch.float64))
    T[0, 3], T[2, 3] = x, z
    return T


def test_reachability_rejects_a_grasp_from_under_the_table(hand):
    """Object centre 8 cm above the table: a hand from above (palm surface 2 mm over its 16 cm top)
    clears the table over the approach and the closing; the mirror image from below lies under the
    table top, and so does a hand from above whose fingers, closed, reach below it."""
    q = torch.zeros(3, 7, dtype=torch.float64)
    q[:, 1:4], q[:, 4:7] = 0.8, 0.3
    above = _palm(0.16 + 0.002 + PALM_Z, approach_down=True)
    below = _palm(-(0.002 + PALM_Z), approach_down=False)
    low = _palm(0.04 + PALM_Z, approach_down=True)  # palm 4 cm over the table: fingers go through it
    T = torch.stack([above, below, low])
    r = reachability(
        hand,
        T,
        q,
        q,
        table_z=0.0,
        object_center=np.array([0.0, 0.0, 0.08]),
        camera_position=np.array([0.5, 0.0, 0.5]),
    )
    assert r.table_clear.tolist() == [True, False, False]
    assert r.reachable.tolist() == [True, False, False]
    # the reported height is the lowest hand sample: the palm from above stays > 5 mm up, the one
    # from below is under the table by at least its own thickness
    assert r.min_height_m[0] > 0.005 and r.min_height_m[1] < -0.05
    # the pre-grasp approach counts: backed off 10 cm along -approach the hand from below is lower still
    r0 = reachability(
        hand,
        T[1:2],
        q[1:2],
        q[1:2],
        table_z=0.0,
        object_center=np.array([0.0, 0.0, 0.08]),
        camera_position=None,
        cfg={"workspace": "any", "pregrasp_distance": 0.0},
    )
    assert r0.min_height_m[0] > r.min_height_m[1] + 0.09


def test_workspace_keeps_the_cameras_side(hand):
    """Side grasps at mid height: the palm on the camera's side is reachable, the far side only with
    workspace=any; a palm above the object is reachable from either side."""
    q = torch.zeros(2, 7, dtype=torch.float64)
    side = []
    for x, sign in ((0.25, -1.0), (-0.25, 1.0)):  # palm at +-x, the approach pointing at the object
        T = torch.eye(4, dtype=torch.float64)
        # a rotation about y by -+90 deg: the approach (palm +z) is (sign, 0, 0)
        T[:3, :3] = torch.tensor([[0.0, 0.0, sign], [0.0, 1.0, 0.0], [-sign, 0.0, 0.0]], dtype=torch.float64)
        T[0, 3], T[2, 3] = x, 0.2
        side.append(T)
    T = torch.stack(side)
    kw = dict(table_z=0.0, object_center=np.array([0.0, 0.0, 0.1]), camera_position=np.array([0.6, 0.1, 0.5]))
    r = reachability(hand, T, q, q, **kw)
    assert r.table_clear.all()
    assert r.in_workspace.tolist() == [True, False]
    assert reachability(hand, T, q, q, cfg={"workspace": "any"}, **kw).reachable.all()
    top = _palm(0.4, approach_down=True, x=0.005)[None]
    assert reachability(hand, top, q[:1], q[:1], **kw).in_workspace.all()
    with pytest.raises(ValueError, match="workspace"):
        reachability(hand, T, q, q, cfg={"workspace": "left"}, **kw)


def test_execution_ranking_takes_only_reachable_rows():
    df = pd.DataFrame(
        {
            "epsilon": [0.30, 0.20, 0.10, 0.25],
            "penetration_depth_mm": [0.5, 0.5, 0.5, 5.0],
            "reachable": [False, True, True, True],
            "object": "o",
        }
    )
    score = ranking_score(df, "execution")
    assert score.isna().tolist() == [True, False, False, True]
    best = top_k(df, 1, ["object"], "execution")
    assert best["epsilon"].tolist() == [0.20]  # not the unreachable 0.30, nor the deep 0.25
    # without the column every depth-admissible row competes (the evaluation's tables)
    assert top_k(df.drop(columns="reachable"), 1, ["object"], "execution")["epsilon"].tolist() == [0.30]


@pytest.mark.parametrize("engine", ["pybullet", "mujoco"])
def test_a_top_grasp_on_a_box_on_the_table_holds(engine):
    """A 16 cm box standing on the table, the hand from above across its 6 cm side: held through the
    lift and the rotation, in both engines; the box was resting on the table (the object's frame is
    placed by T_world_object, gravity along world -z)."""
    pytest.importorskip("pybullet")
    if engine == "mujoco":
        pytest.importorskip("mujoco")
    from fingan.sim import HandSpec, SimObject, Table, simulate_grasp

    spec = HandSpec.from_cfg("bh280")
    box = SimObject.from_mesh(trimesh.creation.box((0.08, 0.06, 0.16)), name="tall_box")
    T_wo = np.eye(4)
    T_wo[2, 3] = 0.08  # resting on the table top (z = 0)
    T_wp = _palm(0.16 + 0.002 + PALM_Z, approach_down=True).numpy()
    T_op = np.linalg.inv(T_wo) @ T_wp
    r = matrix_to_axis_angle(torch.as_tensor(T_op[None, :3, :3]))[0].numpy()
    s = fast(engine=engine)
    res = simulate_grasp(spec, box, T_op[:3, 3], r, [0.0] * 7, s, T_world_object=T_wo, table=Table())
    assert res.success, res
    assert res.translation < 0.02


def test_a_guarded_move_executes_a_grasp_planned_on_too_small_a_shape(hand):
    """A grasp planned on a completion 12 mm short of the true box: executed as planned, the palm
    starts 12 mm inside the box (invalid_grasp); after the guarded move it stops at the box's top,
    the fingers (planned closed through the box) stop before their first contact, and it holds."""
    pytest.importorskip("pybullet")
    from fingan.grasp.approach import fingers_to_first_contact, guarded_approach
    from fingan.objects import build_object
    from fingan.sim import HandSpec, SimObject, Table, simulate_grasp

    mesh = trimesh.creation.box((0.08, 0.06, 0.16))
    true_box = build_object(mesh.vertices, mesh.faces, name="tall_box", dataset="test", cache=False)
    T_wo = np.eye(4)
    T_wo[2, 3] = 0.08  # resting on the table top (z = 0)
    T_op = np.linalg.inv(T_wo) @ _palm(0.16 - 0.012 + PALM_Z, approach_down=True).numpy()
    q_plan = torch.tensor([[0.0, 1.3, 1.3, 1.3, 0.8, 0.8, 0.8]], dtype=torch.float64)
    stop = guarded_approach(hand, true_box.sdf, torch.as_tensor(T_op)[None], q_plan, 0.1)
    assert bool(stop.hit[0]) and abs(float(stop.short[0]) - 0.012) < 1e-3
    q_exec = fingers_to_first_contact(hand, true_box.sdf, stop.pose, hand.open_fingers(q_plan), q_plan)
    assert (q_exec[0, 1:4] < 1.3).all()  # each finger met the box before its planned closure
    s = fast()
    spec, box = HandSpec.from_cfg("bh280"), SimObject.from_grasp_object(true_box)

    def run(T, q):
        r = matrix_to_axis_angle(torch.as_tensor(T[None, :3, :3]))[0].numpy()
        return simulate_grasp(spec, box, T[:3, 3], r, q, s, T_world_object=T_wo, table=Table())

    planned = run(T_op, q_plan[0].numpy())
    assert planned.reason == "invalid_grasp", planned
    guarded = run(stop.pose[0].numpy(), q_exec[0].numpy())
    assert guarded.success, guarded


def test_the_pick_node_is_the_schema_defaults():
    """conf/pick.yaml shows the values the command runs with; they must be the typed schema's, or a
    changed default in one place silently does nothing."""
    import dataclasses

    from omegaconf import OmegaConf

    from fingan.schemas import PickConfig

    cfg = compose("pick")
    assert OmegaConf.to_container(cfg.pick, resolve=True) == dataclasses.asdict(PickConfig())


def test_the_crop_puts_the_object_on_the_optical_axis():
    """The network's view: the crop is square, centred on the object's projection, the object's
    silhouette fills about `fill` of it, and the turned camera looks straight at the object centre."""
    from fingan.evaluation.pick import object_crop
    from fingan.perception import render_scene

    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    view = render_scene(mesh, {"width": 424, "height": 240, "noise": {"model": "none"}}, seed=3)
    centre = view.mesh_world.bounds.mean(axis=0)
    crop = object_crop(view, view.mask, centre, 0.04, fill=0.85)
    S = crop["rgb"].shape[0]
    assert crop["rgb"].shape == (S, S, 3) and crop["mask"].shape == (S, S)
    ys, xs = np.nonzero(crop["mask"])
    assert abs(xs.mean() - (S - 1) / 2) < 2.5 and abs(ys.mean() - (S - 1) / 2) < 2.5
    width = xs.max() - xs.min() + 1
    assert 0.75 < width / S < 0.95  # 2 r / (2 r / 0.85) = 0.85 of the side
    T = crop["T_world_camera"]
    c_cam = np.linalg.inv(T) @ np.r_[centre, 1.0]
    assert np.allclose(c_cam[:2], 0.0, atol=1e-9) and c_cam[2] > 0
    assert np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)


def test_pick_command_end_to_end_on_a_primitive(tmp_path):
    """`python -m fingan.pick` in process on one primitive box (tiny profile, the planner at a small
    budget): one row per shape and method with every stage timed, the table, the figure, run.json;
    the same command again reuses the finished object; an unknown shape is refused by name."""
    pytest.importorskip("pybullet")
    from fingan.evaluation.pick import PICK_COLUMNS, run_pick

    over = [
        "profile=tiny",
        "dataset=primitives",
        "dataset.size_range=[0.1,0.12]",
        "split=null",
        "names=[box_03]",
        "tracking=none",
        "progress=false",
        "pick.methods=[annealing]",
        "pick.shapes=[mirror,true_mesh]",
        "pick.grasps=16",
        "baseline.steps=31000",
        "baseline.n_chains=32",
        "camera.width=424",
        "camera.height=240",
        "sim.collision=hull",
        f"output_dir={tmp_path}",
    ]
    res = run_pick(compose("pick", over))
    df = res["table"]
    assert list(df.columns) == PICK_COLUMNS
    assert df[["shape", "method"]].values.tolist() == [["mirror", "annealing"], ["true_mesh", "annealing"]]
    assert df["error"].isna().all(), df["error"].tolist()
    assert (df["n_grasps"] == 16).all() and (df["n_reachable"] <= df["n_grasps"]).all()
    assert (df["n_admissible"] <= df["n_reachable"]).all()
    for col in ("render_s", "segment_s", "build_s", "grasp_s", "reach_s"):
        assert (df[col] > 0).all(), col
    assert df.loc[df["shape"] == "mirror", "complete_s"].gt(0).all()
    assert df.loc[df["shape"] == "mirror", "shape_iou"].between(0.3, 1.0).all()
    assert (df["mask_iou"] > 0.85).all()
    chose = df["pose_t"].notna()
    # a chosen grasp cleared the table and kept the depth limit; the others are no_grasp
    clearance = 1000.0 * float(compose("pick", over).pick.reach.table_clearance)
    assert (df.loc[chose, "min_height_mm"] >= clearance - 1e-6).all()
    assert (df.loc[chose, "penetration_depth_mm"] <= 2.0).all()
    assert set(df.loc[~chose, "sim_reason"]) <= {"no_grasp"}
    # the chosen grasps were fitted above the table: a backoff from the configured list
    assert df.loc[chose, "backoff_mm"].isin([0, 10, 20, 30, 40, 50, 60, 80, 100]).all()
    assert df.loc[chose, "sim_reason"].notna().all() and df.loc[chose, "sim_s"].gt(0).all()
    # executed after a guarded move: how far short of the plan the open hand met the true box
    assert df.loc[chose, "approach_short_mm"].between(0.0, 100.0).all()
    for name in ("pick.parquet", "pick.csv", "pick_table.md", "pick_table.tex", "run.json"):
        assert (tmp_path / name).is_file(), name
    text = (tmp_path / "pick_table.md").read_text()
    assert "best reachable grasp" in text and "penetration depth ≤ 2 mm" in text
    assert "fitted above the table" in text and "| table fit time (s) |" in text
    assert "after a guarded move" in text
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["metrics"]["rows"] == 2 and run["metrics"]["errors"] == 0
    # again: the finished object is reused, not picked again
    import fingan.evaluation.pick as pick_mod

    calls = []
    real = pick_mod.pick_object
    pick_mod.pick_object = lambda *a, **k: calls.append(a[0].name) or real(*a, **k)
    try:
        again = run_pick(compose("pick", over))["table"]
    finally:
        pick_mod.pick_object = real
    assert calls == []
    arrays = ["pose_t", "pose_r", "q"]
    pd.testing.assert_frame_equal(  # (parquet reads strings back as StringDtype, lists as arrays)
        again.drop(columns=arrays).astype(object), df.drop(columns=arrays).astype(object)
    )
    for col in arrays:
        for a, b in zip(again[col], df[col]):
            assert (a is None and b is None) or np.allclose(a, b)
    with pytest.raises(ValueError, match="pick.shapes"):
        run_pick(compose("pick", [*over, "pick.shapes=[crystal_ball]"]))
    with pytest.raises(ValueError, match="pick.execution"):
        run_pick(compose("pick", [*over, "pick.execution=teleport"]))
    # the report stage joins pick runs into a report of their own
    from fingan.report.build import run_report

    rep = tmp_path / "report"
    run_report(
        compose(
            "report",
            [f"report.pick_inputs=[{tmp_path}]", f"report.out_dir={rep}", f"output_dir={tmp_path / 'r'}"],
        )
    )
    readme = (rep / "README.md").read_text()
    assert "pick_table.md" in readme and "best reachable grasp" in readme
    assert pd.read_csv(rep / "pick.csv")["object"].tolist() == ["box_03", "box_03"]
    with pytest.raises(ValueError, match="pick report of its own"):
        run_report(compose("report", [f"report.pick_inputs=[{tmp_path}]", f"report.inputs=[{tmp_path}]"]))


def test_workspace_rotations_come_from_above_on_the_cameras_side(hand):
    """The pick test's starting approaches: uniform rotations kept only where the approach is within
    the tilt limit of straight down and does not come from beyond the object (seen from the camera)."""
    from fingan.evaluation.reachability import workspace_rotations

    cam, centre = np.array([0.5, 0.0, 0.4]), np.zeros(3)

    def draw():
        return workspace_rotations(
            hand,
            500,
            torch.Generator().manual_seed(0),
            camera_position=cam,
            object_center=centre,
            cfg={"sample_max_tilt_deg": 60.0},
            dtype=torch.float64,
        )

    R = draw()
    assert R.shape == (500, 3, 3)
    assert torch.allclose(
        R.transpose(1, 2) @ R, torch.eye(3, dtype=torch.float64).expand(500, 3, 3), atol=1e-9
    )
    a = R @ hand.approach_local.double()
    assert (-a[:, 2] >= np.cos(np.radians(60.0)) - 1e-9).all()
    steep = -a[:, 2] >= np.cos(np.radians(15.0))
    # the palm, behind the approach, lies on the camera's (+x) side: the approach points to -x
    assert ((a[:, 0] <= 1e-9) | steep).all()
    # and the cone is filled, not a single direction: both signs of y, tilts up to the limit
    assert (a[:, 1] > 0.3).any() and (a[:, 1] < -0.3).any() and (-a[:, 2] < 0.6).any()
    assert torch.equal(R, draw())  # seeded: the same rotations again


def _box_on_table(side: float = 0.06):
    from fingan.objects.core import build_object

    m = trimesh.creation.box(extents=[side, side, side])
    m.apply_translation([0.0, 0.0, side / 2])
    return build_object(m.vertices, m.faces, name="box", cache=False, units="m", mass=0.2)


def test_table_field_is_the_nearer_of_the_object_and_the_table():
    """Distance and gradient of TableField: the object's SDF where it is nearer, the height above
    the plane (gradient = up) where the table is."""
    from fingan.grasp import TableField

    box = _box_on_table()
    field = TableField(box.sdf, (0.0, 0.0, 2.0), 0.01)  # `up` need not be unit
    p = torch.tensor([[0.0, 0.0, 0.08], [0.2, 0.0, 0.03], [0.2, 0.0, -0.02]], dtype=torch.float32)
    d_obj, _ = box.sdf.query(p)
    d, g = field.query(p)
    assert d[0] == pytest.approx(float(d_obj[0]), abs=1e-6)  # 2 cm above the box, 7 cm above the plane
    assert d[1] == pytest.approx(0.02, abs=1e-6) and d[2] == pytest.approx(-0.03, abs=1e-6)
    assert torch.allclose(g[1:], torch.tensor([0.0, 0.0, 1.0]).expand(2, 3))
    assert torch.allclose(field.distance(p), d, atol=1e-6)


def test_fit_above_table_lifts_a_grasp_whose_fingers_go_under_the_table(hand):
    """A top grasp on a 6 cm box resting on the table, palm 2 mm over its top: closed against the
    object alone, the fingers sweep through the table, so the robot cannot execute it. The fit keeps
    its rotation and spread, slides it back along the approach, and closes the open fingers against
    object and table: reachable, force-closure, within the depth limit. The kept fit is the one a
    brute-force pass over the backoffs (each scored on its own) ranks first."""
    from fingan.evaluation.reachability import fit_above_table
    from fingan.grasp import TableField, evaluate_grasps
    from fingan.results import grasp_table

    box = _box_on_table()
    cfg = compose("pick")
    cam, centre = np.array([0.5, 0.0, 0.5]), np.array([0.0, 0.0, 0.03])
    T = torch.stack([_palm(0.062 + PALM_Z, True), _palm(0.05 + PALM_Z, True, x=0.01)])
    q = torch.zeros(2, 7, dtype=torch.float64)
    q[1, 0] = 0.3  # a spread the fit must keep
    sampled = evaluate_grasps(hand, box, T, q, cfg.grasp)
    r0 = reachability(hand, T, sampled.q_closed, q, table_z=0.0, object_center=centre, camera_position=cam)
    assert not r0.table_clear.any()  # both sampled grasps go through the table

    rec, reach, backoff = fit_above_table(
        hand, box, T, q, table_z=0.0, camera_position=cam, grasp_cfg=cfg.grasp, cfg=cfg.pick.reach
    )
    backoffs = list(cfg.pick.reach.fit_backoffs)
    assert reach.reachable.all() and (reach.min_height_m >= cfg.pick.reach.table_clearance).all()
    assert (rec.epsilon > 0).all() and (rec.penetration_depth_mm <= 2.0).all()
    approach = hand.approach_direction(T)
    for i in range(2):
        assert float(backoff[i]) in backoffs
        assert torch.allclose(rec.pose[i, :3, :3], T[i, :3, :3])
        assert torch.allclose(rec.pose[i, :3, 3], T[i, :3, 3] - float(backoff[i]) * approach[i], atol=1e-9)
        assert float(rec.q_closed[i, 0]) == pytest.approx(float(q[i, 0]))  # the spread kept
        assert torch.equal(rec.q[i], hand.open_fingers(q[i : i + 1])[0])  # pre-shape: the open hand

    # brute force: each backoff on its own, ranked as the fit ranks (score, reachable, smaller backoff)
    table = TableField(box.sdf, (0.0, 0.0, 1.0), cfg.pick.reach.table_clearance + 1e-3)
    best: list[tuple] = [(-np.inf, False, 0.0)] * 2
    for b in backoffs:
        Tb = T.clone()
        Tb[:, :3, 3] -= b * approach
        qo = hand.open_fingers(q)
        rb = evaluate_grasps(hand, box, Tb, qo, cfg.grasp, close_field=table)
        ok = reachability(hand, Tb, rb.q_closed, qo, table_z=0.0, object_center=centre, camera_position=cam)
        s = ranking_score(grasp_table(rb, reachable=ok.reachable), "execution").fillna(-np.inf).to_numpy()
        for i in range(2):
            if (s[i], bool(ok.reachable[i])) > best[i][:2]:
                best[i] = (s[i], bool(ok.reachable[i]), b)
    assert [b for _, _, b in best] == [float(x) for x in backoff]


def test_fit_above_table_refuses_bad_backoffs(hand):
    from fingan.evaluation.reachability import fit_above_table

    box, cfg = _box_on_table(), compose("pick")
    T, q = _palm(0.2, True)[None], torch.zeros(1, 7, dtype=torch.float64)
    for bad in ([], [0.0, -0.01]):
        with pytest.raises(ValueError, match="fit_backoffs"):
            fit_above_table(
                hand,
                box,
                T,
                q,
                table_z=0.0,
                camera_position=None,
                grasp_cfg=cfg.grasp,
                cfg={"fit_backoffs": bad, "workspace": "any"},
            )
