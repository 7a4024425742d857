"""Training and sampling end to end on a tiny synthetic dataset in the generated-dataset format
(tests/synthetic_dataset.py, written once per session by conftest's `synthetic_dataset` fixture)."""

from __future__ import annotations

import json
import os

os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

import numpy as np
import pytest
import torch

from synthetic_dataset import N_VIEWS, OBJECTS, VAL_VIEWS  # noqa: E402

from fingan.model import GRASP_CLASSES, NUM_CLASSES  # noqa: E402


@pytest.fixture(scope="module")
def dataset_root(synthetic_dataset):
    return synthetic_dataset


def _cfg(root, out, *extra):
    from fingan.runtime import compose

    return compose(
        "train",
        [
            "profile=tiny",
            "tracking=none",
            "dataset=primitives",
            f"data.root={root}",
            f"output_dir={out}",
            "progress=false",
            *extra,
        ],
    )


def test_reader_reads_the_format(dataset_root):
    from fingan.data import GraspDataset, resolve_dataset_root

    cfg = _cfg(dataset_root, dataset_root.parent / "unused")
    assert resolve_dataset_root(cfg) == dataset_root.resolve()
    d = GraspDataset(dataset_root, dataset_cfg=cfg.dataset)
    assert d.object_names == sorted(OBJECTS)
    assert len(d.rgb) == len(OBJECTS) * N_VIEWS and int(d.view_val.sum()) == len(OBJECTS) * VAL_VIEWS
    # the held-out views are the last ones of every object
    assert all(int(d.view_local[v]) == N_VIEWS - 1 for v in d.view_val.nonzero().squeeze(-1).tolist())
    assert d.grasp_pose.shape == (16, 4, 4) and d.feasible.shape == (2, NUM_CLASSES)


def test_camera_frame_round_trip(dataset_root):
    from fingan.model.sampling import grasp_to_camera, grasp_to_object
    from fingan.data import GraspDataset

    d = GraspDataset(dataset_root, dataset_cfg=_cfg(dataset_root, dataset_root.parent / "x").dataset)
    T_wc = d.T_world_camera[d.view_object[:1].repeat(4) * 0]  # four copies of view 0
    pose = d.grasp_pose[:4]
    t, r = grasp_to_camera(T_wc, pose)
    back = grasp_to_object(T_wc, t, r)
    assert torch.allclose(back, pose, atol=1e-5)
    # the camera sees the object in front of it (+z forward), so its centre has z > 0 there
    from fingan.model.sampling import center_in_camera

    assert float(center_in_camera(T_wc, d.center[:1].expand(4, 3))[0, 2]) > 0


def test_tiny_training_checkpoints_and_resumes_exactly(dataset_root, tmp_path):
    from fingan.model.checkpoint import load_checkpoint
    from fingan.model.training import run_train

    full = run_train(_cfg(dataset_root, tmp_path / "full"))
    ck_full = tmp_path / "full" / "checkpoints" / "last.pt"
    assert ck_full.is_file() and (tmp_path / "full" / "run.json").is_file()
    assert full["epoch"] == 2 and full["step"] == 2
    assert np.isfinite(full["gen/total"]) and "val/f1" in full and "val/epsilon_top2" in full
    job = json.loads((tmp_path / "full" / "job.json").read_text())
    assert job["status"] == "done"

    half = run_train(_cfg(dataset_root, tmp_path / "split", "train.epochs_per_run=1"))
    assert half["epoch"] == 1
    resumed = run_train(_cfg(dataset_root, tmp_path / "split", "resume=true"))
    assert resumed["epoch"] == 2 and resumed["step"] == 2

    a = torch.load(ck_full, weights_only=True)  # format 2: tensors and plain data only
    b = torch.load(tmp_path / "split" / "checkpoints" / "last.pt", weights_only=True)
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k
    assert torch.equal(a["v_cont"], b["v_cont"]) and int(a["v_cont"].sum()) > 0
    assert a["opt_g"]["state"].keys() == b["opt_g"]["state"].keys()
    for k in a["opt_g"]["state"]:
        assert torch.equal(a["opt_g"]["state"][k]["exp_avg"], b["opt_g"]["state"][k]["exp_avg"])
    assert torch.equal(a["rng"]["loop"], b["rng"]["loop"])
    model, ck = load_checkpoint(tmp_path / "full")
    assert ck["epoch"] == 2 and not model.training
    for k, v in model.state_dict().items():  # the loaded model is the saved one
        assert torch.equal(v, a["model"][k]), k


