"""Report tables from a hand-made results frame, checked cell by cell; determinism; the Hydra entry.

The frame: 2 methods x 2 datasets x 4 objects x 3 grasps, plus a `no_int` ablation variant on EGAD.
Reports use top_k = 2, so every object's third grasp (ε worst, interpenetration 99 cm³) must never
reach a mean; annealing's EGAD object e4 is missing, so EGAD has 3 pairs.
Expected per-object top-2 means, written out by hand:
  ycb multifingan ε  o1..o4 = 0.8, 0.7, 0.6, 0.5  -> 0.650 ± 0.129
  ycb annealing   ε         = 0.2, 0.2, 0.3, 0.1  -> 0.200 ± 0.082
  legacy ε:  multifingan 0.5, 0.5, 0.4, 0.2 -> 0.400 ± 0.141; annealing 0.8, 0.7, 0.6, 0.9 -> 0.750 ± 0.129
  interpenetration: multifingan 2, 2, 3, 1 -> 2.00 ± 0.82; annealing 0.5, 1, 0.5, 1 -> 0.75 ± 0.29
  time (mean over views): multifingan 1.5, 2, 2, 0.5 -> 1.50 ± 0.71; annealing 30, 32, 28, 30 -> 30.00 ± 1.63
"""

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import scipy.stats

from fingan.report import ReportOptions, build_report, run_report
from fingan.report.aggregate import per_object_means, select_top_k
from fingan.report.tables import to_latex, to_markdown
from fingan.runtime import compose

# object: (ε, legacy ε, interpenetration cm³) of grasps 0..2, and view times (multifingan: views 0, 0, 1)
MFG = {
    "o1": ([0.9, 0.7, 0.1], [0.5, 0.5, 0.9], [1.0, 3.0, 99.0], (1.0, 2.0)),
    "o2": ([0.8, 0.6, 0.2], [0.4, 0.6, 0.9], [2.0, 2.0, 99.0], (1.0, 3.0)),
    "o3": ([0.5, 0.7, 0.0], [0.3, 0.5, 0.9], [4.0, 2.0, 99.0], (2.0, 2.0)),
    "o4": ([0.6, 0.4, 0.3], [0.2, 0.2, 0.9], [1.0, 1.0, 99.0], (0.5, 0.5)),
}
ANN = {  # the planner: one "view" (-1) and one planning time per object
    "o1": ([0.3, 0.1, 0.0], [0.8, 0.8, 0.0], [0.5, 0.5, 99.0], 30.0),
    "o2": ([0.2, 0.2, 0.1], [0.7, 0.7, 0.0], [1.0, 1.0, 99.0], 32.0),
    "o3": ([0.4, 0.2, 0.0], [0.6, 0.6, 0.0], [0.0, 1.0, 99.0], 28.0),
    "o4": ([0.1, 0.1, 0.0], [0.9, 0.9, 0.0], [2.0, 0.0, 99.0], 30.0),
}


def _rows(method, dataset, prefix, table, variant="none", d_eps=0.0, d_int=0.0, skip=()):
    out = []
    for obj, (eps, leg, intp, times) in table.items():
        name = prefix + obj[1:]
        if name in skip:
            continue
        for i in range(3):
            view = -1 if method == "annealing" else (0 if i < 2 else 1)
            t = times if method == "annealing" else times[0 if view == 0 else 1]
            out.append(
                {
                    "method": method,
                    "dataset": dataset,
                    "split": "test",
                    "object": name,
                    "view": view,
                    "rank": i,
                    "epsilon": eps[i] + d_eps,
                    "volume": 0.01,
                    "legacy_epsilon": leg[i],
                    "interpenetration_cm3": intp[i] + d_int,
                    "n_contacts": 3,
                    # a depth that grows with the volume: the execution ranking test below
                    "penetration_depth_mm": intp[i] + d_int,
                    "class": "",
                    "pose_t": [0.0, 0.0, 0.1],
                    "pose_r": [0.0, 0.0, 0.0],
                    "q": [0.0] * 7,
                    "time_s": t,
                    "friction": 1.0,
                    "variant": variant,
                }
            )
    return out


def results(sim=False):
    r = (
        _rows("multifingan", "ycb", "o", MFG)
        + _rows("annealing", "ycb", "o", ANN)
        + _rows("multifingan", "egad", "e", MFG)
        + _rows("annealing", "egad", "e", ANN, skip=("e4",))
        + _rows("multifingan", "egad", "e", MFG, variant="no_int", d_eps=-0.1, d_int=10.0)
    )
    df = pd.DataFrame(r)
    if sim:
        # Simulated on YCB only: success iff ε >= 0.5; failures "no_contact" at ε = 0, else "slipped".
        ycb = df["dataset"] == "ycb"
        df["sim_success"] = pd.Series([None] * len(df), dtype=object)
        df.loc[ycb, "sim_success"] = df.loc[ycb, "epsilon"] >= 0.5
        df["sim_reason"] = ""
        df.loc[ycb & (df["epsilon"] < 0.5), "sim_reason"] = np.where(
            df.loc[ycb & (df["epsilon"] < 0.5), "epsilon"] == 0, "no_contact", "slipped"
        )
        df["sim_protocol"] = np.where(ycb, "shake", None)
        df["sim_time_s"] = np.where(ycb, 1.0 + df["epsilon"], np.nan)  # a known mean per row of Table III
    return df


