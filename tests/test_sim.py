"""Physics check (fingan.sim): scene frames, the BH8-280 close command, both protocols, outcome
reasons, determinism, the VHACD cache and the grasps.parquet round trip.

Grasps are built by hand on a box 8 x 6 x 6 cm (6 cm between the opposing fingers): the palm frame's
+z is the approach, finger 3 sits at -y, fingers 1 and 2 at +y, so with the identity rotation and the
palm 2 mm below the box's -z face the three fingers wrap the box across y (a power grasp)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import trimesh

pytest.importorskip("pybullet")

from fingan.sim import (
    HandSpec,
    SimObject,
    SimSettings,
    simulate_grasp,
    simulate_table,  # noqa: E402
    success_table,
)
from fingan.sim.scene import GraspScene, rotation_between  # noqa: E402
from fingan.sim.protocols import grasp_matrix  # noqa: E402
from sim_settings import fast  # noqa: E402

HALF = 0.03  # box half-size along y and z
PALM_Z = 0.0795
FIRM_T = [0.0, 0.0, -(HALF + PALM_Z + 0.002)]  # palm surface 2 mm below the box
Q0 = [0.0] * 7


@pytest.fixture(scope="module")
def hand() -> HandSpec:
    return HandSpec.from_cfg("bh280")


@pytest.fixture(scope="module")
def box() -> SimObject:
    return SimObject.from_mesh(trimesh.creation.box((0.08, 2 * HALF, 2 * HALF)), name="box")


@pytest.fixture(scope="module")
def firm(hand, box):
    return simulate_grasp(hand, box, FIRM_T, [0, 0, 0], Q0, fast())


# ---- frames and settings -------------------------------------------------------------------------


def test_scene_frames_and_base_constraint(hand, box):
    """The palm and object frames read back as placed (PyBullet reports inertial frames, which sit
    elsewhere on both bodies), and the constraint carries the palm to a commanded pose."""
    off = trimesh.creation.box((0.05, 0.03, 0.02))
    off.apply_translation([0.02, -0.01, 0.03])  # COM away from the object origin
    obj = SimObject.from_mesh(off, name="off")
    assert np.allclose(obj.center_of_mass, [0.02, -0.01, 0.03])
    rng = np.random.default_rng(0)
    T_wo = grasp_matrix(rng.normal(size=3) * 0.1, rng.normal(size=3))
    T_wp = grasp_matrix([0.3, 0.2, 0.1], rng.normal(size=3))
    sc = GraspScene(hand, obj, SimSettings(collision="hull"), T_wo, T_wp, np.zeros(7))
    assert np.allclose(sc.object_pose(), T_wo, atol=1e-6)
    assert np.allclose(sc.palm_pose(), T_wp, atol=1e-6)
    # The object's collision geometry sits in the object frame: a ray along world -z through the
    # box centre meets its top face 1 cm above the centre.
    centre = T_wo[:3, :3] @ np.array([0.02, -0.01, 0.03]) + T_wo[:3, 3]
    top = T_wo[:3, :3] @ np.array([0.0, 0.0, 1.0])
    sc.p.performCollisionDetection(physicsClientId=sc.cid)  # fills the broadphase the ray uses
    hit = sc.p.rayTest((centre + 0.2 * top).tolist(), centre.tolist(), physicsClientId=sc.cid)[0]
    assert hit[0] == sc.body
    assert abs(np.dot(np.asarray(hit[3]) - centre, top) - 0.01) < 2e-3
    # Zero gravity, no contact: the palm follows the constraint (made at construction) to a new target.
    target = grasp_matrix([0.35, 0.15, 0.12], [0.0, 0.3, 0.0])
    sc.move_palm(target)
    for _ in range(240):
        sc.step()
    got = sc.palm_pose()
    assert np.linalg.norm(got[:3, 3] - target[:3, 3]) < 2e-3
    assert np.allclose(got[:3, :3], target[:3, :3], atol=1e-2)


def test_rotation_between_is_minimal_and_handles_opposites():
    for a, b in [([0, 0, 1], [0, 0, -1]), ([1, 0, 0], [0, 1, 0]), ([0.3, -0.2, 0.9], [0, 0, -1])]:
        a, b = np.asarray(a, float) / np.linalg.norm(a), np.asarray(b, float) / np.linalg.norm(b)
        R = rotation_between(a, b)
        assert np.allclose(R @ a, b, atol=1e-9)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0


def test_settings_from_cfg_and_errors():
    from fingan.runtime import compose

    cfg = compose("simulate", ["input=x", "sim=disturbance", "sim.hand.proximal_force=1.5"])
    s = SimSettings.from_cfg(cfg.sim)
    assert s.protocol == "disturbance" and s.hand.proximal_force == 1.5
    assert s.friction == 0.5 and math.isclose(s.time_step, 1 / 1000) and s.solver_iterations == 100
    assert s.engine == "pybullet" and s.disturbance.max_translation == 0.05
    assert math.isclose(s.disturbance.max_rotation, math.radians(15))
    # The dataclass is the one source of defaults: the YAML composes to the same values.
    assert s == SimSettings(
        protocol="disturbance", hand={**SimSettings().hand.__dict__, "proximal_force": 1.5}
    )
    with pytest.raises(ValueError, match="unknown sim settings"):
        SimSettings.from_cfg({"protocl": "lift_rotate"})
    with pytest.raises(ValueError, match="sim.protocol"):
        SimSettings(protocol="shake")
    with pytest.raises(ValueError, match="sim.engine"):
        SimSettings(engine="havok")
    with pytest.raises(ValueError, match="rotate_axis"):
        SimSettings(rotate_axis=[0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="sim.hull_tolerance"):
        SimSettings(hull_tolerance=-0.001)
    with pytest.raises(ValueError, match="sim.contact_breaking_threshold"):
        SimSettings(contact_breaking_threshold=0.0)


def test_make_scene_is_a_sim_scene_and_names_unknown_engines(hand, box):
    from fingan.sim.engine import SimScene, make_scene

    sc = make_scene(hand, box, SimSettings(collision="hull"), np.eye(4), grasp_matrix(FIRM_T, [0, 0, 0]), Q0)
    assert isinstance(sc, SimScene) and isinstance(sc, GraspScene)
    sc.step()
    assert sc.contact_links() <= {"bh_palm"} and sc.penetration() < 1e-3
    s = SimSettings(collision="hull")
    s.engine = "havok"  # past validation: the factory itself must refuse it
    with pytest.raises(ValueError, match="no scene for this engine"):
        make_scene(hand, box, s, np.eye(4), np.eye(4), Q0)


# ---- outcomes ---------------------------------------------------------------------------------------


def test_firm_power_grasp_succeeds(firm, box):
    assert firm.success and firm.reason == "success", firm
    assert firm.n_contact_links >= 3  # palm and fingers
    assert firm.translation < 0.02 and firm.rotation < 0.3
    assert math.isclose(firm.mass, box.volume * 500.0)
    q = np.asarray(firm.final_q)
    # Each finger's proximal joint stopped on the box (latched), well short of its 2.44 rad limit ...
    assert np.all((q[1:4] > 0.5) & (q[1:4] < 2.3))
    assert firm.penetration < 1e-3
    assert firm.collision == "hull"  # which geometry the object had (sim.collision=hull here)
    # ... and squeezes it: 3 fingers x ~15 N at the tips, more on links nearer the joints, the palm
    # pushing back as hard: tens to a few hundred newtons in all.
    assert 30.0 < firm.squeeze_force < 600.0


def test_grasp_beside_object_is_close_failed(hand, box):
    t = [FIRM_T[0] + 0.15, FIRM_T[1], FIRM_T[2]]
    res = simulate_grasp(hand, box, t, [0, 0, 0], Q0, fast(close_time=2.5))
    assert not res.success and res.reason == "close_failed", res
    assert res.n_contact_links == 0 and "0 of 3 fingers" in res.detail
    # With nothing to latch on, each proximal closed to its limit, then its distal to its limit.
    q = np.asarray(res.final_q)
    assert np.all(q[1:4] > 2.4 - 0.05) and np.all(q[4:7] > 0.84 - 0.05)


def test_closing_starts_from_the_scored_q_and_latches_on_contact(hand, box):
    """Scored q with the fingers already near the box: closing from q - backoff latches where the
    fingers touch (the scored grasp is the one executed), not at the joint limits.

    `min_contact_links` beyond the hand's links ends each run right after closing (close_failed), so
    `final_q` is the latched q itself, not the q after the squeeze and the loads moved the fingers."""
    latch = fast(min_contact_links=99)
    first = simulate_grasp(hand, box, FIRM_T, [0, 0, 0], Q0, latch)
    assert first.reason == "close_failed" and first.n_contact_links >= 3, first
    q_contact = np.asarray(first.final_q)
    assert np.all((q_contact[1:4] > 0.5) & (q_contact[1:4] < 2.3)), q_contact  # on the box
    q_scored = np.concatenate([[0.0], q_contact[1:4] - 0.05, q_contact[4:7] - 0.05])
    again = simulate_grasp(hand, box, FIRM_T, [0, 0, 0], q_scored, latch)
    assert again.steps < first.steps  # it started 0.05 rad from contact, not from open
    # Each proximal latches on the box again, near where it touched before: it needs a little more
    # travel (~0.03 rad) since its distal, coupled at 0.344 x its speed, starts less closed.
    assert again.n_contact_links >= 3, again
    assert np.allclose(again.final_q[1:4], q_contact[1:4], atol=0.06), (again.final_q, q_contact)
    res = simulate_grasp(hand, box, FIRM_T, [0, 0, 0], q_scored, fast())
    assert res.success, res


def _cup(outer: float = 0.04, wall: float = 0.004, height: float = 0.1) -> trimesh.Trimesh:
    """A thin-walled cup open at the top: a cylinder minus a smaller one shifted up by the floor."""
    body = trimesh.creation.cylinder(radius=outer, height=height, sections=48)
    hole = trimesh.creation.cylinder(radius=outer - wall, height=height, sections=48)
    hole.apply_translation([0, 0, wall])
    return body.difference(hole)


def test_palm_inside_a_thin_walled_cup_is_invalid_grasp(hand, tmp_path):
    """The palm 10 mm through the 4 mm wall of a cup: the volume of hand inside the cup is small (the
    wall is thin), the depth is not: the engine reads >= ~1 cm on the decomposed cup."""
    cup = _cup()
    assert cup.is_volume and cup.volume < 0.25 * math.pi * 0.04**2 * 0.1  # mostly hollow
    obj = SimObject.from_mesh(cup, name="cup")
    # Approach (palm +z) along -x onto the cup's side; palm surface 10 mm inside the outer wall.
    t = [0.04 + PALM_Z - 0.010, 0.0, 0.0]
    r = [0.0, -math.pi / 2, 0.0]
    s = fast(collision="vhacd", vhacd_resolution=50000, vhacd_max_hulls=16, cache_dir=str(tmp_path))
    res = simulate_grasp(hand, obj, t, r, Q0, s)
    assert res.reason == "invalid_grasp" and not res.success and res.steps == 0, res
    assert res.penetration > 0.008 and "limit 4.0 mm" in res.detail
    # The same palm 10 mm further out touches nothing: a valid grasp (that closes on the wall).
    t_out = [0.04 + PALM_Z + 0.001, 0.0, 0.0]
    ok = simulate_grasp(hand, obj, t_out, r, Q0, s)
    assert ok.reason != "invalid_grasp" and ok.penetration < s.invalid_depth, ok


def test_weak_pinch_of_a_heavy_cylinder_slips_under_load(hand):
    """A 1.2 kg cylinder pinched 4 cm out by the fingertips at a quarter of the rated torques: closing
    and squeezing keep it (no close_failed, no expulsion with gravity off); it slips once loaded."""
    cyl = trimesh.creation.cylinder(radius=0.02, height=0.12, sections=32)
    cyl.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0]))  # axis along x
    obj = SimObject.from_mesh(cyl, name="cyl")
    t = [0.0, 0.0, -(0.02 + PALM_Z + 0.04)]
    s = fast(density=8000.0, hand={"proximal_force": 0.4, "distal_force": 0.2})
    res = simulate_grasp(hand, obj, t, [0, 0, 0], Q0, s)
    assert res.mass > 1.0
    assert res.reason == "slip_under_load" and not res.success, res
    # The same pinch at the rated torques on a light cylinder is not lost to the load.
    light = simulate_grasp(hand, obj, t, [0, 0, 0], Q0, fast(density=200.0))
    assert light.reason != "slip_under_load", light


def test_bad_input_is_an_error_outcome_not_an_exception(hand, box):
    res = simulate_grasp(hand, box, [np.nan, 0, 0], [0, 0, 0], Q0, fast())
    assert res.reason == "error" and "finite" in res.detail
    res = simulate_grasp(hand, box, FIRM_T, [0, 0, 0], [0.0] * 5, fast())
    assert res.reason == "error" and "7" in res.detail


def test_joints_outside_the_limits_are_an_error_not_clipped(hand, box):
    """q = -1 used to be clipped to 0 silently (and then succeed); beyond 1e-6 rad it is a row error."""
    from fingan.sim.protocols import JOINT_LIMIT_TOLERANCE, within_joint_limits

    res = simulate_grasp(hand, box, FIRM_T, [0, 0, 0], [-1.0] * 7, fast())
    assert not res.success and res.reason == "error" and res.steps == 0
    assert "outside the hand's limits" in res.detail and "spread = -1 not in [0, 3.14159] rad" in res.detail
    res = simulate_grasp(hand, box, FIRM_T, [0, 0, 0], [0, 2.5, 0, 0, 0, 0, 0], fast())
    assert (
        res.reason == "error" and "prox1 = 2.5 not in [0, 2.44]" in res.detail and "spread" not in res.detail
    )
    # float32 round-off at a limit is not a violation: clipped onto the limit.
    q = np.array([-0.5 * JOINT_LIMIT_TOLERANCE, 2.44 + 0.5 * JOINT_LIMIT_TOLERANCE, 0, 0, 0, 0, 0.84])
    assert np.array_equal(within_joint_limits(hand, q), [0, 2.44, 0, 0, 0, 0, 0.84])
    with pytest.raises(ValueError, match="dist3"):
        within_joint_limits(hand, np.array([0, 0, 0, 0, 0, 0, 0.84 + 2 * JOINT_LIMIT_TOLERANCE]))


def test_disturbance_protocol(hand, box, firm):
    res = simulate_grasp(hand, box, FIRM_T, [0, 0, 0], Q0, fast(protocol="disturbance"))
    assert res.protocol == "disturbance" and len(res.resisted) == 6
    assert res.success and res.reason == "success" and all(res.resisted), res
    assert res.translation < 0.05 and res.rotation < math.radians(15)
    # k scales the push: m g x k, the same squeezed state for every direction.
    assert math.isclose(res.mass, box.volume * 500.0)


def test_gravity_direction_modes_agree_on_a_firm_grasp(hand, box):
    """object_z hangs the same box with gravity across the palm instead of along the approach."""
    res = simulate_grasp(hand, box, FIRM_T, [0, 0, 0], Q0, fast(gravity_direction="object_z"))
    assert res.success, res


# ---- determinism, tables --------------------------------------------------------------------------------


def _grasp_table(n_side: int = 1) -> pd.DataFrame:
    rows = [
        dict(
            method="hand",
            dataset="toy",
            object="box",
            view=0,
            rank=0,
            pose_t=FIRM_T,
            pose_r=[0.0, 0, 0],
            q=Q0,
        )
    ]
    for k in range(n_side):
        rows.append(
            dict(
                method="hand",
                dataset="toy",
                object="box",
                view=0,
                rank=k + 1,
                pose_t=[0.15 + 0.01 * k, 0.0, FIRM_T[2]],
                pose_r=[0.0, 0, 0],
                q=Q0,
            )
        )
    rows.append(
        dict(
            method="hand",
            dataset="toy",
            object="ghost",
            view=0,
            rank=0,
            pose_t=FIRM_T,
            pose_r=[0.0, 0, 0],
            q=Q0,
        )
    )
    return pd.DataFrame(rows)


def _outcomes(df: pd.DataFrame) -> pd.DataFrame:
    cols = ["sim_success", "sim_reason", "sim_steps", "sim_translation", "sim_rotation", "sim_contact_links"]
    return df[cols]


def test_same_seed_same_outcomes_and_batch_independent(hand, box, firm):
    """Same seed twice (with a seeded pose jitter): identical outcomes row by row. Without jitter, a
    grasp's outcome is the same alone, first or last in a batch (the scene is reset per grasp)."""
    s = fast(jitter_translation=0.002, jitter_rotation=0.02)
    df = _grasp_table()
    objects = {"box": box, "ghost": "object 'ghost' could not be loaded: test"}
    a = simulate_table(df, objects, hand, s, seed=3)
    b = simulate_table(df, objects, hand, s, seed=3)
    pd.testing.assert_frame_equal(_outcomes(a), _outcomes(b))
    assert (a.loc[0, "sim_translation"], a.loc[0, "sim_reason"]) != (
        firm.translation,
        firm.reason,
    )  # jitter acts
    assert list(a["sim_reason"])[1:] == ["close_failed", "error"]
    assert list(a["sim_error"]) == [False, False, True]
    assert "could not be loaded" in a.loc[2, "sim_detail"]
    rev = simulate_table(df.iloc[::-1], objects, hand, fast(), seed=3)  # firm grasp simulated last
    assert list(rev["sim_reason"]) == ["error", "close_failed", "success"]
    assert rev.loc[2, "sim_translation"] == firm.translation and rev.loc[2, "sim_steps"] == firm.steps


