"""Sweeps on real Hydra launchers (subprocesses, tiny profile, the annealing baseline on primitives):
a two-job sweep through the joblib launcher (one job fails and is recorded, the other finishes; a
re-run skips the finished job), and a one-job sweep through submitit_local (the cluster code path).
Plus: the sweep files compose (loss ablation axes, the Slurm example, the baseline's dataset roots)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from fingan.paths import REPO_ROOT

SWEEPS = REPO_ROOT / "sweeps"
BASE = ["method=annealing", "profile=tiny", "dataset=primitives", "tracking=none", "eval.objects=[box_00]"]


def _env() -> dict[str, str]:
    return {**os.environ, "FINGAN_SDF_COMPILE": "0", "OMP_NUM_THREADS": "1", "HYDRA_FULL_ERROR": "1"}


def _multirun(app: str, *args: str, timeout: int = 240) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", app, "--multirun", *args]
    res = subprocess.run(cmd, cwd=REPO_ROOT, env=_env(), capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"{' '.join(cmd)}\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}"
    return res


def _jobs(sweep: Path) -> dict[str, dict]:
    return {p.parent.name: json.loads(p.read_text()) for p in sweep.glob("*/job.json")}


@pytest.mark.slow
def test_joblib_sweep_records_failures_and_skips_finished_jobs(tmp_path):
    sweep = tmp_path / "joblib"
    args = [
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        *BASE,
        "eval.split=train,bogus",
        f"hydra.sweep.dir={sweep}",
    ]
    _multirun("fingan.evaluate", *args)
    jobs = _jobs(sweep)
    assert len(jobs) == 2
    ok = {k: v for k, v in jobs.items() if "eval.split=train" in k}
    bad = {k: v for k, v in jobs.items() if "eval.split=bogus" in k}
    assert [v["status"] for v in ok.values()] == ["done"]
    assert [v["status"] for v in bad.values()] == ["failed"]
    assert "not a split" in next(iter(bad.values()))["error"]
    (ok_dir,) = [sweep / k for k in ok]
    df = pd.read_parquet(ok_dir / "grasps.parquet")
    assert set(df["object"]) == {"box_00"} and set(df["split"]) == {"train"}
    assert (ok_dir / "summary.csv").is_file() and (ok_dir / "run.json").is_file()

    # the same sweep again: the finished job is skipped (its record is untouched), the failed one re-runs
    before = (ok_dir / "job.json").read_text()
    mtime = (ok_dir / "grasps.parquet").stat().st_mtime_ns
    _multirun("fingan.evaluate", *args)
    assert (ok_dir / "job.json").read_text() == before
    assert (ok_dir / "grasps.parquet").stat().st_mtime_ns == mtime
    (bad_name,) = bad
    again = json.loads((sweep / bad_name / "job.json").read_text())
    assert again["status"] == "failed" and again["started"] > next(iter(bad.values()))["started"]


@pytest.mark.slow
def test_submitit_local_sweep_runs_the_same_job(tmp_path):
    sweep = tmp_path / "submitit"
    _multirun(
        "fingan.evaluate",
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=10",
        "hydra.launcher.cpus_per_task=1",
        *BASE,
        "eval.split=train",
        f"hydra.sweep.dir={sweep}",
    )
    jobs = _jobs(sweep)
    assert [v["status"] for v in jobs.values()] == ["done"]
    (job_dir,) = [sweep / k for k in jobs]
    df = pd.read_parquet(job_dir / "grasps.parquet")
    assert set(df["method"]) == {"annealing"} and len(df) > 0
    assert (sweep / ".submitit").is_dir()  # it really went through submitit


def _compose_sweep(name: str, overrides: list[str]):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(SWEEPS), version_base="1.3"):
        return compose(config_name=name, overrides=overrides, return_hydra_config=True)


def test_sweep_files_compose():
    """The sweep files resolve against conf/ (the apps add it to the search path; here it is
    prepended through a hydra.searchpath override)."""
    sp = f"hydra.searchpath=[file://{REPO_ROOT / 'conf'}]"
    cfg = _compose_sweep("loss_ablation", [sp])
    assert cfg.hydra.sweeper.params.loss == "default,no_int,no_cont,no_orient,no_disc"
    assert cfg.hydra.sweep.dir == "multirun/loss_ablation"
    assert cfg.method.name == "multifingan" and "train" in cfg and cfg.loss.variant == "none"
    slurm = _compose_sweep("loss_ablation_slurm", [sp])
    assert slurm.hydra.launcher._target_.endswith("SlurmLauncher")
    assert slurm.hydra.sweeper.params.loss == cfg.hydra.sweeper.params.loss
    base = _compose_sweep("baseline", [sp, "dataset=egad"])
    assert base.method.name == "annealing" and base.hydra.sweeper.params.dataset == "ycb,egad"
    assert str(base.dataset.root).endswith("datasets/egad")
    assert _compose_sweep("baseline", [sp, "dataset=primitives"]).dataset.root is None