def _execution_top_k(tr, n: int = 16, k: int = 4) -> float:
    """Mean over the training views of the top-k epsilon under the execution ranking (missing
    admissible grasps count 0) of n sampled grasps per view, fixed seeds."""
    from fingan.model.sampling import sample_core
    from fingan.results import record_ranks

    d, out = tr.data, []
    for v in (~d.view_val).nonzero().squeeze(-1).tolist():
        views = {
            "rgb": d.rgb[v],
            "depth": d.depth[v],
            "mask": d.mask[v],
            "T_world_camera": d.T_world_camera[v],
        }
        rec = sample_core(
            tr.model,
            tr.hand,
            d.objects[int(d.view_object[v])],
            views,
            n,
            seed=v,
            grasp_cfg=tr.cfg.grasp,
            refine_cfg=tr.refine_cfg,
            t_init_mode=tr.tc.get("t_init"),
        )["record"]
        rank = record_ranks(rec, torch.zeros(len(rec), dtype=torch.long), "execution")
        out.append(float(rec.epsilon[(rank >= 0) & (rank < k)].sum()) / k)
    return float(np.mean(out))


def test_a_trained_tiny_model_beats_the_untrained_one_on_its_training_views(dataset_root, tmp_path):
    """A real learning test: the generator starts with the palm 12 cm from the centre (t_init=0.12:
    the untrained model's hand mostly reaches the object with its fingertips only) and must learn
    to bring the hand onto the object without penetrating it (the execution ranking drops grasps
    deeper than 2 mm). Seeds 0, 1, 2 gave 0.042 -> 0.060, 0.041 -> 0.052, 0.051 -> 0.061."""
    from fingan.model.training import Trainer

    overrides = [
        "val.every=0",
        "train.t_init=0.12",
        "train.epochs=30",
        "train.lr=1e-3",
        "train.batch_size=16",
        "loss.int_form=both",
        "loss.cont_form=softmin",
    ]
    tr = Trainer(_cfg(dataset_root, tmp_path / "run", *overrides), tmp_path / "run")
    before = _execution_top_k(tr)
    initial = {k: v.detach().clone() for k, v in tr.model.named_parameters()}
    tr.fit()
    assert tr.epoch == 30 and tr.step == 30
    after = _execution_top_k(tr)
    assert after > before + 0.005, (before, after)
    # the optimisers own every part of the model and only they moved it
    moved = {k for k, v in tr.model.named_parameters() if not torch.equal(v.detach(), initial[k])}
    for part in ("encoder", "classifier", "generator", "critic"):
        assert any(k.startswith(part + ".") for k in moved), part


def test_critic_real_joints_are_refined_like_the_generated_ones(dataset_root, tmp_path):
    from fingan.grasp import MultiObjectField
    from fingan.model.refinement import refine_fingers
    from fingan.model.training import Trainer

    tr = Trainer(_cfg(dataset_root, tmp_path / "q"), tmp_path / "q")
    tr.compute_q_real()
    d = tr.data
    ref = refine_fingers(
        tr.hand, MultiObjectField(d.grids, d.grasp_object), d.grasp_pose, d.grasp_q, tr.refine_cfg
    ).q_closed
    assert torch.equal(tr.q_real, ref)
    assert torch.equal(tr.q_real[:, 0], d.grasp_q[:, 0])  # the spread is kept
    assert not torch.equal(tr.q_real, d.grasp_q)  # the fingers are re-closed to the offset
    raw = Trainer(_cfg(dataset_root, tmp_path / "raw", "train.critic_real_q=raw"), tmp_path / "raw")
    raw.compute_q_real()
    assert torch.equal(raw.q_real, raw.data.grasp_q)