def test_serial_and_parallel_give_identical_rows(hand, box):
    """Same seed, n_jobs=1 and n_jobs=2 (two worker processes, chunks of one grasp): identical outcomes."""
    s = fast(jitter_translation=0.002, jitter_rotation=0.02)
    df = _grasp_table(n_side=2)
    objects = {"box": box, "ghost": "object 'ghost' could not be loaded: test"}
    a = simulate_table(df, objects, hand, s, seed=5, n_jobs=1)
    b = simulate_table(df, objects, hand, s, seed=5, n_jobs=2, chunk_size=1)
    pd.testing.assert_frame_equal(_outcomes(a), _outcomes(b))
    assert list(a["sim_reason"])[1:] == ["close_failed", "close_failed", "error"]


def _convergence_grasps() -> list[tuple[SimObject, list[float], list[float], list[float]]]:
    """A fixed set of hand-made grasps on `fingan.objects.primitives` shapes: power grasps at several
    standoffs and spreads, grasps beside, fingertip grasps; outcomes that should not hinge on the step."""
    from fingan.objects.primitives import primitive_mesh, primitive_specs

    specs = {sp.name: sp for sp in primitive_specs({"box": 2, "cylinder": 2, "sphere": 1}, seed=0)}
    out = []
    for name in ("box_00", "box_01", "cylinder_00", "cylinder_01", "sphere_00"):
        mesh = primitive_mesh(specs[name])
        mesh.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [0, 1, 0]))  # long axis x
        obj = SimObject.from_mesh(mesh, name=name)
        lo = float(mesh.bounds[0, 2])  # palm below the -z face
        for back, spread, side in (
            (0.002, 0.0, 0.0),
            (0.03, 0.0, 0.0),
            (0.002, 1.0, 0.0),
            (0.002, 0.0, 0.15),
        ):
            out.append((obj, [side, 0.0, lo - PALM_Z - back], [0.0, 0.0, 0.0], [spread] + [0.0] * 6))
    return out