OPTS = ReportOptions(top_k=2, min_pairs=3)


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    return build_report(results(), None, tmp_path_factory.mktemp("report"), OPTS)


def test_top_k_selection_and_per_object_means():
    df = results()
    top = select_top_k(df, 2)
    assert (top["interpenetration_cm3"] < 50).all()  # the third grasp never makes the top 2
    po = per_object_means(df, 2).set_index(["method", "variant", "dataset", "object"])
    o3 = po.loc[("multifingan", "none", "ycb", "o3")]
    # o3's best two are 0.7 (view 0, 2 cm³) and 0.5 (view 0, 4 cm³).
    assert o3["epsilon"] == pytest.approx(0.6) and o3["interpenetration_cm3"] == pytest.approx(3.0)
    assert o3["time_s"] == pytest.approx(2.0) and o3["n_topk"] == 2
    assert po.loc[("multifingan", "none", "ycb", "o4"), "time_s"] == pytest.approx(0.5)
    assert po.loc[("annealing", "none", "ycb", "o2"), "time_s"] == pytest.approx(32.0)
    # o2's annealing grasps tie at ε = 0.2: the stored rank breaks the tie (ranks 0 and 1, 1 cm³ each).
    assert po.loc[("annealing", "none", "ycb", "o2"), "interpenetration_cm3"] == pytest.approx(1.0)
    assert po.loc[("multifingan", "no_int", "egad", "e1"), "epsilon"] == pytest.approx(0.7)
    assert (po["force_closure_rate"] == 1.0).all()
    # With top_k = 3 the 99 cm³ grasp enters: (1 + 3 + 99) / 3.
    po3 = per_object_means(df, 3).set_index(["method", "variant", "dataset", "object"])
    assert po3.loc[("multifingan", "none", "ycb", "o1"), "interpenetration_cm3"] == pytest.approx(103 / 3)
    assert po3.loc[("multifingan", "none", "ycb", "o3"), "force_closure_rate"] == pytest.approx(2 / 3)


def test_report_under_the_execution_ranking(tmp_path):
    opts = dataclasses.replace(OPTS, rank_by="execution")
    rep = build_report(results(), None, tmp_path, opts)
    po = pd.read_csv(tmp_path / "per_object.csv")
    ranked = po[po["n_topk"] > 0]
    assert len(ranked) and (ranked["penetration_depth_mm"] <= 2.0).all()
    # every grasp of o1 but one is deeper than 2 mm: its mean is over that one
    assert (po["n_topk"] < 2).any()
    assert "execution ranking (penetration depth ≤ 2 mm" in " ".join(rep.tables["table1"].notes)
    assert "execution ranking" in (tmp_path / "README.md").read_text()


def test_table1_cells(report):
    t = report.tables["table1"]
    assert t.groups == [("", 1), ("YCB", 3), ("EGAD", 3)]
    assert t.columns == ["metric", "Annealing", "Multi-FinGAN", "p (n pairs)"] * 1 + [
        "Annealing",
        "Multi-FinGAN",
        "p (n pairs)",
    ]
    expected = {  # row -> (YCB annealing, YCB multifingan, EGAD annealing, EGAD multifingan), bold flags
        0: (
            ("0.200 ± 0.082", False),
            ("0.650 ± 0.129", True),
            ("0.233 ± 0.058", False),
            ("0.650 ± 0.129", True),
        ),
        1: (
            ("0.750 ± 0.129", True),
            ("0.400 ± 0.141", False),
            ("0.700 ± 0.100", True),
            ("0.400 ± 0.141", False),
        ),
        2: (("0.75 ± 0.29", True), ("2.00 ± 0.82", False), ("0.67 ± 0.29", True), ("2.00 ± 0.82", False)),
        # the test rows' depth (mm) equals their volume (cm³)
        3: (("0.75 ± 0.29", True), ("2.00 ± 0.82", False), ("0.67 ± 0.29", True), ("2.00 ± 0.82", False)),
        4: (("30.00 ± 1.63", False), ("1.50 ± 0.71", True), ("30.00 ± 2.00", False), ("1.50 ± 0.71", True)),
        5: (("1.00 ± 0.00", True), ("1.00 ± 0.00", True), ("1.00 ± 0.00", True), ("1.00 ± 0.00", True)),
    }
    labels = [
        "ε-quality (Ferrari–Canny), μ = 1",
        "legacy ε (released code's metric)",
        "interpenetration (cm³)",
        "penetration depth (mm)",
        "sampling time (s)",
        "force-closure rate",
    ]
    for row, cells in expected.items():
        assert t.cell(row, 0).text == labels[row]
        got = [
            t.cell(row, "Annealing", "YCB"),
            t.cell(row, "Multi-FinGAN", "YCB"),
            t.cell(row, "Annealing", "EGAD"),
            t.cell(row, "Multi-FinGAN", "EGAD"),
        ]
        assert [(c.text, c.bold) for c in got] == list(cells), labels[row]
    assert t.cell(0, "Multi-FinGAN", "YCB").value == pytest.approx(0.65)
    # p (n pairs): ε differences 0.6, 0.5, 0.3, 0.4 all positive -> exact 1/16; EGAD 3 pairs -> 1/8.
    assert t.cell(0, "p (n pairs)", "YCB").text == "0.0625 (n=4)"
    assert t.cell(0, "p (n pairs)", "EGAD").text == "0.1250 (n=3)"
    assert t.cell(4, "p (n pairs)", "YCB").text == "0.0625 (n=4)"  # time: all differences negative
    assert t.cell(5, "p (n pairs)", "YCB").text == "—"  # force-closure rate is not in the test family
    objects = t.row_index("objects")
    assert [c.text for c in t.rows[objects]] == ["objects", "4", "4", "4 pairs", "3", "4", "3 pairs"]
    assert len(t.rows) == 7


