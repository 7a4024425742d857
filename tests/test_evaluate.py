"""The evaluation protocol in process (tiny profile): the grasps.parquet schema, ranks per view,
summary.csv against an independent recomputation and the report's own aggregation, failure
isolation and per-object resume; Multi-FinGAN from a tiny checkpoint of the trainer.
(fingan.results' ranking and summary on hand-made rows: tests/test_results.py.)"""

from __future__ import annotations

import json
import os

os.environ.setdefault("FINGAN_SDF_COMPILE", "0")

import numpy as np
import pandas as pd
import pytest

from fingan.evaluation import run_evaluate
from fingan.results import GRASP_COLUMNS, SUMMARY_COLUMNS
from fingan.runtime import compose


def _cfg(*extra):
    return compose("evaluate", ["profile=tiny", "dataset=primitives", "tracking=none", *extra])


def _reference_summary(df: pd.DataFrame, k: int) -> dict[str, dict[str, float]]:
    """Slow reference: per object, plain Python sort of its rows by epsilon (desc), keep k."""
    out = {}
    for name in sorted(set(df["object"])):
        rows = [r for _, r in df[df["object"] == name].iterrows()]
        rows.sort(key=lambda r: (-r["epsilon"], r["rank"], r["view"]))
        top = rows[:k]
        views = sorted({r["view"] for r in rows})
        out[name] = {
            "epsilon": sum(r["epsilon"] for r in top) / len(top),
            "legacy_epsilon": sum(r["legacy_epsilon"] for r in top) / len(top),
            "interpenetration_cm3": sum(r["interpenetration_cm3"] for r in top) / len(top),
            "n_contacts": sum(r["n_contacts"] for r in top) / len(top),
            "force_closure_rate": sum(r["epsilon"] > 0 for r in top) / len(top),
            "time_s": float(np.mean([np.mean([r["time_s"] for r in rows if r["view"] == v]) for v in views])),
            "n_grasps": len(rows),
            "n_views": len(views),
        }
    return out


def _check_outputs(out, *, method: str, top_k: int):
    df = pd.read_parquet(out / "grasps.parquet")
    assert tuple(df.columns) == GRASP_COLUMNS
    assert len(df) > 0 and set(df["method"]) == {method}
    for (obj, view), g in df.groupby(["object", "view"]):
        assert sorted(g["rank"]) == list(range(len(g)))  # 0 = best, one rank per grasp
        eps = g.sort_values("rank")["epsilon"].to_numpy()
        assert np.all(np.diff(eps) <= 0), (obj, view)  # ranked by epsilon
        assert g["time_s"].nunique() == 1 and g["time_s"].iloc[0] > 0  # one timed call per view
    for col in ("pose_t", "pose_r"):
        assert all(len(v) == 3 for v in df[col])
    assert all(len(v) == 7 for v in df["q"])
    assert set(df["friction"]) == {0.5}
    s = pd.read_csv(out / "summary.csv", keep_default_na=False)
    assert tuple(s.columns) == SUMMARY_COLUMNS
    ref = _reference_summary(df, top_k)
    assert sorted(s["object"]) == sorted(ref)
    for _, row in s.iterrows():
        r = ref[row["object"]]
        for c in (
            "epsilon",
            "legacy_epsilon",
            "interpenetration_cm3",
            "n_contacts",
            "force_closure_rate",
            "time_s",
        ):
            assert row[c] == pytest.approx(r[c], rel=1e-9, abs=1e-12), (row["object"], c)
        assert row["n_grasps"] == r["n_grasps"] and row["n_views"] == r["n_views"]
        assert row["n_topk"] == min(top_k, r["n_grasps"])
    # the report stage computes the same per-object numbers from the rows
    from fingan.report.aggregate import per_object_means

    po = per_object_means(df, top_k=top_k).set_index("object")
    for _, row in s.iterrows():
        for c in ("epsilon", "interpenetration_cm3", "force_closure_rate", "time_s"):
            assert po.loc[row["object"], c] == pytest.approx(row[c], rel=1e-9, abs=1e-12)
    run = json.loads((out / "run.json").read_text())
    assert run["metrics"]["n_objects"] == len(s) and run["metrics"]["n_grasps"] == len(df)
    return df, s, run