def test_halving_the_time_step_changes_at_most_5_percent_of_outcomes(hand):
    """Convergence: 1/1000 s (the default) against 1/2000 s on 20 fixed grasps, every phase of the
    protocol run, the loaded ones shortened (lift, turns and hold: the squeeze and the first load are
    where the step matters; ~45 s in all). Measured on 28 planner grasps of 6 YCB objects with the full
    phases: 1/2000 s changed 1 outcome of 28; 50 solver iterations instead of 100 changed 3 (so 100).
    On 86 stored top-1 grasps (planner and Multi-FinGAN on YCB, planner on EGAD), full phases: 1/2000 s
    flipped 5 successes (5.8%, 7 reasons); 1/500 s flipped 8 against 1/2000 s, 50 iterations 8: the
    coarser settings are further from the fine step, so neither replaces 1/1000 s x 100."""
    grasps = _convergence_grasps()
    outcomes = {}
    for dt in (1 / 1000, 1 / 2000):
        s = fast(time_step=dt, lift_time=0.2, rotate_time=0.2, hold_time=0.1)
        outcomes[dt] = [simulate_grasp(hand, o, t, r, q, s).reason for o, t, r, q in grasps]
    changed = sum(a != b for a, b in zip(outcomes[1 / 1000], outcomes[1 / 2000]))
    assert changed <= 0.05 * len(grasps), outcomes
    # The set is not trivial: it holds successes and failures.
    assert 0 < outcomes[1 / 1000].count("success") < len(grasps), outcomes


