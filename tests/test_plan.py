"""`fingan.plan` in process with the tiny profile: table, picture, run record, ranking."""

import json
import os

import numpy as np
import pandas as pd
import pytest
import torch

os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

from fingan.results import rank_order  # noqa: E402
from fingan.runtime import compose  # noqa: E402


def test_candidates_rank_by_epsilon_then_energy():
    eps = torch.tensor([0.0, 0.2, 0.0, 0.5, 0.2])
    energy = torch.tensor([3.0, 1.0, -1.0, 0.0, -2.0])
    order = rank_order(eps, energy)
    assert order.tolist() == [3, 4, 1, 2, 0]


@pytest.fixture(scope="module")
def plan_run(tmp_path_factory):
    from fingan.plan import run_plan

    out = tmp_path_factory.mktemp("plan")
    cfg = compose("plan", ["profile=tiny", "object=000", f"output_dir={out}"])
    return run_plan(cfg), out


def test_plan_writes_ranked_candidates(plan_run):
    res, out = plan_run
    df = pd.read_parquet(out / "candidates.parquet")
    assert len(df) == res["n_candidates"] > 0
    for col in (
        "pose_t",
        "pose_r",
        "q",
        "q_open",
        "epsilon",
        "volume",
        "legacy_epsilon",
        "interpenetration_cm3",
        "n_contacts",
        "energy",
        "time_s",
        "method",
        "dataset",
        "object",
        "rank",
        "view",
        "friction",
    ):
        assert col in df.columns, col
    assert (df["method"] == "annealing").all() and (df["object"] == "000").all() and (df["view"] == -1).all()
    assert df["rank"].tolist() == list(range(len(df)))
    assert (np.diff(df["epsilon"].to_numpy()) <= 1e-12).all()  # best epsilon first
    q = np.stack(df["q"].to_numpy())
    q_open = np.stack(df["q_open"].to_numpy())
    assert q.shape == (len(df), 7)
    # Closing never opens a finger and never moves the spread.
    assert (q[:, 1:] >= q_open[:, 1:] - 1e-5).all()
    assert np.allclose(q[:, 0], q_open[:, 0], atol=1e-6)
    assert res["n_force_closure"] == int((df["epsilon"] > 0).sum())


def test_plan_writes_png_and_run_record(plan_run):
    res, out = plan_run
    png = out / "best_grasps.png"
    assert png.stat().st_size > 1000 and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rec = json.loads((out / "run.json").read_text())
    assert rec["metrics"]["n_candidates"] == res["n_candidates"]
    assert rec["config"]["object"] == "000"