def test_table1_rendering(report):
    t = report.tables["table1"]
    md = to_markdown(t)
    assert "| ε-quality (Ferrari–Canny), μ = 1 | 0.200 ± 0.082 | **0.650 ± 0.129** | 0.0625 (n=4) |" in md
    assert "YCB · Annealing" in md
    tex = to_latex(t)
    for token in (
        r"\toprule",
        r"\midrule",
        r"\bottomrule",
        r"\multicolumn{3}{c}{YCB}",
        r"\cmidrule(lr){2-4}",
        r"\textbf{0.650 $\pm$ 0.129}",
        r"legacy $\epsilon$ (released code's metric)",
        r"cm$^3$",
    ):
        assert token in tex, token
    assert "±" not in tex and "ε" not in tex


def test_table2_cells(report):
    t = report.tables["table2"]
    assert [r[0].text for r in t.rows] == ["none (full)", "no_int"]
    assert t.groups == [("", 1), ("EGAD", 5)]
    eps, leg, intp = (
        "ε-quality (Ferrari–Canny)",
        "legacy ε (released code's metric)",
        "interpenetration (cm³)",
    )
    assert (t.cell(0, eps).text, t.cell(0, eps).bold) == ("0.650 ± 0.129", True)
    assert (t.cell(1, eps).text, t.cell(1, eps).bold) == ("0.550 ± 0.129", False)
    assert (t.cell(0, intp).text, t.cell(0, intp).bold) == ("2.00 ± 0.82", True)
    assert (t.cell(1, intp).text, t.cell(1, intp).bold) == ("12.00 ± 0.82", False)
    assert t.cell(0, leg).bold and t.cell(1, leg).bold  # equal legacy values: both bold
    # full - no_int = +0.1 on all 4 objects: all tied -> normal approximation, z = 5 / sqrt(150 / 24) = 2.
    p = 1 - scipy.stats.norm.cdf(2.0)
    assert t.cell(1, "p ε-quality (n)").text == f"{p:.4f} (n=4)" == "0.0228 (n=4)"
    assert t.cell(1, "p interpenetration (n)").text == "0.0228 (n=4)"
    assert t.cell(0, "p ε-quality (n)").text == "—"


def test_statistics_family(report):
    tests = report.tests
    assert [(x.family, x.label, x.metric) for x in tests][:4] == [
        ("Table I", "ycb", m) for m in ("epsilon", "legacy_epsilon", "interpenetration_cm3", "time_s")
    ]
    assert len(tests) == 4 + 4 + 2
    by = {(x.family, x.label, x.metric): x for x in tests}
    intp = by[("Table I", "ycb", "interpenetration_cm3")]
    # multifingan - annealing = 1.5, 1.0, 2.5, 0.0: one zero dropped (wilcox), W+ = 6 of 6, H1 "less" -> p = 1.
    assert (intp.result.n_pairs, intp.result.n_zero, intp.result.n_used) == (4, 1, 3)
    assert intp.result.alternative == "less" and intp.result.pvalue == pytest.approx(1.0)
    assert intp.hypothesis == "multifingan < annealing"
    egad = by[("Table I", "egad", "epsilon")]
    assert egad.result.n_pairs == 3 and egad.n_unpaired == 1 and egad.objects == ("e1", "e2", "e3")
    abl = by[("Table II", "egad", "epsilon")]
    assert (abl.treatment, abl.baseline, abl.result.method) == ("none", "no_int", "normal")
    # BH over the whole family of 10 tests.
    from fingan.report.stats import benjamini_hochberg

    np.testing.assert_allclose(
        [x.qvalue for x in tests], benjamini_hochberg([x.result.pvalue for x in tests])
    )
    st = report.tables["statistics"]
    row = [r for r in st.rows if r[0].text == "Table I" and r[1].text == "YCB" and r[2].text.startswith("ε")][
        0
    ]
    cells = dict(zip(st.columns, (c.text for c in row)))
    assert cells["H1"] == "Multi-FinGAN > Annealing" and cells["n pairs"] == "4" and cells["p"] == "0.0625"
    assert cells["p method"] == "exact" and cells["p ≤ α"] == "no" and "α unreachable" in cells["note"]
    row2 = [r for r in st.rows if r[0].text == "Table II"][0]
    assert row2[3].text == "full > no_int"