def test_success_table_wilson():
    from fingan.report.stats import wilson_interval

    df = pd.DataFrame(
        {
            "dataset": ["d"] * 5,
            "method": ["m"] * 4 + ["n"],
            "object": list("abcde"),
            "sim_protocol": ["lift_rotate"] * 5,
            "sim_success": [True, True, True, False, False],
            "sim_reason": ["success"] * 3 + ["close_failed", "slip_under_load"],
            "sim_time_s": [1.0] * 5,
        }
    )
    t = success_table(df).set_index("method")
    assert t.loc["m", "n"] == 4 and t.loc["m", "successes"] == 3 and t.loc["m", "rate"] == 0.75
    lo, hi = wilson_interval(3, 4)
    assert math.isclose(t.loc["m", "ci_low"], lo) and math.isclose(t.loc["m", "ci_high"], hi)
    assert t.loc["m", "failures"] == "close_failed:1" and t.loc["n", "rate"] == 0.0
    assert t.loc["m", "errors"] == 0


def test_success_table_leaves_error_rows_out_of_the_denominator():
    """2 of 3 simulated grasps succeed; 2 more rows errored (unknown object, joints out of range): 2/3, not
    2/5, and the errors are counted apart. Tables without sim_error (older files) go by sim_reason."""
    df = pd.DataFrame(
        {
            "dataset": ["d"] * 5,
            "method": ["m"] * 5,
            "object": list("abcde"),
            "sim_protocol": ["lift_rotate"] * 5,
            "sim_success": [True, True, False, False, False],
            "sim_error": [False, False, False, True, True],
            "sim_reason": ["success", "success", "close_failed", "error", "error"],
            "sim_time_s": [1.0, 1.0, 1.0, 0.0, 0.0],
        }
    )
    for frame in (df, df.drop(columns=["sim_error"])):
        t = success_table(frame).iloc[0]
        assert (t["n"], t["successes"], t["errors"], t["objects"]) == (3, 2, 2, 3)
        assert (
            t["rate"] == pytest.approx(2 / 3)
            and t["failures"] == "close_failed:1"
            and t["time_per_grasp_s"] == 1.0
        )
    only_errors = success_table(df.iloc[3:]).iloc[0]
    assert only_errors["n"] == 0 and only_errors["errors"] == 2 and math.isnan(only_errors["rate"])


