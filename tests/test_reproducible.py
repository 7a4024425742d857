"""End-to-end reproducibility: the tiny pipeline run twice from empty caches on the default data
(one run generating serially, the other with two worker processes) gives identical result files.

Only wall-clock times may differ: the `time_s` and `sim_time_s` columns, the sampling-time rows of
the tables and their time columns (Table III's simulation time per grasp).
"""

from __future__ import annotations


import numpy as np
import pandas as pd
import pytest

TIME_COLUMNS = ("time_s",)


def _run(root, n_jobs: int):
    from fingan.pipeline import run_pipeline
    from fingan.runtime import compose

    ov = [
        "profile=tiny",
        "tracking=none",
        f"pipeline.out_dir={root / 'out'}",
        f"pipeline.report_dir={root / 'reports'}",
        f"pipeline.overrides.generate=['generate.cache_dir={root / 'cache'}','generate.n_jobs={n_jobs}']",
        f"pipeline.overrides.simulate=['sim.n_jobs={n_jobs}','sim.cache_dir={root / 'collision'}']",
        "pipeline.simulate.top_k=1",  # one grasp per object and method: the simulation's determinism
    ]
    res = run_pipeline(compose("pipeline", ov), overrides=["tracking=none"])
    assert res["failed"] == [], res
    return root


def _without_times(text: str) -> list[str]:
    """The lines of a report file without wall-clock times: lines that name a time are left out, and
    so are the cells of a table column whose header names one (Markdown `|` or LaTeX `&` rows of the
    header's width)."""
    out, drop = [], None  # drop: (separator, cells per row, indices of the time columns)
    for line in text.splitlines():
        if "time" in line.lower():
            for sep in ("|", "&"):
                cells = line.split(sep)
                hit = [i for i, c in enumerate(cells) if "time" in c.lower()]
                if len(cells) > 2 and hit:
                    drop = (sep, len(cells), hit)
                    break
            continue
        if drop is not None and len(line.split(drop[0])) == drop[1]:
            line = drop[0].join(c for i, c in enumerate(line.split(drop[0])) if i not in drop[2])
        out.append(line)
    return out


@pytest.mark.slow
def test_tiny_pipeline_twice_gives_identical_results(tmp_path, monkeypatch):
    monkeypatch.setenv("FINGAN_SDF_COMPILE", "0")
    monkeypatch.setenv("FINGAN_CACHE", str(tmp_path / "fingan_cache"))  # SDF grids built anew
    a = _run(tmp_path / "a", n_jobs=1)
    monkeypatch.setenv("FINGAN_CACHE", str(tmp_path / "fingan_cache_b"))
    b = _run(tmp_path / "b", n_jobs=2)

    # the generated dataset: every array of every object, bitwise
    objs_a = sorted((a / "cache").rglob("objects/*.npz"))
    assert objs_a and [p.name for p in objs_a] == [
        p.name for p in sorted((b / "cache").rglob("objects/*.npz"))
    ]
    for pa in objs_a:
        pb = next((b / "cache").rglob(f"objects/{pa.name}"))
        with np.load(pa) as za, np.load(pb) as zb:
            assert sorted(za.files) == sorted(zb.files)
            for k in za.files:
                assert np.array_equal(za[k], zb[k]), (pa.name, k)

    # the evaluation rows of both methods
    for m in ("multifingan", "annealing"):
        rel = f"out/evaluate/random_urdfs/{m}/grasps.parquet"
        ga, gb = pd.read_parquet(a / rel), pd.read_parquet(b / rel)
        assert len(ga) > 0
        cols = [c for c in ga.columns if c not in TIME_COLUMNS]
        pd.testing.assert_frame_equal(ga[cols], gb[cols], check_exact=True)

    # the simulated outcomes (serial and with two worker processes)
    sims = sorted(p.relative_to(a) for p in (a / "out" / "simulate").rglob("grasps_sim.parquet"))
    assert len(sims) == 2
    for rel in sims:
        sa, sb = pd.read_parquet(a / rel), pd.read_parquet(b / rel)
        cols = [c for c in sa.columns if c not in (*TIME_COLUMNS, "sim_time_s")]
        pd.testing.assert_frame_equal(sa[cols], sb[cols], check_exact=True)

    # the report's tables and statistics
    names = sorted(
        p.name
        for p in (a / "reports").iterdir()
        if p.suffix in (".md", ".tex", ".csv") and p.name != "README.md"
    )
    assert {"table1.md", "table3.md", "calibration.md", "statistics.csv", "per_object.csv"} <= set(names)
    for name in names:
        ta, tb = (a / "reports" / name).read_text(), (b / "reports" / name).read_text()
        if name == "per_object.csv":
            pa, pb = pd.read_csv(a / "reports" / name), pd.read_csv(b / "reports" / name)
            cols = [c for c in pa.columns if c not in TIME_COLUMNS]
            pd.testing.assert_frame_equal(pa[cols], pb[cols], check_exact=True)
        else:
            assert _without_times(ta) == _without_times(tb), name