def test_sample_app_writes_table_and_picture(dataset_root, tmp_path, capsys):
    import pandas as pd

    from fingan.model.training import run_train
    from fingan.runtime import compose
    from fingan.sample import run_sample

    run_train(_cfg(dataset_root, tmp_path / "run", "val.every=0", "train.epochs=1"))
    cfg = compose(
        "sample",
        [
            "profile=tiny",
            f"checkpoint={tmp_path / 'run'}",
            "object=box_00",
            "n=5",
            f"output_dir={tmp_path / 'sample'}",
            "views=all",
        ],
    )
    capsys.readouterr()
    res = run_sample(cfg)
    # It says where it wrote its output.
    assert f"-> {tmp_path / 'sample'}/ (grasps.parquet" in capsys.readouterr().out
    assert res["output_dir"] == str(tmp_path / "sample")
    df = pd.read_parquet(tmp_path / "sample" / "grasps.parquet")
    assert len(df) == 5 * N_VIEWS and res["n_grasps"] == len(df)
    for col in (
        "method",
        "dataset",
        "object",
        "view",
        "rank",
        "epsilon",
        "volume",
        "legacy_epsilon",
        "interpenetration_cm3",
        "n_contacts",
        "class",
        "pose_t",
        "pose_r",
        "q",
        "time_s",
        "friction",
    ):
        assert col in df.columns, col
    assert set(df["method"]) == {"multifingan"} and set(df["object"]) == {"box_00"}
    for _, g in df.groupby("view"):
        assert sorted(g["rank"]) == list(range(5))  # 0 = best
        best = g.sort_values("rank")["epsilon"].to_numpy()
        assert np.all(np.diff(best) <= 1e-12)  # ranked by epsilon, best first
    assert set(df["class"]) <= set(GRASP_CLASSES)
    assert (tmp_path / "sample" / "best_grasps.png").stat().st_size > 1000


# ----------------------------------------------------------------------------------------------
# Checked inputs: the dataset's checksums, checkpoints (sha256, tensors only, config), "done" jobs
# ----------------------------------------------------------------------------------------------