def test_select_top_k():
    from fingan.sim import select_top_k

    df = pd.DataFrame(
        {
            "method": ["a"] * 4 + ["b"] * 2,
            "object": ["x", "x", "y", "x", "x", "x"],
            "rank": [2, 0, 5, -1, 1, 0],
            "epsilon": [0.1, 0.3, 0.2, 0.9, 0.5, 0.4],
        }
    )
    top = select_top_k(df, 1, "rank")  # the default ranks by epsilon (fingan.results)
    assert sorted(map(tuple, top[["method", "object", "rank"]].values.tolist())) == [
        ("a", "x", 0),
        ("a", "y", 5),
        ("b", "x", 0),
    ]
    assert select_top_k(df, 1, "epsilon").query("method == 'a' and object == 'x'")["rank"].item() == -1
    assert len(select_top_k(df, None)) == 6


# ---- VHACD cache -----------------------------------------------------------------------------------------


def test_vhacd_keeps_concavity_and_is_cached(tmp_path):
    import pybullet as p

    from fingan.sim import collision_file

    parts = [
        trimesh.creation.box((0.02, 0.1, 0.1)),
        trimesh.creation.box((0.02, 0.1, 0.1)),
        trimesh.creation.box((0.1, 0.1, 0.02)),
    ]
    parts[0].apply_translation((-0.04, 0, 0))
    parts[1].apply_translation((0.04, 0, 0))
    parts[2].apply_translation((0, 0, -0.06))
    u = SimObject.from_mesh(trimesh.util.concatenate(parts), name="u")  # a U: slot 6 cm wide
    vh = SimSettings(collision="vhacd", vhacd_resolution=20000, vhacd_max_hulls=8, cache_dir=str(tmp_path))
    f = collision_file(u, vh)
    mtime = f.stat().st_mtime_ns
    assert collision_file(u, vh) == f and f.stat().st_mtime_ns == mtime
    assert f.read_text().count("\no ") + f.read_text().startswith("o ") >= 2  # several convex parts
    assert list(tmp_path.glob("*.tmp")) == []
    # A ball dropped into the slot falls past the hull's top (0.05) to the slot floor (-0.05).
    cid = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        cs = p.createCollisionShape(p.GEOM_MESH, fileName=str(f), physicsClientId=cid)
        p.createMultiBody(0, cs, physicsClientId=cid)
        ball = p.createMultiBody(
            0.01,
            p.createCollisionShape(p.GEOM_SPHERE, radius=0.01, physicsClientId=cid),
            basePosition=[0, 0, 0.1],
            physicsClientId=cid,
        )
        for _ in range(360):
            p.stepSimulation(physicsClientId=cid)
        z = p.getBasePositionAndOrientation(ball, physicsClientId=cid)[0][2]
        assert z < 0.0
    finally:
        p.disconnect(physicsClientId=cid)


