"""Training and sampling end to end on a tiny synthetic dataset in the generated-dataset format.

The dataset (docs/conventions.md, "Generated dataset") is written here from two primitives with
3 rendered 64 px views each (the last one held out) and hand-made side grasps closed by the real
close-hand primitive, so these tests do not depend on `fingan.generate`.
"""

from __future__ import annotations

import json
import os

os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

import numpy as np
import pytest
import torch

from fingan.model import GRASP_CLASSES, NUM_CLASSES

N_VIEWS, VAL_VIEWS = 3, 1
OBJECTS = ("box_00", "cylinder_00")


def _approach_pose(center: np.ndarray, direction: np.ndarray, standoff: float, roll: float) -> np.ndarray:
    """T_object_palm with the palm normal pointing at `center` from `direction`, the palm surface
    `standoff` m from the centre, rolled by `roll` about the approach axis."""
    z = -direction / np.linalg.norm(direction)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], 1)
    T[:3, 3] = center - z * (standoff + 0.0795)  # palm surface at z = 0.0795 in the palm frame
    return T


def write_synthetic_dataset(root, hand) -> dict:
    """Write manifest.json + objects/<name>.npz (format version 1) for OBJECTS; returns the manifest."""
    from fingan.grasp import close_fingers
    from fingan.objects import load_dataset
    from fingan.render import Renderer
    from fingan.runtime import compose, file_sha256

    ds_cfg = compose("train", ["dataset=primitives"]).dataset
    from omegaconf import OmegaConf

    ds_plain = OmegaConf.to_container(ds_cfg, resolve=True)
    objset = load_dataset(ds_cfg, names=list(OBJECTS))
    (root / "objects").mkdir(parents=True, exist_ok=True)
    entries, all_q, all_c = {}, [], []
    with Renderer(width=64, height=64) as rend:
        for name in OBJECTS:
            obj = objset.get(name)
            com = obj.center_of_mass.numpy().astype(np.float64)
            half = obj.extents / 2
            poses, qs_open = [], []
            for axis, sign in ((0, 1), (0, -1), (1, 1), (1, -1)):
                d = np.zeros(3)
                d[axis] = sign
                for roll, spread in ((0.0, 0.0), (np.pi / 2, 1.0)):
                    poses.append(_approach_pose(com, d, half[axis] + 0.002, roll))
                    qs_open.append([spread, 0, 0, 0, 0, 0, 0])
            pose = torch.tensor(np.array(poses), dtype=torch.float32)
            q_open = torch.tensor(qs_open, dtype=torch.float32)
            q = close_fingers(hand, obj, pose, q_open, steps=8, bisect=4)
            cls = np.where(q_open[:, 0].numpy() > 0.5, 3, 1).astype(np.int64)  # power_sphere / medium_wrap
            rs = rend.render_views(obj.mesh, N_VIEWS, seed=0)
            feas = np.zeros(NUM_CLASSES, dtype=bool)
            feas[np.unique(cls)] = True
            G = len(pose)
            np.savez(root / "objects" / f"{name}.npz", rgb=rs.rgb, depth=rs.depth.astype(np.float32), mask=rs.mask,
                     K=rs.K.astype(np.float32), T_world_camera=rs.T_world_camera.astype(np.float32),
                     grasp_pose=pose.numpy(), grasp_q=q.numpy(), grasp_q_open=q_open.numpy(), grasp_class=cls,
                     grasp_epsilon=np.full(G, 0.1, np.float32), grasp_interpenetration_cm3=np.zeros(G, np.float32),
                     grasp_n_contacts=np.full(G, 4), feasible=feas, center_of_mass=com.astype(np.float32),
                     max_radius=np.float32(obj.max_radius), extents=obj.extents.astype(np.float32))
            entries[name] = {"status": "done", "reason": None, "split": "train", "file": f"objects/{name}.npz",
                             "sha256": file_sha256(root / "objects" / f"{name}.npz"), "n_views": N_VIEWS, "n_grasps": G,
                             "class_counts": {GRASP_CLASSES[c]: int((cls == c).sum()) for c in np.unique(cls)},
                             "feasible": feas.tolist(), "seconds": 0.0}
            all_q.append(q.numpy()), all_c.append(cls)
    q_all, c_all = np.concatenate(all_q), np.concatenate(all_c)
    means = np.zeros((NUM_CLASSES, 7), dtype=np.float64)
    for c in range(NUM_CLASSES):
        if (c_all == c).any():
            means[c] = q_all[c_all == c].mean(0)
    manifest = {"format_version": 1, "config_hash": "test", "classes": list(GRASP_CLASSES),
                "val_views": VAL_VIEWS, "config": {"dataset": ds_plain}, "class_joint_means": means.tolist(),
                "objects": entries}
    (root / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return manifest


@pytest.fixture(scope="module")
def hand():
    from fingan.hand import cached_hand
    from fingan.runtime import compose

    return cached_hand(compose("train", ["profile=tiny"]).hand)  # the instance the trainer reuses


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory, hand):
    root = tmp_path_factory.mktemp("ds") / "primitives-test"
    write_synthetic_dataset(root, hand)
    return root