def test_table3_absent_and_present(tmp_path, report):
    def ycb_eps(method):
        d = results(sim=True)
        return d.loc[(d["dataset"] == "ycb") & (d["method"] == method), "epsilon"]

    t3 = report.tables["table3"]
    assert t3.empty and "No simulation results" in t3.empty and not t3.rows
    assert "No simulation results" in to_markdown(t3) and to_latex(t3).startswith("%")

    t = build_report(results(sim=True), None, tmp_path, OPTS).tables["table3"]
    assert t.empty is None and len(t.rows) == 2  # YCB only: EGAD rows were not simulated
    texts = [[c.text for c in r] for r in t.rows]
    z2 = scipy.stats.norm.ppf(0.975) ** 2
    # 0 of 12 successes: Wilson upper bound = z^2 / (n + z^2).
    assert texts[0] == [
        "YCB",
        "Annealing",
        "shake",
        "pybullet",
        "not recorded",
        "4",
        "12",
        "0",
        "0",
        "0.000",
        f"[0.000, {z2 / (12 + z2):.3f}]",
        "slipped (9)",
        f"{1.0 + ycb_eps('annealing').mean():.2f}",
    ]
    # 7 of 12 (ε >= 0.5: 2 + 2 + 2 + 1).
    ph, n = 7 / 12, 12
    c = (ph + z2 / (2 * n)) / (1 + z2 / n)
    h = math.sqrt(z2) / (1 + z2 / n) * math.sqrt(ph * (1 - ph) / n + z2 / (4 * n * n))
    assert texts[1] == [
        "YCB",
        "Multi-FinGAN",
        "shake",
        "pybullet",
        "not recorded",
        "4",
        "12",
        "0",
        "7",
        "0.583",
        f"[{c - h:.3f}, {c + h:.3f}]",
        "slipped (4)",
        f"{1.0 + ycb_eps('multifingan').mean():.2f}",
    ]
    assert t.rows[1][9].bold and not t.rows[0][9].bold

    # Rows the simulation could not run (sim_error) are counted apart and left out of the rate: 7 of 12
    # still, not 7 of 15; a method with nothing but errors has no rate (and nothing to bold).
    sim = results(sim=True)
    sim = sim[sim["dataset"] == "ycb"].assign(sim_error=False)
    bad = (
        sim[sim["method"] == "multifingan"]
        .head(3)
        .assign(sim_success=False, sim_reason="error", sim_error=True, object="o9", sim_time_s=100.0)
    )
    only_bad = bad.assign(method="other")
    t = build_report(
        results(), None, tmp_path / "err", OPTS, sim_df=pd.concat([sim, bad, only_bad], ignore_index=True)
    ).tables["table3"]
    texts = {r[1].text: [c.text for c in r] for r in t.rows}
    assert texts["Multi-FinGAN"] == [
        "YCB",
        "Multi-FinGAN",
        "shake",
        "pybullet",
        "not recorded",
        "4",
        "12",
        "3",
        "7",
        "0.583",
        f"[{c - h:.3f}, {c + h:.3f}]",
        "slipped (4)",
        f"{1.0 + ycb_eps('multifingan').mean():.2f}",  # the error rows' times are left out too
    ]
    assert texts["other"] == [
        "YCB",
        "other",
        "shake",
        "pybullet",
        "not recorded",
        "0",
        "0",
        "3",
        "0",
        "—",
        "—",
        "—",
        "—",
    ]
    assert t.columns[7] == "errors" and any("sim_error" in n for n in t.notes)