# ---- the command -----------------------------------------------------------------------------------------


def test_run_simulate_parquet_round_trip(tmp_path):
    """grasps.parquet in, the same rows plus sim_* columns out, success.csv and run.json beside them."""
    from fingan.runtime import compose
    from fingan.sim import OUTCOME_COLUMNS, run_simulate

    # primitives/box_00 is 9.1 x 6.2 x 4.3 cm: a power grasp across y from below its -z face.
    t_firm = [0.0, 0.0, -(0.0215 + PALM_Z + 0.002)]
    df = pd.DataFrame(
        [
            dict(
                method="m1",
                dataset="primitives",
                object="box_00",
                view=0,
                rank=0,
                pose_t=t_firm,
                pose_r=[0.0, 0, 0],
                q=Q0,
                epsilon=0.1,
            ),
            dict(
                method="m1",
                dataset="primitives",
                object="box_00",
                view=0,
                rank=1,
                pose_t=[0.2, 0.0, t_firm[2]],
                pose_r=[0.0, 0, 0],
                q=Q0,
                epsilon=0.0,
            ),
            dict(
                method="m1",
                dataset="other",
                object="box_00",
                view=0,
                rank=0,
                pose_t=t_firm,
                pose_r=[0.0, 0, 0],
                q=Q0,
                epsilon=0.1,
            ),
            # rows that cannot be simulated: joints out of range, an object the dataset does not have
            dict(
                method="m2",
                dataset="primitives",
                object="box_00",
                view=0,
                rank=0,
                pose_t=t_firm,
                pose_r=[0.0, 0, 0],
                q=[-1.0] * 7,
                epsilon=0.1,
            ),
            dict(
                method="m2",
                dataset="primitives",
                object="ghost",
                view=0,
                rank=0,
                pose_t=t_firm,
                pose_r=[0.0, 0, 0],
                q=Q0,
                epsilon=0.1,
            ),
        ]
    )
    src = tmp_path / "grasps.parquet"
    df.to_parquet(src, index=False)
    out = tmp_path / "out"
    cfg = compose(
        "simulate",
        [
            f"input={src}",
            "dataset=primitives",
            "dataset.sdf.pitch=0.01",
            "dataset.surface_samples=64",
            f"output_dir={out}",
            "progress=false",
            "sim.collision=hull",
            "sim.rotate_time=0.3",
            "sim.lift_time=0.3",
            "sim.hold_time=0.15",
            "top_k=2",
        ],
    )
    res = run_simulate(cfg)
    back = pd.read_parquet(out / "grasps_sim.parquet")
    assert len(back) == 4 and set(back["dataset"]) == {"primitives"}
    assert set(OUTCOME_COLUMNS) <= set(back.columns) and {"epsilon", "view", "rank", "q"} <= set(back.columns)
    assert back["sim_success"].dtype == bool and back["sim_resist_px"].isna().all()
    assert np.allclose(np.stack(back["pose_t"].to_numpy())[0], t_firm)
    assert list(back["sim_reason"]) == ["success", "close_failed", "error", "error"]
    # Errored rows stay in the output with their message ...
    assert list(back["sim_error"]) == [False, False, True, True]
    assert "outside the hand's limits" in back.loc[2, "sim_detail"] and "ghost" in back.loc[3, "sim_detail"]
    # ... and out of every denominator: m1 1/2, m2 nothing simulated, 2 errored rows.
    succ = pd.read_csv(out / "success.csv").set_index("method")
    assert succ.loc["m1", "n"] == 2 and succ.loc["m1", "successes"] == 1 and succ.loc["m1", "rate"] == 0.5
    assert succ.loc["m1", "errors"] == 0 and succ.loc["m2", "n"] == 0 and succ.loc["m2", "errors"] == 2
    m = res["metrics"]
    assert (out / "run.json").is_file() and (m["grasps"], m["simulated"], m["errors"]) == (4, 2, 2)
    assert m["success_rate"] == 0.5
    assert any("other datasets" in n for n in res["metrics"]["notes"])


def test_run_simulate_names_missing_columns(tmp_path):
    from fingan.runtime import compose
    from fingan.sim import run_simulate

    src = tmp_path / "grasps.parquet"
    pd.DataFrame([dict(method="m", dataset="primitives", pose_t=FIRM_T, pose_r=[0.0, 0, 0])]).to_parquet(src)
    cfg = compose("simulate", [f"input={src}", "dataset=primitives", f"output_dir={tmp_path / 'out'}"])
    with pytest.raises(ValueError, match=r"lacks columns \['object', 'q'\]") as err:
        run_simulate(cfg)
    assert str(src) in str(err.value)