def test_annealing_evaluation_failure_isolation_resume_and_schema(tmp_path, monkeypatch):
    from fingan.evaluation import protocol

    cfg = _cfg("method=annealing")
    out = tmp_path / "ann"
    real = protocol.AnnealingMethod.run
    calls: list[str] = []

    def flaky(self, obj, seed):
        calls.append(obj.name)
        if obj.name.endswith("_03"):
            raise RuntimeError("synthetic failure")
        return real(self, obj, seed)

    # 1. one object fails: recorded, skipped, the other one is evaluated
    monkeypatch.setattr(protocol.AnnealingMethod, "run", flaky)
    m = run_evaluate(cfg, out)
    assert list(m["failed"]) == ["unseen/box_03"] and "synthetic failure" in m["failed"]["unseen/box_03"]
    assert m["n_objects"] == 1 and set(pd.read_parquet(out / "grasps.parquet")["object"]) == {"box_00"}

    # 2. the same config again: the finished object is reused, only the failed one runs
    calls.clear()

    def counted(self, obj, seed):
        calls.append(obj.name)
        return real(self, obj, seed)

    monkeypatch.setattr(protocol.AnnealingMethod, "run", counted)
    m = run_evaluate(cfg, out)
    assert calls == ["box_03"] and m["n_failed"] == 0
    df, s, run = _check_outputs(out, method="annealing", top_k=int(cfg.eval.top_k))
    assert set(df["view"]) == {-1} and set(df["variant"]) == {""} and set(df["class"]) == {""}
    assert set(zip(df["split"], df["object"])) == {("train", "box_00"), ("unseen", "box_03")}
    assert m["steps"] == int(cfg.baseline.steps)
    assert df.groupby("object").size().max() <= int(cfg.baseline.keep_best)

    # 3. a changed config starts afresh (the finished objects belong to another config)
    calls.clear()
    run_evaluate(_cfg("method=annealing", "eval.objects=[box_00]"), out)
    assert calls == ["box_00"]


def test_split_selection_and_bad_split():
    from fingan.evaluation import evaluation_objects

    ds = _cfg().dataset
    got = [(s, objs.names) for s, objs in evaluation_objects(ds, "unseen", {"unseen": 2})]
    assert got == [("unseen", ["box_03", "capsule_03"])]
    got = [(s, objs.names) for s, objs in evaluation_objects(ds, "all", None, ["box_00", "box_03"])]
    assert got == [("train", ["box_00"]), ("unseen", ["box_03"])]
    with pytest.raises(ValueError, match="not a split"):
        list(evaluation_objects(ds, "bogus"))


def test_multifingan_needs_a_checkpoint(tmp_path):
    with pytest.raises(ValueError, match="checkpoint"):
        run_evaluate(_cfg("method=multifingan"), tmp_path)


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory, synthetic_dataset):
    """A two-step training run of the trainer's tiny profile on the synthetic dataset (conftest)."""
    from fingan.model.training import run_train

    base = tmp_path_factory.mktemp("mf")
    run_train(
        compose(
            "train",
            [
                "profile=tiny",
                "tracking=none",
                "dataset=primitives",
                f"data.root={synthetic_dataset}",
                f"output_dir={base / 'train'}",
                "progress=false",
                "val.every=0",
                "loss=no_int",
            ],
        )
    )
    return base / "train"


def test_multifingan_evaluation_schema_views_and_variant(tiny_checkpoint, tmp_path):
    cfg = _cfg(
        "method=multifingan",
        f"checkpoint={tiny_checkpoint}",
        "eval.n_views=2",
        "eval.grasps_per_view=3",
        "eval.top_k=4",
    )
    m = run_evaluate(cfg, tmp_path / "mf")
    df, s, run = _check_outputs(tmp_path / "mf", method="multifingan", top_k=4)
    assert set(df["variant"]) == {"no_int"}  # from the checkpoint's loss config
    assert df.groupby("object").size().tolist() == [2 * 3, 2 * 3]
    assert set(df["view"]) == {0, 1}
    from fingan.model.classes import GRASP_CLASSES

    assert set(df["class"]) <= set(GRASP_CLASSES)
    # the synthetic dataset's manifest records no render settings: the views come from this config's
    assert m["render_from"] == "config" and m["render"]["width"] == int(cfg.render.width)
    from fingan.evaluation import MultiFinGANMethod, object_seed

    meth = MultiFinGANMethod(cfg)
    assert meth.view_seed("box_00") == object_seed(int(cfg.eval.view_seed), "box_00")
    assert meth.view_seed("box_00") != object_seed(0, "box_00")  # the generator's lattice (seed 0)


