"""Dataset generation with the tiny profile: format, labels re-checked from the stored arrays,
resume without redoing finished objects, corrupt / missing / failed entries rebuilt, new folder
for a changed config or hand description, an object whose mesh changed rebuilt, stale
temporaries removed, worker processes that stop with their parent."""

import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import torch

os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

from fingan.data import generation  # noqa: E402
from fingan.data.classes import GRASP_CLASSES, NUM_CLASSES  # noqa: E402
from fingan.runtime import compose  # noqa: E402


def _cfg(cache, *extra):
    return compose(
        "generate", ["profile=tiny", f"generate.cache_dir={cache}", f"output_dir={cache}/run", *extra]
    )


@pytest.fixture(scope="module")
def counted(tmp_path_factory):
    """A counter of generate_object calls per object name (wraps the real function)."""
    calls: dict[str, int] = {}
    real = generation.generate_object

    def wrapped(cfg_data, name, split, folder):
        calls[name] = calls.get(name, 0) + 1
        return real(cfg_data, name, split, folder)

    generation.generate_object = wrapped
    yield calls
    generation.generate_object = real


@pytest.fixture(scope="module")
def shared_cache(tmp_path_factory):
    return tmp_path_factory.getbasetemp() / "fingan-generated"  # shared with test_dataset.py


def test_resume_rebuilds_only_missing_corrupt_or_failed(tmp_path, counted, monkeypatch):
    cfg = _cfg(tmp_path)
    folder = generation.dataset_folder(cfg)
    real_label = generation._label

    def failing(hand, obj, c):  # the unseen object fails once
        if obj.name.startswith("9"):
            raise RuntimeError("boom")
        return real_label(hand, obj, c)

    monkeypatch.setattr(generation, "_label", failing)
    s1 = generation.run_generate(cfg)
    man = json.loads((folder / "manifest.json").read_text())
    names = sorted(man["objects"])
    good, bad = [n for n in names if not n.startswith("9")][0], [n for n in names if n.startswith("9")][0]
    assert man["objects"][good]["status"] == "done"
    assert man["objects"][bad]["status"] == "failed" and "boom" in man["objects"][bad]["reason"]
    assert s1["objects"]["failed"] == 1
    monkeypatch.setattr(generation, "_label", real_label)

    counted.clear()
    generation.run_generate(cfg)  # only the failed object is built again
    assert counted == {bad: 1}
    man = json.loads((folder / "manifest.json").read_text())
    assert all(man["objects"][n]["status"] == "done" for n in names)
    good_mtime = (folder / man["objects"][good]["file"]).stat().st_mtime_ns

    counted.clear()
    generation.run_generate(cfg)  # nothing to do
    assert counted == {}

    path = folder / man["objects"][bad]["file"]
    path.write_bytes(path.read_bytes()[:-100])  # truncated: checksum mismatch
    counted.clear()
    generation.run_generate(cfg)
    assert counted == {bad: 1}
    np.load(path)["rgb"]  # readable again

    (folder / man["objects"][good]["file"]).unlink()  # missing
    counted.clear()
    generation.run_generate(cfg)
    assert counted == {good: 1}
    man2 = json.loads((folder / "manifest.json").read_text())
    assert generation.entry_is_valid(folder, man2["objects"][good])
    assert (folder / man["objects"][good]["file"]).stat().st_mtime_ns != good_mtime


def test_changed_config_gives_new_folder(tmp_path):
    a = generation.dataset_folder(_cfg(tmp_path))
    assert generation.dataset_folder(_cfg(tmp_path, "generate.n_jobs=2", "generate.progress=true")) == a
    for ov in (
        "seed=1",
        "render.n_views=3",
        "baseline.n_chains=4",
        "labels.wrap_width=[0.04,0.08]",
        "grasp.friction=0.4",
        "generate.max_interpenetration_cm3=2.0",
        "generate.palm=contact",
    ):
        assert generation.dataset_folder(_cfg(tmp_path, ov)) != a, ov
    # generate.palm came after datasets were generated: at keep the hash is the one from before it
    assert generation.dataset_folder(_cfg(tmp_path, "generate.approach_travel=0.05")) == a
    assert "palm" not in generation.content_config(_cfg(tmp_path))["generate"]


