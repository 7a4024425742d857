"""Dataset generation with the tiny profile: format, labels re-checked from the stored arrays,
resume without redoing finished objects, corrupt / missing / failed entries rebuilt, new folder
for a changed config."""

import json
import os

import numpy as np
import pytest
import torch

os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

from fingan.data import generation  # noqa: E402
from fingan.data.classes import GRASP_CLASSES, NUM_CLASSES  # noqa: E402
from fingan.runtime import compose  # noqa: E402


def _cfg(cache, *extra):
    return compose("generate", ["profile=tiny", f"generate.cache_dir={cache}", f"output_dir={cache}/run", *extra])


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
    for ov in ("seed=1", "render.n_views=3", "baseline.n_chains=4", "labels.wrap_width=[0.04,0.08]",
               "grasp.friction=0.4", "generate.max_interpenetration_cm3=2.0"):
        assert generation.dataset_folder(_cfg(tmp_path, ov)) != a, ov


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
        assert z["grasp_pose"].shape == (G, 4, 4) and z["grasp_q"].shape == (G, 7) and z["grasp_q_open"].shape == (G, 7)
        assert (z["grasp_epsilon"] > 0).all() and (z["grasp_interpenetration_cm3"] < 1.0).all()
        counts = np.bincount(z["grasp_class"], minlength=NUM_CLASSES)
        assert e["class_counts"] == {c: int(counts[i]) for i, c in enumerate(GRASP_CLASSES)}
        assert z["feasible"].tolist() == (counts > 0).tolist() == e["feasible"]
        if G:
            obj = load_dataset(cfg.dataset, names=[name]).load(0)
            mask = recheck_class_mask(hand, obj, torch.from_numpy(z["grasp_pose"]), torch.from_numpy(z["grasp_q"]),
                                      cfg.labels, cfg.grasp)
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
    from fingan.data.labels import preshape_q

    for c, cname in enumerate(GRASP_CLASSES):
        qs = [q[k == c] for q, k in train_q if (k == c).any()]
        want = np.concatenate(qs).mean(0) if qs else preshape_q(cfg.labels, cname).numpy()
        assert np.allclose(means[c], want, atol=1e-5), cname