def test_multifingan_renders_with_the_training_data_settings(tiny_checkpoint, tmp_path):
    """The evaluation renders fresh views with the render settings the checkpoint's training data
    recorded in its manifest, and says so; without them it falls back to `render` and says that."""
    import shutil

    from omegaconf import OmegaConf

    from fingan.evaluation import MultiFinGANMethod

    cfg = _cfg("method=multifingan", f"checkpoint={tiny_checkpoint}")
    meth = MultiFinGANMethod(cfg)
    root = tmp_path / "ds"
    shutil.copytree(meth.ck["data_root"], root)
    manifest = json.loads((root / "manifest.json").read_text())
    assert "render" not in manifest["config"]
    meth.ck["data_root"] = str(root)
    assert meth._render_settings()[2] == "config"  # nothing recorded: the fallback is named
    manifest["config"]["render"] = {
        **OmegaConf.to_container(cfg.render, resolve=True),
        "width": 48,
        "height": 40,
    }
    manifest["config"]["seed"] = 7
    (root / "manifest.json").write_text(json.dumps(manifest))
    render, seed, source = meth._render_settings()
    assert source == str(root / "manifest.json") and seed == 7
    assert (render.width, render.height) == (48, 40)
    # a config that asks for its own render settings gets them, named as such
    own = MultiFinGANMethod(
        _cfg("method=multifingan", f"checkpoint={tiny_checkpoint}", "method.render_from=config")
    )
    own.ck["data_root"] = str(root)
    render, seed, source = own._render_settings()
    assert source == "config" and seed is None and render.width == int(cfg.render.width)


def test_a_done_evaluation_whose_parquet_was_truncated_is_redone(tmp_path, caplog):
    from fingan.evaluate import main

    out = tmp_path / "ann"
    cfg = _cfg("method=annealing", "eval.objects=[box_00]", f"output_dir={out}")
    main(cfg)
    gp = out / "grasps.parquet"
    rows = pd.read_parquet(gp)
    before = (out / "job.json").read_text()
    main(cfg)  # intact: skipped
    assert (out / "job.json").read_text() == before
    gp.write_bytes(gp.read_bytes()[: gp.stat().st_size // 2])
    with caplog.at_level("WARNING", logger="fingan.jobs"):
        main(cfg)
    assert any(
        "grasps.parquet differs from the checksum recorded in job.json" in r.getMessage()
        for r in caplog.records
    )
    pd.testing.assert_frame_equal(pd.read_parquet(gp), rows)  # rebuilt (from the finished objects)


def test_an_evaluation_of_a_replaced_checkpoint_is_redone(tiny_checkpoint, tmp_path, monkeypatch, caplog):
    import shutil

    import torch

    from fingan.evaluate import main
    from fingan.evaluation import protocol
    from fingan.runtime import write_sha256_sidecar

    run = tmp_path / "train"
    shutil.copytree(tiny_checkpoint, run)
    out = tmp_path / "mf"
    cfg = _cfg("method=multifingan", f"checkpoint={run}", "eval.objects=[box_00]", f"output_dir={out}")
    calls: list[str] = []
    real = protocol.MultiFinGANMethod.run

    def counted(self, obj, seed):
        calls.append(obj.name)
        return real(self, obj, seed)

    monkeypatch.setattr(protocol.MultiFinGANMethod, "run", counted)
    main(cfg)
    main(cfg)
    assert calls == ["box_00"]  # the second run skipped the finished job
    ck_path = run / "checkpoints" / "last.pt"
    ck = torch.load(ck_path, weights_only=True)
    ck["model"] = {k: v + 0.01 if v.is_floating_point() else v for k, v in ck["model"].items()}
    torch.save(ck, ck_path)  # retrained in place: same path, another model
    write_sha256_sidecar(ck_path)
    with caplog.at_level("WARNING", logger="fingan.jobs"):
        main(cfg)
    assert any("last.pt changed since it ran" in r.getMessage() for r in caplog.records)
    assert calls == ["box_00", "box_00"]  # its finished objects belonged to the old checkpoint