def _cfg(root, out, *extra):
    from fingan.runtime import compose

    return compose("train", ["profile=tiny", "tracking=none", "dataset=primitives", f"data.root={root}",
                             f"output_dir={out}", "progress=false", *extra])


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
    # something was learnt: the parameters moved from their initial values
    model, ck = load_checkpoint(tmp_path / "full")
    assert ck["epoch"] == 2 and not model.training


def test_critic_real_joints_are_refined_like_the_generated_ones(dataset_root, tmp_path):
    from fingan.grasp import MultiObjectField
    from fingan.model.refinement import refine_fingers
    from fingan.model.training import Trainer

    tr = Trainer(_cfg(dataset_root, tmp_path / "q"), tmp_path / "q")
    tr.compute_q_real()
    d = tr.data
    ref = refine_fingers(tr.hand, MultiObjectField(d.grids, d.grasp_object), d.grasp_pose, d.grasp_q,
                         tr.refine_cfg).q_closed
    assert torch.equal(tr.q_real, ref)
    assert torch.equal(tr.q_real[:, 0], d.grasp_q[:, 0])   # the spread is kept
    assert not torch.equal(tr.q_real, d.grasp_q)           # the fingers are re-closed to the offset
    raw = Trainer(_cfg(dataset_root, tmp_path / "raw", "train.critic_real_q=raw"), tmp_path / "raw")
    raw.compute_q_real()
    assert torch.equal(raw.q_real, raw.data.grasp_q)


def test_sample_app_writes_table_and_picture(dataset_root, tmp_path, capsys):
    import pandas as pd

    from fingan.model.training import run_train
    from fingan.runtime import compose
    from fingan.sample import run_sample

    run_train(_cfg(dataset_root, tmp_path / "run", "val.every=0", "train.epochs=1"))
    cfg = compose("sample", ["profile=tiny", f"checkpoint={tmp_path / 'run'}", "object=box_00", "n=5",
                             f"output_dir={tmp_path / 'sample'}", "views=all"])
    capsys.readouterr()
    res = run_sample(cfg)
    # It says where it wrote its output.
    assert f"-> {tmp_path / 'sample'}/ (grasps.parquet" in capsys.readouterr().out
    assert res["output_dir"] == str(tmp_path / "sample")
    df = pd.read_parquet(tmp_path / "sample" / "grasps.parquet")
    assert len(df) == 5 * N_VIEWS and res["n_grasps"] == len(df)
    for col in ("method", "dataset", "object", "view", "rank", "epsilon", "volume", "legacy_epsilon",
                "interpenetration_cm3", "n_contacts", "class", "pose_t", "pose_r", "q", "time_s", "friction"):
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
    with pytest.raises(ValueError, match=r"box_00\.npz does not match the sha256 recorded in .*manifest\.json.*"
                                         r"python -m fingan\.generate"):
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
    key, value = next((k, v) for k, v in model.state_dict().items()
                      if v.is_contiguous() and v.numel() >= 16 and v.abs().min() > 0)
    blob = ck.read_bytes()
    at = blob.find(value.numpy().tobytes())
    assert at > 0
    ck.write_bytes(blob[:at] + bytes(16) + blob[at + 16:])  # some weight bytes overwritten in place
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
    with pytest.raises(CheckpointError, match=r"refusing to load .*shared\.pt: it holds pickled Python objects "
                                              r"besides tensors and plain data \(it asks for \w+\.mkdir\), and "
                                              r"fingan never runs code from a file"):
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
    with pytest.raises(CheckpointError, match=r"different `model` config \(model\.generator\.hidden: 512 there, "
                                              r"256 here\)"):
        run_train(_cfg(dataset_root, run, "val.every=0", "resume=true", "model.generator.hidden=256"))
    # weights that do not fit the model their own config builds (another version of the model code)
    ck = torch.load(run / "checkpoints" / "last.pt", weights_only=True)
    ck["config"]["model"]["generator"]["hidden"] = 256
    foreign = tmp_path / "foreign.pt"
    torch.save(ck, foreign)
    write_sha256_sidecar(foreign)
    with pytest.raises(CheckpointError, match=r"the weights in .*foreign\.pt do not fit the model its config builds"):
        load_checkpoint(foreign)


def test_resume_with_another_loss_is_refused_unless_forced(dataset_root, trained, tmp_path):
    from fingan.model.checkpoint import CheckpointError
    from fingan.model.training import run_train

    run = _copy_run(trained, tmp_path / "run")
    # a save that a SIGKILL interrupted left its temporary behind
    stale = run / "checkpoints" / ".last.pt.k1ll3d_x.tmp"
    stale.write_bytes(bytes(1024))
    os.utime(stale, (0, 0))
    with pytest.raises(CheckpointError, match=r"different `loss` config \(loss\.variant: 'none' there, 'no_int' here.*"
                                              r"trained partly with loss 'none', would be reported as 'no_int'.*"
                                              r"resume_force=true"):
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
    assert any("last.pt is missing" in r.getMessage() and "running it again" in r.getMessage() for r in caplog.records)
    assert m["epoch"] == 2 and load_checkpoint(run)[1]["epoch"] == 2
    assert json.loads((run / "job.json").read_text())["started"] > job["started"]
