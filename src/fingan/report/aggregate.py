"""Per-object top-k means, computed from the per-grasp rows (summary.csv is only cross-checked).

The paper reports "the mean over the 10 top-ranked grasps per object": per object, all its
grasps across views are ranked by ε (descending) and the best `top_k` are averaged. Sampling time
is per object: the mean over its views of the view's sampling time (the planner has one "view",
-1), so it does not depend on how many of a view's grasps reached the top k.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

KEY = ["method", "variant", "dataset", "split", "object"]
TOPK_METRICS = ["epsilon", "legacy_epsilon", "interpenetration_cm3", "n_contacts", "force_closure_rate"]
OBJECT_METRICS = TOPK_METRICS + ["time_s"]


def _normalized(df: pd.DataFrame) -> pd.DataFrame:
    """Fill optional columns (split, variant, run, ...) unless the frame came through load_frame already."""
    if {"run", "variant", "split", "rank"} <= set(df.columns):
        return df
    from .inputs import load_frame

    return load_frame(df)


def dataset_labels(df: pd.DataFrame) -> dict[tuple[str, str], str]:
    """(dataset, split) -> column label: the dataset name, with ':split' only when a dataset has several."""
    pairs = sorted(set(zip(df["dataset"], df["split"])))
    n_splits: dict[str, int] = {}
    for ds, _ in pairs:
        n_splits[ds] = n_splits.get(ds, 0) + 1
    return {(ds, sp): (f"{ds}:{sp}" if n_splits[ds] > 1 and sp else ds) for ds, sp in pairs}


def select_top_k(df: pd.DataFrame, top_k: int = 10, rank_by: str = "epsilon") -> pd.DataFrame:
    """The `top_k` best grasps of every (run, method, variant, dataset, split, object), best first.

    Ranked by `rank_by` descending (NaN last); ties broken by the stored `rank`, then `view`, then
    row order, so the choice is deterministic. Adds `topk_rank` (0 = best)."""
    if top_k < 1:
        raise ValueError(f"report.top_k must be >= 1, got {top_k}")
    df = _normalized(df)
    if rank_by not in df.columns:
        raise ValueError(f"report.rank_by={rank_by!r} is not a results column; use epsilon or legacy_epsilon")
    work = df.assign(_row=np.arange(len(df)), _score=-df[rank_by].astype(float))
    work = work.sort_values(["run", *KEY, "_score", "rank", "view", "_row"], na_position="last", kind="stable")
    top = work.groupby(["run", *KEY], sort=False).head(top_k).copy()
    top["topk_rank"] = top.groupby(["run", *KEY], sort=False).cumcount()
    return top.drop(columns=["_row", "_score"]).reset_index(drop=True)


def per_object_means(df: pd.DataFrame, top_k: int = 10, rank_by: str = "epsilon") -> pd.DataFrame:
    """One row per (method, variant, dataset, split, object): top-k means of `TOPK_METRICS`, per-object
    sampling time `time_s`, `n_topk` (grasps averaged, < top_k when an object had fewer),
    `n_grasps`, `n_runs` (runs averaged, e.g. seeds) and `label` (the dataset's column label).

    force_closure_rate = fraction of the top-k grasps with ε > 0. Sorted by KEY."""
    df = _normalized(df)
    top = select_top_k(df, top_k, rank_by)
    top = top.assign(force_closure_rate=(top["epsilon"] > 0).astype(float))
    per_run = top.groupby(["run", *KEY], sort=True).agg(
        **{m: (m, "mean") for m in TOPK_METRICS}, n_topk=("epsilon", "size"))
    view_time = df.groupby(["run", *KEY, "view"], sort=True)["time_s"].mean()
    per_run["time_s"] = view_time.groupby(["run", *KEY], sort=True).mean()
    per_run["n_grasps"] = df.groupby(["run", *KEY], sort=True).size()
    per_run = per_run.reset_index()
    out = per_run.groupby(KEY, sort=True).agg(
        **{m: (m, "mean") for m in OBJECT_METRICS}, n_topk=("n_topk", "min"),
        n_grasps=("n_grasps", "sum"), n_runs=("run", "nunique")).reset_index()
    labels = dataset_labels(df)
    out["label"] = [labels[(d, s)] for d, s in zip(out["dataset"], out["split"])]
    return out


def check_summaries(per_obj: pd.DataFrame, summary_files: list[Path], tol: float = 1e-6) -> list[str]:
    """Compare the evaluation's own `summary.csv` top-k means with ours; return one line per mismatch.

    Only objects present in both and the columns ε / interpenetration are compared (the evaluation
    may average time differently). A missing or unreadable file is skipped."""
    notes: list[str] = []
    for path in sorted(summary_files):
        try:
            s = pd.read_csv(path)
        except Exception as exc:  # a broken summary must not stop the report; we recompute anyway
            notes.append(f"{path.parent.name}/summary.csv unreadable ({type(exc).__name__}); ignored")
            continue
        if "variant" not in s.columns:
            s["variant"] = "none"
        from .inputs import normalize_variant

        s["variant"] = [normalize_variant(v) for v in s["variant"]]
        keys = [k for k in ("method", "variant", "dataset", "object") if k in s.columns]
        if len(keys) < 4:
            continue
        s = s.astype({"method": str, "dataset": str, "object": str})
        merged = s.merge(per_obj, on=keys, suffixes=("_summary", ""))
        for col in ("epsilon", "interpenetration_cm3"):
            if f"{col}_summary" not in merged.columns:
                continue
            bad = merged[~np.isclose(merged[f"{col}_summary"], merged[col], rtol=tol, atol=tol, equal_nan=True)]
            for _, r in bad.iterrows():
                notes.append(f"summary.csv disagrees on {col} for {r['method']}/{r['variant']}/{r['dataset']}/"
                             f"{r['object']}: {r[f'{col}_summary']:.6g} there vs {r[col]:.6g} recomputed (used)")
    return notes
