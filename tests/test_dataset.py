"""GraspDataset on a tiny generated dataset: item shapes and dtypes, disjoint view splits,
grasp poses round trip from the npz, collate."""

import json
import os

import numpy as np
import pytest
import torch

os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

from fingan.data import GraspDataset, collate, generation  # noqa: E402
from fingan.runtime import compose  # noqa: E402


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    cache = tmp_path_factory.getbasetemp() / "fingan-generated"  # shared with test_generate.py
    cfg = compose("generate", ["profile=tiny", f"generate.cache_dir={cache}", f"output_dir={cache}/run"])
    generation.run_generate(cfg)
    folder = generation.dataset_folder(cfg)
    man = json.loads((folder / "manifest.json").read_text())
    if not sum(e["n_grasps"] for e in man["objects"].values()):
        pytest.fail("the tiny profile produced no grasps")
    return folder


def test_items_shapes_and_dtypes(root):
    ds = GraspDataset(root, split=None, views="all")
    assert len(ds) == sum(e["n_views"] * e["n_grasps"] for e in ds.entries)
    item = ds[0]
    H = W = 64
    want = {
        "rgb": ((H, W, 3), torch.uint8),
        "depth": ((H, W), torch.float32),
        "mask": ((H, W), torch.bool),
        "K": ((3, 3), torch.float32),
        "T_world_camera": ((4, 4), torch.float32),
        "object_index": ((), torch.long),
        "grasp_pose": ((4, 4), torch.float32),
        "q": ((7,), torch.float32),
        "grasp_class": ((), torch.long),
        "feasible": ((7,), torch.bool),
        "center": ((3,), torch.float32),
    }
    for k, (shape, dtype) in want.items():
        assert tuple(item[k].shape) == shape and item[k].dtype == dtype, k
    assert ds.class_joint_means.shape == (7, 7)
    assert bool(item["feasible"][item["grasp_class"]])
    batch = collate([ds[i] for i in range(min(3, len(ds)))])
    assert batch["rgb"].shape[1:] == (H, W, 3) and batch["q"].shape[-1] == 7


def test_views_split_disjoint_and_complete(root):
    tr = GraspDataset(root, split=None, views="train")
    va = GraspDataset(root, split=None, views="val")
    al = GraspDataset(root, split=None, views="all")
    assert len(tr) + len(va) == len(al) and len(va) > 0
    seen = lambda d: {(int(d[i]["object_index"]), int(d[i]["view_index"])) for i in range(len(d))}  # noqa: E731
    s_tr, s_va = seen(tr), seen(va)
    assert not (s_tr & s_va)
    V = tr.entries[0]["n_views"]
    assert {v for _, v in s_va} == set(range(V - va.val_views, V))


def test_grasp_poses_round_trip(root):
    ds = GraspDataset(root, split=None, views="all")
    for i in range(len(ds)):
        o, v, g = ds.locate(i)
        item = ds[i]
        with np.load(root / ds.entries[o]["file"]) as z:
            assert np.array_equal(item["grasp_pose"].numpy(), z["grasp_pose"][g])
            assert np.array_equal(item["q"].numpy(), z["grasp_q"][g])
            assert np.array_equal(item["rgb"].numpy(), z["rgb"][v])
            assert np.allclose(item["center"].numpy(), z["center_of_mass"])
        R = item["grasp_pose"][:3, :3].double()
        assert torch.allclose(R @ R.T, torch.eye(3, dtype=torch.float64), atol=1e-5)
        assert ds.object_names[int(item["object_index"])] == ds.entries[o]["name"]


def test_splits_select_objects(root):
    tr = GraspDataset(root, split="train", views="all")
    un = GraspDataset(root, split="unseen", views="all")
    assert set(tr.object_names).isdisjoint(un.object_names)
    assert all(e["split"] == "train" for e in tr.entries)
    with pytest.raises(ValueError):
        GraspDataset(root, views="test")