class _Payload:
    """Unpickling this calls os.mkdir(marker): the marker's existence shows that a load ran code."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


@pytest.fixture(scope="module")
def trained(dataset_root, tmp_path_factory):
    """A finished two-epoch tiny run (no validation); tests copy it before changing it."""
    from fingan.model.training import run_train

    out = tmp_path_factory.mktemp("trained") / "run"
    run_train(_cfg(dataset_root, out, "val.every=0"))
    return out


def _copy_run(trained, dest):
    import shutil

    shutil.copytree(trained, dest)
    return dest


def test_training_refuses_a_dataset_file_that_differs_from_its_manifest(dataset_root, tmp_path):
    import shutil

    from fingan.model.training import run_train

    root = tmp_path / "ds"
    shutil.copytree(dataset_root, root)
    shutil.copyfile(root / "objects" / "cylinder_00.npz", root / "objects" / "box_00.npz")
    with pytest.raises(
        ValueError,
        match=r"box_00\.npz does not match the sha256 recorded in .*manifest\.json.*"
        r"python -m fingan\.generate",
    ):
        run_train(_cfg(root, tmp_path / "out"))
    assert not (tmp_path / "out" / "checkpoints" / "last.pt").exists()


def test_checkpoint_has_a_checksum_and_tampered_weights_are_refused(trained, tmp_path):
    from fingan.model.checkpoint import CheckpointError, load_checkpoint
    from fingan.runtime import file_sha256

    run = _copy_run(trained, tmp_path / "run")
    ck = run / "checkpoints" / "last.pt"
    side = ck.with_name("last.pt.sha256")
    assert side.read_text().split() == [file_sha256(ck), "last.pt"]
    model, _ = load_checkpoint(run)
    key, value = next(
        (k, v)
        for k, v in model.state_dict().items()
        if v.is_contiguous() and v.numel() >= 16 and v.abs().min() > 0
    )
    blob = ck.read_bytes()
    at = blob.find(value.numpy().tobytes())
    assert at > 0
    ck.write_bytes(blob[:at] + bytes(16) + blob[at + 16 :])  # some weight bytes overwritten in place
    changed = torch.load(ck, weights_only=True)["model"][key]
    assert not torch.equal(changed, value)  # torch alone loads the damaged weights without a word
    with pytest.raises(CheckpointError, match=r"last\.pt does not match its checksum last\.pt\.sha256"):
        load_checkpoint(run)


def test_a_checkpoint_carrying_pickled_code_is_refused(trained, tmp_path):
    from fingan.model.checkpoint import CheckpointError, load_checkpoint
    from fingan.runtime import write_sha256_sidecar

    good = torch.load(trained / "checkpoints" / "last.pt", weights_only=True)
    marker = tmp_path / "code-ran"
    evil = tmp_path / "shared.pt"
    torch.save({**good, "history": [_Payload(marker)]}, evil)
    write_sha256_sidecar(evil)  # its checksum is right: the content is what is refused
    with pytest.raises(
        CheckpointError,
        match=r"refusing to load .*shared\.pt: it holds pickled Python objects "
        r"besides tensors and plain data \(it asks for \w+\.mkdir\), and "
        r"fingan never runs code from a file",
    ):
        load_checkpoint(evil)
    assert not marker.exists()
    # a checkpoint of the old format (numpy RNG state pickled) gets the same refusal, naming the format
    old = tmp_path / "old.pt"
    torch.save({**good, "version": 1, "rng": {**good["rng"], "numpy": np.random.get_state()}}, old)
    with pytest.raises(CheckpointError, match=r"older fingan, format 1.*python -m fingan\.train"):
        load_checkpoint(old)


def test_checkpoint_of_another_model_config_is_one_sentence(dataset_root, trained, tmp_path):
    from fingan.model.checkpoint import CheckpointError, load_checkpoint
    from fingan.model.training import run_train
    from fingan.runtime import write_sha256_sidecar

    run = _copy_run(trained, tmp_path / "run")
    with pytest.raises(
        CheckpointError,
        match=r"different `model` config \(model\.generator\.hidden: 512 there, "
        r"256 here\)",
    ):
        run_train(_cfg(dataset_root, run, "val.every=0", "resume=true", "model.generator.hidden=256"))
    # weights that do not fit the model their own config builds (another version of the model code)
    ck = torch.load(run / "checkpoints" / "last.pt", weights_only=True)
    ck["config"]["model"]["generator"]["hidden"] = 256
    foreign = tmp_path / "foreign.pt"
    torch.save(ck, foreign)
    write_sha256_sidecar(foreign)
    with pytest.raises(
        CheckpointError, match=r"the weights in .*foreign\.pt do not fit the model its config builds"
    ):
        load_checkpoint(foreign)


def test_resume_with_another_loss_is_refused_unless_forced(dataset_root, trained, tmp_path):
    from fingan.model.checkpoint import CheckpointError
    from fingan.model.training import run_train

    run = _copy_run(trained, tmp_path / "run")
    # a save that a SIGKILL interrupted left its temporary behind
    stale = run / "checkpoints" / ".last.pt.k1ll3d_x.tmp"
    stale.write_bytes(bytes(1024))
    os.utime(stale, (0, 0))
    with pytest.raises(
        CheckpointError,
        match=r"different `loss` config \(loss\.variant: 'none' there, 'no_int' here.*"
        r"trained partly with loss 'none', would be reported as 'no_int'.*"
        r"resume_force=true",
    ):
        run_train(_cfg(dataset_root, run, "val.every=0", "resume=true", "loss=no_int"))
    assert not stale.exists()  # removed at start
    m = run_train(_cfg(dataset_root, run, "val.every=0", "resume=true", "loss=no_int", "resume_force=true"))
    assert m["epoch"] == 2


def test_a_done_training_whose_checkpoint_is_gone_is_redone(dataset_root, trained, tmp_path, caplog):
    from fingan.model.checkpoint import load_checkpoint
    from fingan.model.training import run_train

    run = _copy_run(trained, tmp_path / "run")
    job = json.loads((run / "job.json").read_text())
    assert set(job["outputs"]) == {"checkpoints/last.pt", "checkpoints/last.pt.sha256"}
    cfg = _cfg(dataset_root, run, "val.every=0")
    before = (run / "job.json").read_text()
    run_train(cfg)  # intact: skipped
    assert (run / "job.json").read_text() == before
    (run / "checkpoints" / "last.pt").unlink()
    with caplog.at_level("WARNING", logger="fingan.jobs"):
        m = run_train(cfg)
    assert any(
        "last.pt is missing" in r.getMessage() and "running it again" in r.getMessage()
        for r in caplog.records
    )
    assert m["epoch"] == 2 and load_checkpoint(run)[1]["epoch"] == 2
    assert json.loads((run / "job.json").read_text())["started"] > job["started"]


def test_first_contact_t_init_puts_the_open_hand_at_the_backoff_from_the_surface(dataset_root):
    from fingan.data import GraspDataset
    from fingan.evaluation.heuristic import approach_poses
    from fingan.geometry import random_rotations
    from fingan.grasp.approach import contact_points
    from fingan.hand import cached_hand
    from fingan.model.sampling import first_contact_standoff, initial_standoff

    cfg = _cfg(dataset_root, dataset_root.parent / "x")
    d = GraspDataset(dataset_root, dataset_cfg=cfg.dataset)
    hand = cached_hand(cfg.hand)
    B = 12
    obj = torch.arange(B) % 2  # both objects in one batch
    R = random_rotations(B, generator=torch.Generator().manual_seed(3))
    spread = torch.full((B,), 0.5)
    radius = torch.tensor([float(d.objects[o].max_radius) for o in obj.tolist()])

    def standoff(backoff):
        return initial_standoff(
            "first_contact",
            radius,
            lambda: first_contact_standoff(hand, d.grids, obj, d.center[obj], R, spread, radius, backoff),
        )

    q = hand.joint_lower.repeat(B, 1)
    q[:, 0] = 0.5
    for backoff in (0.0, 0.002):
        s = standoff(backoff)
        for o in (0, 1):
            rows = obj == o
            pose = approach_poses(hand, d.center[o], R[rows], s[rows])
            gap = d.grids[o].distance(contact_points(hand, pose, q[rows])).amin(-1)  # the samples searched
            # the centre lies inside these convex primitives, so every approach hits: at the first
            # contact the open hand touches (gap ~ 0); backed off along an oblique approach, the
            # gap is at most the backoff
            assert bool((gap > -1e-4).all()) and bool((gap <= backoff + 2e-4).all()), (backoff, gap)
            if backoff == 0.0:
                assert float(gap.abs().max()) < 2e-4
    assert bool((s < radius + 0.2).all())


def test_levers_train_select_by_execution_and_resume(dataset_root, tmp_path):
    from fingan.model.checkpoint import checkpoint_file, load_checkpoint
    from fingan.model.training import run_train

    levers = [
        "val.every=1",
        "val.select=execution",
        "train.t_init=first_contact",
        "train.uniform_r0_fraction=0.5",
        "loss.w_nearest=10",
        "loss.cont_form=softmin",
        "loss.int_form=barrier",
        "model.critic.condition_on_image=true",
    ]
    m = run_train(_cfg(dataset_root, tmp_path / "run", *levers))
    ck_dir = tmp_path / "run" / "checkpoints"
    assert (ck_dir / "best.pt").is_file() and (ck_dir / "last.pt").is_file()
    assert checkpoint_file(tmp_path / "run") == ck_dir / "best.pt"  # evaluation reads the selected one
    _, ck = load_checkpoint(tmp_path / "run")
    key = "val/epsilon_top2_execution"
    hist = [h for h in ck["history"] if key in h]
    best = max(hist, key=lambda h: h[key])  # first of the ties, as the selection keeps the earlier one
    assert ck["best"] == {"epoch": best["epoch"], "value": best[key]} and m["best_epoch"] == best["epoch"]
    assert ck["epoch"] == best["epoch"]
    assert ck["v_cont_class"].shape == (NUM_CLASSES, ck["v_cont"].shape[0])
    # the levers' run resumes (per-class V_cont restored, not recomputed differently)
    half = run_train(_cfg(dataset_root, tmp_path / "split", *levers, "train.epochs_per_run=1"))
    assert half["epoch"] == 1
    resumed = run_train(_cfg(dataset_root, tmp_path / "split", *levers, "resume=true"))
    assert resumed["epoch"] == 2
    a = torch.load(ck_dir / "last.pt", weights_only=True)
    b = torch.load(tmp_path / "split" / "checkpoints" / "last.pt", weights_only=True)
    for k, v in a["model"].items():
        assert torch.equal(v, b["model"][k]), k


def _nearest_distance(tr, seed: int = 5) -> float:
    """Mean L_nearest of the generator on every training grasp's item, with fixed uniform r0s."""
    from fingan.geometry import axis_angle_to_matrix
    from fingan.model.losses import nearest_label, nearest_label_loss
    from fingan.model.sampling import grasp_to_object, initial_translation, sample_r0_test

    d, m = tr.data, tr.model
    g = torch.arange(len(d.grasp_pose))
    b = tr._batch(g)
    r0 = sample_r0_test(len(g), generator=torch.Generator().manual_seed(seed), dtype=b["r_gt"].dtype)
    with torch.no_grad():
        out = m.generate(
            m.encode(b["img"]), b["cls"], initial_translation(tr.hand, b["t_center"], r0, None), r0
        )
        pose = grasp_to_object(b["T_wc"], out.t, out.r)
    R0 = b["T_wc"][:, :3, :3] @ axis_angle_to_matrix(r0)
    k = nearest_label(R0, b["obj"], b["cls"], d.grasp_pose[:, :3, :3], d.grasp_object, d.grasp_class)
    return float(nearest_label_loss(pose, d.grasp_pose[k]))


def test_l_nearest_teaches_the_generator_to_carry_a_uniform_r0_to_the_nearest_label(dataset_root, tmp_path):
    """A real learning test of L_nearest: trained on uniform-r0 rows, the generator's poses for fresh
    uniform r0s move towards the label grasp of their object and class nearest in rotation (an
    untrained generator returns ~ (t_init, r0), far from it). Measured 1.95 -> ~0.8."""
    from fingan.model.training import Trainer

    common = [
        "val.every=0",
        "train.t_init=center",
        "train.epochs=150",
        "train.lr=2e-3",
        "train.batch_size=16",
    ]
    common += ["model.generator.rot_update=compose", "model.generator.rot_input=matrix6d"]
    near = Trainer(
        _cfg(dataset_root, tmp_path / "n", *common, "train.uniform_r0_fraction=0.9", "loss.w_nearest=100"),
        tmp_path / "n",
    )
    before = _nearest_distance(near)
    near.fit()
    after = _nearest_distance(near)
    assert after < 0.7 * before, (before, after)