def test_table3_from_separate_simulation_files(tmp_path):
    """report.sim_inputs: Table III from grasps_sim.parquet files (the simulated subset), Tables I-II
    from the full evaluation rows, which are not double counted."""
    from fingan.report.build import find_sim_files

    sim = results(sim=True)
    sim = sim[sim["dataset"] == "ycb"]
    path = tmp_path / "simrun" / "grasps_sim.parquet"
    path.parent.mkdir()
    sim.to_parquet(path)
    assert find_sim_files([tmp_path]) == [path.resolve()]
    with pytest.raises(FileNotFoundError, match="grasps_sim.parquet"):
        find_sim_files([tmp_path / "nothing"])
    both = build_report(results(), None, tmp_path / "out", OPTS, sim_df=pd.read_parquet(path))
    ref = build_report(results(sim=True), None, tmp_path / "ref", OPTS)
    assert [[c.text for c in r] for r in both.tables["table3"].rows] == [
        [c.text for c in r] for r in ref.tables["table3"].rows
    ]
    assert to_markdown(both.tables["table1"]) == to_markdown(ref.tables["table1"])


def _snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def test_rebuild_is_byte_identical(tmp_path, monkeypatch):
    # The shared checkout may turn '-dirty' between two builds; the revision is not what is tested here.
    monkeypatch.setattr("fingan.report.build.git_revision", lambda: "0123abc")
    out = tmp_path / "a"
    first = build_report(results(sim=True), None, out, OPTS)
    snap = _snapshot(out)
    build_report(results(sim=True), None, out, OPTS)
    assert _snapshot(out) == snap
    assert {
        "README.md",
        "table1.md",
        "table1.tex",
        "table2.md",
        "table3.tex",
        "statistics.csv",
        "per_object.csv",
        "figure3_ycb.png",
        "figure3_egad.png",
    } <= set(snap)
    assert sorted(p.name for p in first.files) == sorted(snap)
    png = snap["figure3_ycb.png"]
    assert png.startswith(b"\x89PNG") and b"Software" not in png and b"tIME" not in png
    # Another folder: identical except the README, whose command names the folder.
    other = tmp_path / "b"
    build_report(results(sim=True), None, other, OPTS)
    snap_b = _snapshot(other)
    assert {k: v for k, v in snap_b.items() if k != "README.md"} == {
        k: v for k, v in snap.items() if k != "README.md"
    }
    # A stale figure of a dataset no longer present is removed by the next build.
    build_report(results()[lambda d: d["dataset"] == "ycb"], None, out, OPTS)
    assert not (out / "figure3_egad.png").exists() and (out / "figure3_ycb.png").exists()


def test_best_grasp_pictures_hook(tmp_path):
    calls = []

    def draw(ax, row):
        calls.append((row["method"], row["object"]))
        ax.scatter(*[[v] for v in row["pose_t"]])

    res = build_report(
        results(), None, tmp_path, ReportOptions(top_k=2, min_pairs=3, n_picture_objects=2), drawer=draw
    )
    assert (tmp_path / "best_grasps_ycb.png").is_file()
    # EGAD: e4 has no annealing grasp, so the first two common objects are e1, e2.
    assert calls[:4] == [
        ("annealing", "o1"),
        ("multifingan", "o1"),
        ("annealing", "o2"),
        ("multifingan", "o2"),
    ]
    assert not any("skipped" in n for n in res.notes)

    def broken(ax, row):
        raise RuntimeError("no mesh")

    res = build_report(results(), None, tmp_path / "x", OPTS, drawer=broken)
    assert any("drawer failed" in n and "no mesh" in n for n in res.notes)
    assert not list((tmp_path / "x").glob("best_grasps_*.png"))
    readme = (tmp_path / "x" / "README.md").read_text()
    assert "drawer failed" in readme and "![Figure 3" in readme


def _write_sweep(root):
    df = results()
    jobs = {"0": df[df["method"] == "multifingan"], "1": df[df["method"] == "annealing"]}
    for name, part in jobs.items():
        d = root / name
        (d / ".hydra").mkdir(parents=True)
        part.reset_index(drop=True).to_parquet(d / "grasps.parquet")
        (d / "run.json").write_text(json.dumps({"git_revision": f"rev{name}", "config": {}, "metrics": {}}))
        (d / ".hydra" / "overrides.yaml").write_text(f"- method={part['method'].iloc[0]}\n- profile=quick\n")
    # A summary.csv that disagrees with the grasps: the report recomputes and says so.
    pd.DataFrame(
        [
            {
                "method": "annealing",
                "variant": "none",
                "dataset": "ycb",
                "object": "o1",
                "epsilon": 0.9,
                "interpenetration_cm3": 0.5,
            }
        ]
    ).to_csv(root / "1" / "summary.csv", index=False)