def test_stored_grasps_satisfy_their_class_rules(shared_cache):
    from fingan.data.labelling import recheck_class_mask
    from fingan.hand import load_hand
    from fingan.objects import load_dataset

    cfg = _cfg(shared_cache)
    generation.run_generate(cfg)
    folder = generation.dataset_folder(cfg)
    man = json.loads((folder / "manifest.json").read_text())
    assert man["format_version"] == 1 and man["config_hash"] == generation.generation_hash(cfg)
    assert man["classes"] == list(GRASP_CLASSES)
    hand = load_hand(cfg.hand)
    total, train_q = 0, []
    for name, e in man["objects"].items():
        assert e["status"] == "done"
        z = np.load(folder / e["file"])
        V, H, W = 2, 64, 64
        assert z["rgb"].shape == (V, H, W, 3) and z["rgb"].dtype == np.uint8
        assert z["depth"].shape == (V, H, W) and z["depth"].dtype == np.float32
        assert z["mask"].dtype == bool and z["mask"].any() and (z["depth"][~z["mask"]] == 0).all()
        G = len(z["grasp_class"])
        assert (
            z["grasp_pose"].shape == (G, 4, 4)
            and z["grasp_q"].shape == (G, 7)
            and z["grasp_q_open"].shape == (G, 7)
        )
        assert (z["grasp_epsilon"] > 0).all() and (z["grasp_interpenetration_cm3"] < 1.0).all()
        counts = np.bincount(z["grasp_class"], minlength=NUM_CLASSES)
        assert e["class_counts"] == {c: int(counts[i]) for i, c in enumerate(GRASP_CLASSES)}
        assert z["feasible"].tolist() == (counts > 0).tolist() == e["feasible"]
        if G:
            obj = load_dataset(cfg.dataset, names=[name]).load(0)
            mask = recheck_class_mask(
                hand,
                obj,
                torch.from_numpy(z["grasp_pose"]),
                torch.from_numpy(z["grasp_q"]),
                cfg.labels,
                cfg.grasp,
            )
            assert mask[torch.arange(G), torch.from_numpy(z["grasp_class"])].all()
            # The spread stayed in the class's band (generate.spread=band).
            for g in range(G):
                rule = cfg.labels.rules[GRASP_CLASSES[int(z["grasp_class"][g])]]
                lo, hi = cfg.labels.spread_bands[rule.spread]
                assert lo - 1e-5 <= z["grasp_q"][g, 0] <= hi + 1e-5
        if e["split"] == "train":
            train_q.append((z["grasp_q"], z["grasp_class"]))
        total += G
    assert total > 0, "the tiny profile should keep at least one grasp"
    means = np.asarray(man["class_joint_means"])
    from fingan.data.class_rules import preshape_q

    for c, cname in enumerate(GRASP_CLASSES):
        qs = [q[k == c] for q, k in train_q if (k == c).any()]
        want = np.concatenate(qs).mean(0) if qs else preshape_q(cfg.labels, cname).numpy()
        assert np.allclose(means[c], want, atol=1e-5), cname


def _halve_obj(path: Path) -> None:
    """Scale every vertex of an OBJ by 0.5 in place."""
    out = []
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            line = "v " + " ".join(f"{float(t) * 0.5:.9g}" for t in line.split()[1:4])
        out.append(line)
    path.write_text("\n".join(out) + "\n")


def test_an_object_whose_mesh_changed_is_rebuilt(tmp_path, counted, caplog):
    import pybullet_data

    from fingan.hand import hand_description_sha256

    src = Path(pybullet_data.getDataPath()) / "random_urdfs"
    root = tmp_path / "meshes"
    for n in ("000", "900"):  # the tiny profile's train and unseen object
        shutil.copytree(src / n, root / n)
    cfg = _cfg(tmp_path / "cache", f"dataset.root={root}")
    counted.clear()
    generation.run_generate(cfg)
    assert counted == {"000": 1, "900": 1}
    folder = generation.dataset_folder(cfg)
    man = json.loads((folder / "manifest.json").read_text())
    hand_sha = hand_description_sha256(cfg.hand)
    for e in man["objects"].values():  # each record names the mesh and hand content it was built from
        assert e["status"] == "done" and len(e["source_sha256"]) == 64 and e["hand_sha256"] == hand_sha
    with np.load(folder / man["objects"]["000"]["file"]) as z:
        before = z["extents"]

    _halve_obj(root / "000" / "000.obj")
    stale = folder / "objects" / ".000.npz.k1ll3d_x.tmp"  # a write a SIGKILL interrupted
    stale.write_bytes(bytes(64))
    os.utime(stale, (0, 0))
    counted.clear()
    with caplog.at_level("WARNING", logger="fingan.data.generation"):
        s = generation.run_generate(cfg)
    assert counted == {"000": 1} and s["reused"] == 1
    assert any(
        "object 000: its mesh (source files) changed since it was built" in r.getMessage()
        for r in caplog.records
    )
    man2 = json.loads((folder / "manifest.json").read_text())
    assert man2["objects"]["000"]["source_sha256"] != man["objects"]["000"]["source_sha256"]
    with np.load(folder / man2["objects"]["000"]["file"]) as z:
        after = z["extents"]
    assert np.all(after < 0.75 * before)  # the stored extents are the new mesh's
    assert not stale.exists()


def test_the_hand_description_is_part_of_the_cache_key(tmp_path):
    from fingan.paths import ASSETS_DIR

    urdf = tmp_path / "bh280.urdf"
    shutil.copyfile(ASSETS_DIR / "bh280.urdf", urdf)
    a = generation.dataset_folder(_cfg(tmp_path, f"hand.urdf={urdf}"))
    assert generation.dataset_folder(_cfg(tmp_path, f"hand.urdf={urdf}")) == a
    text = urdf.read_text()
    assert '<origin xyz="0 0 0.03975"' in text
    urdf.write_text(
        text.replace('<origin xyz="0 0 0.03975"', '<origin xyz="0 0 0.04"', 1)
    )  # same config, new hand
    assert generation.dataset_folder(_cfg(tmp_path, f"hand.urdf={urdf}")) != a


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads process states from /proc (Linux)")
def test_generate_workers_stop_when_their_parent_is_killed(tmp_path):
    """`generate`'s joblib workers (`parallel_unordered`) exit once their parent is SIGKILLed instead of
    finishing their object and idling for minutes."""
    import fingan

    pids = tmp_path / "pids"
    pids.mkdir()
    script = tmp_path / "parent.py"
    script.write_text(
        textwrap.dedent("""
        import os, sys, time
        from fingan.data.generation import parallel_unordered

        def work(i, folder):
            open(os.path.join(folder, str(os.getpid())), "w").close()
            time.sleep(300)  # an object that takes minutes

        for _ in parallel_unordered(work, [(0, sys.argv[1]), (1, sys.argv[1])], 2):
            pass
    """)
    )
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join(
            [str(Path(fingan.__file__).parents[1]), os.environ.get("PYTHONPATH", "")]
        ),
    }
    parent = subprocess.Popen([sys.executable, str(script), str(pids)], env=env)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while len(workers) < 2 and time.monotonic() < deadline and parent.poll() is None:
            time.sleep(0.2)
            workers = [int(p.name) for p in pids.iterdir()]
        assert len(workers) == 2, f"the workers did not start (parent exit code {parent.poll()})"
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 60
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers), "workers outlived their killed parent"
    finally:
        if parent.poll() is None:
            parent.kill()
        for w in workers:  # never leave the workers behind, even when the test fails
            if _alive(w):
                os.kill(w, 9)


def test_shards_split_the_objects_and_share_one_manifest(tmp_path, counted):
    """generate.shard=i/n: the same folder (the shard is not content), each shard builds its own
    objects, the manifest ends with every shard's entries, and an unsharded run afterwards has nothing
    left to build; a bad shard is refused by name."""
    a, b = _cfg(tmp_path, "generate.shard=0/2"), _cfg(tmp_path, "generate.shard=1/2")
    folder = generation.dataset_folder(a)
    assert folder == generation.dataset_folder(b) == generation.dataset_folder(_cfg(tmp_path))
    counted.clear()
    generation.run_generate(a)
    first = dict(counted)
    counted.clear()
    generation.run_generate(b)
    second = dict(counted)
    assert len(first) == len(second) == 1 and not set(first) & set(second)
    man = json.loads((folder / "manifest.json").read_text())
    assert sorted(n for n, e in man["objects"].items() if e["status"] == "done") == sorted({*first, *second})
    counted.clear()
    generation.run_generate(_cfg(tmp_path))
    assert counted == {}
    with pytest.raises(ValueError, match="generate.shard"):
        generation.run_generate(_cfg(tmp_path, "generate.shard=2/2"))


def test_a_stale_manifest_commit_keeps_the_other_shards_entries(tmp_path):
    """Two shards read the manifest before either wrote: the second commit merges, it does not
    overwrite the first one's entry."""
    base = {"format_version": 1, "config_hash": "h", "objects": {}}
    generation.write_manifest(tmp_path, base)
    one, two = json.loads(json.dumps(base)), json.loads(json.dumps(base))
    one["objects"]["a"] = {"status": "done"}
    two["objects"]["b"] = {"status": "done"}
    generation.commit_manifest(tmp_path, one, ["a"])
    merged = generation.commit_manifest(tmp_path, two, ["b"])
    assert set(merged["objects"]) == {"a", "b"}
    assert set(json.loads((tmp_path / "manifest.json").read_text())["objects"]) == {"a", "b"}