def test_hydra_entry_in_process(tmp_path, report):
    sweep, out, hyd = tmp_path / "sweep", tmp_path / "out", tmp_path / "hydra"
    _write_sweep(sweep)
    cfg = compose(
        "report",
        [
            f"report.sweep_dir={sweep}",
            f"report.out_dir={out}",
            f"output_dir={hyd}",
            "report.top_k=2",
            "report.min_pairs=3",
        ],
    )
    assert cfg.report.alpha == 0.001 and cfg.report.zero_method == "wilcox" and cfg.seed == 0
    res = run_report(cfg)
    # Same numbers as the in-memory build of the same frame.
    for key in ("table1", "table2"):
        assert [[(c.text, c.bold) for c in r] for r in res.tables[key].rows] == [
            [(c.text, c.bold) for c in r] for r in report.tables[key].rows
        ]
    record = json.loads((hyd / "run.json").read_text())
    assert record["metrics"]["n_runs"] == 2 and record["metrics"]["n_tests"] == 10
    assert record["config"]["report"]["top_k"] == 2
    readme = (out / "README.md").read_text()
    assert "| 0 | `rev0` | method=multifingan profile=quick |" in readme
    assert "| 1 | `rev1` | method=annealing profile=quick |" in readme
    assert "report.top_k=2" in readme and "zero_method = `wilcox`" in readme
    assert "report.rank_by=epsilon" in readme  # a rerun of the command gets the same ranking
    assert "summary.csv disagrees on epsilon for annealing/none/ycb/o1: 0.9 there vs 0.2 recomputed" in readme
    assert "## Table I" in readme and "![Figure 3" in readme
    # report.inputs: the same two runs by folder.
    cfg2 = compose(
        "report",
        [
            f"report.inputs=[{sweep / '0'},{sweep / '1'}]",
            f"report.out_dir={tmp_path / 'out2'}",
            f"output_dir={hyd}",
            "report.top_k=2",
            "report.min_pairs=3",
        ],
    )
    assert (run_report(cfg2).out_dir / "table1.md").read_bytes() == (out / "table1.md").read_bytes()


def test_default_out_dir_is_the_run_folder_not_the_committed_reports(tmp_path, monkeypatch):
    sweep, run, cwd = tmp_path / "sweep", tmp_path / "run", tmp_path / "repo"
    _write_sweep(sweep)
    cwd.mkdir()
    monkeypatch.chdir(cwd)  # `python -m fingan.report` from the repository root
    cfg = compose(
        "report",
        [
            f"report.sweep_dir={sweep}",
            f"output_dir={run}",
            "report.top_k=2",
            "report.min_pairs=3",
            "report.figures=false",
        ],
    )
    assert cfg.report.out_dir is None
    res = run_report(cfg)
    assert res.out_dir == run and (run / "table1.md").is_file() and (run / "run.json").is_file()
    assert not (cwd / "reports").exists()
    assert f"report.out_dir={run}" in (run / "README.md").read_text()  # the README names where it went
    # the committed reports/ only when named
    named = run_report(
        compose(
            "report",
            [
                f"report.sweep_dir={sweep}",
                f"output_dir={run}",
                "report.top_k=2",
                "report.min_pairs=3",
                "report.figures=false",
                "report.out_dir=reports",
            ],
        )
    )
    assert named.out_dir.resolve() == (cwd / "reports").resolve()
    assert (cwd / "reports" / "table1.md").is_file()


def test_errors_name_the_fix(tmp_path):
    with pytest.raises(ValueError, match="report.inputs"):
        run_report(compose("report", [f"output_dir={tmp_path}"]))
    with pytest.raises(FileNotFoundError, match="no grasps.parquet"):
        run_report(compose("report", [f"report.sweep_dir={tmp_path}", f"output_dir={tmp_path}"]))
    bad = tmp_path / "bad"
    bad.mkdir()
    results().drop(columns=["epsilon"]).to_parquet(bad / "grasps.parquet")
    with pytest.raises(ValueError, match=r"lacks columns \['epsilon'\]"):
        run_report(compose("report", [f"report.inputs=[{bad}]", f"output_dir={tmp_path}"]))
    with pytest.raises(ValueError, match="zero_method"):
        run_report(
            compose("report", [f"report.inputs=[{bad}]", "report.zero_method=drop", f"output_dir={tmp_path}"])
        )


@pytest.mark.slow
def test_command_line(tmp_path):
    sweep = tmp_path / "sweep"
    _write_sweep(sweep)
    cmd = [
        sys.executable,
        "-m",
        "fingan.report",
        f"report.sweep_dir={sweep}",
        f"report.out_dir={tmp_path / 'out'}",
        "report.top_k=2",
        "report.min_pairs=3",
        "report.figures=false",
        f"hydra.run.dir={tmp_path / 'h'}",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "report: tables and figures in" in proc.stdout
    assert (tmp_path / "h" / "run.json").is_file() and (tmp_path / "out" / "table1.tex").is_file()


def test_runs_of_one_object_are_averaged_and_rank_by_is_honoured():
    a = results()
    b = a.copy()
    b["epsilon"] = b["epsilon"] + 0.1  # a second seed, uniformly better
    both = pd.concat([a.assign(run="seed0"), b.assign(run="seed1")], ignore_index=True)
    po = per_object_means(both, 2).set_index(["method", "variant", "dataset", "object"])
    row = po.loc[("multifingan", "none", "ycb", "o1")]
    assert row["epsilon"] == pytest.approx((0.8 + 0.9) / 2) and row["n_runs"] == 2 and row["n_grasps"] == 6
    # Ranked by the legacy metric, o3's top two are grasps 2 (legacy 0.9, ε 0.0) and 1 (0.5, ε 0.7).
    po_leg = per_object_means(a, 2, rank_by="legacy_epsilon").set_index(
        ["method", "variant", "dataset", "object"]
    )
    assert po_leg.loc[("multifingan", "none", "ycb", "o3"), "epsilon"] == pytest.approx(0.35)
    assert po_leg.loc[("multifingan", "none", "ycb", "o3"), "force_closure_rate"] == pytest.approx(0.5)


# ---- inputs that must not give a silent wrong result -------------------------------------------------


def test_mixed_friction_is_split_by_mu(tmp_path):
    """Results at μ = 1 and μ = 0.5 (ε halved): never pooled, each μ its own column group with its own
    tests and bold marks; methods evaluated at different μ are not compared at all."""
    a = results()
    b = results().assign(friction=0.5)
    b["epsilon"] = b["epsilon"] * 0.5
    res = build_report(pd.concat([a, b], ignore_index=True), None, tmp_path / "split", OPTS)
    t1 = res.tables["table1"]
    assert [g for g, _ in t1.groups] == ["", "YCB, μ = 0.5", "YCB, μ = 1", "EGAD, μ = 0.5", "EGAD, μ = 1"]
    ref = build_report(a, None, tmp_path / "ref", OPTS).tables["table1"]
    for row in range(5):  # the μ = 1 block is the μ = 1 report, cell for cell
        for meth in ("Annealing", "Multi-FinGAN", "p (n pairs)"):
            got, want = t1.cell(row, meth, "YCB, μ = 1"), ref.cell(row, meth, "YCB")
            assert (got.text, got.bold) == (want.text, want.bold)
    assert t1.cell(0, "Multi-FinGAN", "YCB, μ = 0.5").text == "0.325 ± 0.065"
    assert sorted({t.label for t in res.tests if t.family == "Table I"}) == [
        "egad@0.5",
        "egad@1",
        "ycb@0.5",
        "ycb@1",
    ]
    assert all(
        t.result.n_pairs == (4 if t.label.startswith("ycb") else 3)
        for t in res.tests
        if t.family == "Table I"
    )
    assert (res.per_object["n_runs"] == 1).all() and set(res.per_object["mu"]) == {"0.5", "1"}
    assert any("nothing is compared across μ" in n for n in res.notes)
    readme = (tmp_path / "split" / "README.md").read_text()
    assert "YCB, μ = 0.5 · Annealing" in readme

    # Annealing at μ = 1, Multi-FinGAN at μ = 0.5: no p-value, no winner.
    mixed = pd.concat([a[a["method"] == "annealing"], b[b["method"] == "multifingan"]], ignore_index=True)
    res = build_report(mixed, None, tmp_path / "apart", OPTS)
    assert not [t for t in res.tests if t.family == "Table I"]
    assert not any(c.bold for r in res.tables["table1"].rows for c in r)
    assert "p (n pairs)" not in res.tables["table1"].columns


def test_unreadable_parquet_skips_its_run_and_is_listed(tmp_path, report):
    sweep, out, hyd = tmp_path / "sweep", tmp_path / "out", tmp_path / "hydra"
    _write_sweep(sweep)
    (sweep / "2").mkdir()
    (sweep / "2" / "grasps.parquet").write_bytes(b"PAR1 truncated by a killed job")
    bad_sim = tmp_path / "sim" / "grasps_sim.parquet"
    bad_sim.parent.mkdir()
    bad_sim.write_bytes(b"not a parquet")
    cfg = compose(
        "report",
        [
            f"report.sweep_dir={sweep}",
            f"report.out_dir={out}",
            f"output_dir={hyd}",
            "report.top_k=2",
            "report.min_pairs=3",
            "report.figures=false",
            f"report.sim_inputs=[{bad_sim}]",
        ],
    )
    with pytest.warns(UserWarning) as caught:
        res = run_report(cfg)
    messages = " | ".join(str(w.message) for w in caught if "skipping" in str(w.message))
    assert f"skipping {sweep / '2' / 'grasps.parquet'}: grasps.parquet unreadable" in messages
    assert f"skipping {bad_sim}: grasps_sim.parquet unreadable (ArrowInvalid" in messages
    for key in ("table1", "table2"):  # the two readable runs, as before
        assert [[c.text for c in r] for r in res.tables[key].rows] == [
            [c.text for c in r] for r in report.tables[key].rows
        ]
    readme = (out / "README.md").read_text()
    assert "| 2 | `unknown` | not recorded | skipped: grasps.parquet unreadable (" in readme
    assert (
        "- run 2: grasps.parquet unreadable (" in readme
        and f"- {bad_sim}: grasps_sim.parquet unreadable" in readme
    )
    record = json.loads((hyd / "run.json").read_text())["metrics"]
    assert (
        record["n_runs"] == 2
        and record["skipped_runs"] == ["2"]
        and record["skipped_inputs"] == [str(bad_sim)]
    )
    # Nothing readable: one error naming the runs.
    only = tmp_path / "only"
    (only / "x").mkdir(parents=True)
    (only / "x" / "grasps.parquet").write_bytes(b"junk")
    with (
        pytest.warns(UserWarning),
        pytest.raises(ValueError, match="no readable grasps.parquet.*x: grasps.parquet"),
    ):
        run_report(compose("report", [f"report.sweep_dir={only}", f"output_dir={hyd}"]))


def test_summary_mismatch_says_it_is_because_of_top_k(tmp_path):
    from fingan.report.aggregate import check_summaries
    from fingan.report.inputs import find_grasp_files, load_results, run_folders

    sweep = tmp_path / "sweep"
    _write_sweep(sweep)  # run 1's summary.csv says 0.9 for annealing/ycb/o1; its top-2 mean is 0.2
    files = find_grasp_files(sweep_dir=sweep)
    df, _ = load_results(files, root=sweep)
    dirs = run_folders(files, sweep)
    summary = [sweep / "1" / "summary.csv"]
    (sweep / "1" / "run.json").write_text(json.dumps({"git_revision": "rev1", "metrics": {"top_k": 10}}))
    notes = check_summaries(df, summary, top_k=2, run_dirs=dirs)
    assert notes == [
        "1/summary.csv: 1 per-object mean(s) differ from the recomputed ones because of top_k: "
        "summary.csv averages each object's 10 best grasps (eval.top_k=10), this report its 2 best "
        "(report.top_k=2); the report's own means are used"
    ]
    assert (
        "because of rank_by"
        in check_summaries(df, summary, top_k=10, rank_by="legacy_epsilon", run_dirs=dirs)[0]
    )
    # Same top_k: a real disagreement, value by value.
    (sweep / "1" / "run.json").write_text(
        json.dumps({"git_revision": "rev1", "config": {"eval": {"top_k": 2}}})
    )
    notes = check_summaries(df, summary, top_k=2, run_dirs=dirs)
    assert notes == [
        "summary.csv disagrees on epsilon for annealing/none/ycb/o1: 0.9 there vs 0.2 recomputed "
        "(used; both with top_k=2)"
    ]


def test_readme_names_inputs_relative_to_the_repository(tmp_path):
    from fingan.paths import REPO_ROOT, shared_dir
    from fingan.report.inputs import RunInfo

    runs = [
        RunInfo(
            run="trained_ycb",
            git_revision="abc",
            n_rows=len(results()),
            overrides=(
                "method=multifingan",
                "checkpoint=/tmp/exp/ycbint",
                f"dataset.root={shared_dir() / 'datasets' / 'ycb'}",
                f"data.root={REPO_ROOT / 'data' / 'cache' / 'datasets' / 'ycb-1'}",
            ),
        )
    ]
    opts = ReportOptions(
        top_k=2,
        min_pairs=3,
        figures=False,
        inputs=[str(REPO_ROOT / "multirun" / "shared" / "a")],
        sim_inputs=[str(shared_dir() / "sims" / "b")],
    )
    build_report(results(), runs, tmp_path, opts)
    readme = (tmp_path / "README.md").read_text()
    assert (
        "| trained_ycb | `abc` | method=multifingan checkpoint=/tmp/exp/ycbint dataset.root=../shared/datasets/ycb "
        "data.root=data/cache/datasets/ycb-1 |"
    ) in readme
    assert "report.inputs=[multirun/shared/a] report.sim_inputs=[../shared/sims/b]" in readme
    assert str(REPO_ROOT) not in readme.replace(str(tmp_path), "") and str(shared_dir()) not in readme
    assert (
        "machine paths outside the repository and ../shared (another user cannot rerun these as given): "
        "checkpoint=/tmp/exp/ycbint (trained_ycb)"
    ) in readme


def test_tables_state_the_planner_budget(tmp_path):
    df = results()
    df["run"] = np.where(df["method"] == "annealing", "planner", "model")
    (tmp_path / "planner").mkdir()
    (tmp_path / "planner" / "run.json").write_text(json.dumps({"metrics": {"steps": 3000}}))
    rep = build_report(df, None, tmp_path / "out", OPTS, run_dirs={"planner": tmp_path / "planner"})
    assert any("3000 annealing steps per object" in n and "75000" in n for n in rep.tables["table1"].notes)
