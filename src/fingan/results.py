"""Grasp results: the column list, record -> table, the ranking, top-k and the per-object summary.

Every results table holds one row per grasp (docs/conventions.md, "Results"): the evaluation's
`grasps.parquet` (exactly `GRASP_COLUMNS`), `python -m fingan.sample`'s `grasps.parquet`, the
planner's `candidates.parquet`; the report and the simulator read them. Their columns come in the
order of `COLUMNS`, a producer's own extras after them (`grasp_table`).

- Ranking (`rank_order`, `rank_in_groups`, `rank_per_view`): within a group (an object's view),
  epsilon descending (NaN last), ties by a tiebreak ascending (interpenetration for sampled grasps,
  the planner's energy for its candidates; NaN last), then the producer's order; rank 0 = best.
- Top-k (`top_k`): per key (an object), the k best rows by a column (descending; `rank`
  ascending, unranked rows, rank < 0, last), ties by `rank`, `view`, then row order.
- Summary (`summarize`): per key, the means over the top-k grasps by epsilon across all views of
  `TOPK_MEANS` and the force-closure rate (the fraction of them with epsilon > 0), the sampling
  time (the mean over views of each view's time), and the counts `SUMMARY_COLUMNS` name.
- Simulated rows (`error_rows`): the rows `python -m fingan.simulate` could not simulate.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import pandas as pd
import torch

from .grasp import GraspRecord

# Every column a results table may hold, in table order (docs/conventions.md, "Results").
COLUMNS: tuple[str, ...] = (
    "method",
    "variant",
    "dataset",
    "split",
    "object",
    "view",
    "rank",
    "epsilon",
    "volume",
    "legacy_epsilon",
    "interpenetration_cm3",
    "n_contacts",
    "class",
    "pose_t",
    "pose_r",
    "q",
    "q_open",
    "time_s",
    "friction",
)
# The exact schema of the evaluation's grasps.parquet.
GRASP_COLUMNS: tuple[str, ...] = tuple(c for c in COLUMNS if c != "q_open")
# A results table's per-object key and the per-object summary (summary.csv).
SUMMARY_KEY: tuple[str, ...] = ("method", "variant", "dataset", "split", "object")
TOPK_MEANS: tuple[str, ...] = ("epsilon", "legacy_epsilon", "interpenetration_cm3", "n_contacts")
SUMMARY_METRICS: tuple[str, ...] = (
    "n_views",
    "n_grasps",
    "n_topk",
    *TOPK_MEANS,
    "time_s",
    "force_closure_rate",
)
SUMMARY_COLUMNS: tuple[str, ...] = SUMMARY_KEY + SUMMARY_METRICS
# The columns `GraspRecord.rows()` gives.
RECORD_COLUMNS: tuple[str, ...] = (
    "epsilon",
    "volume",
    "legacy_epsilon",
    "interpenetration_cm3",
    "n_contacts",
    "pose_t",
    "pose_r",
    "q",
    "q_open",
    "friction",
)

# `sim_reason` of a row that could not be simulated (`python -m fingan.simulate`, its `sim_error` column).
SIM_ERROR_REASON = "error"

_STRING_COLUMNS = (
    "method",
    "variant",
    "dataset",
    "split",
    "object",
    "class",
    "pose_t",
    "pose_r",
    "q",
    "q_open",
)
_INT_COLUMNS = ("view", "rank", "n_contacts")


# ----------------------------------------------------------------------------------------------
# Record -> table
# ----------------------------------------------------------------------------------------------


def empty_table(columns: Sequence[str] = GRASP_COLUMNS) -> pd.DataFrame:
    """A table without rows: int64 view/rank/n_contacts, object strings and arrays, float64 otherwise."""
    return pd.DataFrame(
        {
            c: pd.Series(
                [], dtype=np.int64 if c in _INT_COLUMNS else object if c in _STRING_COLUMNS else np.float64
            )
            for c in columns
        }
    )


def _ordered(names: Sequence[str]) -> list[str]:
    """`names` in COLUMNS order, the others after them in their own order."""
    return [c for c in COLUMNS if c in names] + [c for c in names if c not in COLUMNS]


def grasp_table(record: GraspRecord, columns: Sequence[str] | None = None, **values: Any) -> pd.DataFrame:
    """One row per grasp of `record`: its scores, pose and joints (`GraspRecord.rows()`) and `values`
    (column -> one value for every row, or one entry per grasp), in `COLUMNS` order with the other
    columns after them; `columns` picks (and orders) the columns exactly. No grasps: `empty_table`."""
    K = len(record)
    if K == 0:
        return empty_table(list(columns) if columns is not None else _ordered([*RECORD_COLUMNS, *values]))
    data: dict[str, Any] = record.rows()
    for name, v in values.items():
        if np.ndim(v) == 0 and not isinstance(v, (list, tuple)):
            v = [v] * K if v is None or isinstance(v, str) else np.full(K, v)
        data[name] = v
    return pd.DataFrame(data)[list(columns) if columns is not None else _ordered(list(data))]


# ----------------------------------------------------------------------------------------------
# Ranking
# ----------------------------------------------------------------------------------------------


def _numpy(x: Any) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu()
        return x.double().numpy() if x.is_floating_point() else x.numpy()
    return np.asarray(x)


def rank_order(epsilon: Any, tiebreak: Any = None, group: Any = None) -> np.ndarray:
    """(N,) int64 permutation, best first: by `group` (ascending), epsilon descending (NaN last),
    `tiebreak` ascending (NaN last), then the input order (a stable sort)."""
    keys = [] if tiebreak is None else [_numpy(tiebreak).astype(np.float64)]
    keys.append(-_numpy(epsilon).astype(np.float64))
    if group is not None:
        keys.append(_numpy(group))
    return np.lexsort(keys).astype(np.int64)  # the last key is the primary one


def rank_in_groups(epsilon: Any, tiebreak: Any = None, group: Any = None) -> np.ndarray:
    """(N,) int64 rank of every row within its group (0 = best), in `rank_order`'s order."""
    order = rank_order(epsilon, tiebreak, group)
    n = len(order)
    g = np.zeros(n, dtype=np.int64) if group is None else _numpy(group)[order]
    starts = np.r_[0, np.flatnonzero(g[1:] != g[:-1]) + 1] if n else np.zeros(0, dtype=np.int64)
    pos = np.arange(n) - np.repeat(starts, np.diff(np.r_[starts, n]))
    rank = np.empty(n, dtype=np.int64)
    rank[order] = pos
    return rank


def record_ranks(record: GraspRecord, view: torch.Tensor) -> torch.Tensor:
    """(B,) long rank of each grasp of `record` within its view (`view` (B,)): epsilon descending,
    ties by interpenetration ascending, then row order."""
    return torch.as_tensor(rank_in_groups(record.epsilon, record.interpenetration_cm3, view))


def rank_per_view(df: pd.DataFrame) -> pd.Series:
    """(N,) int64 rank of every row within its (method, variant, dataset, split, object, view), 0 = best:
    epsilon descending (NaN last), ties by interpenetration ascending, then row order."""
    if len(df) == 0:
        return pd.Series([], dtype=np.int64, index=df.index)
    group = df.groupby([*SUMMARY_KEY, "view"], sort=False).ngroup().to_numpy()
    rank = rank_in_groups(df["epsilon"].astype(float), df["interpenetration_cm3"].astype(float), group)
    return pd.Series(rank, index=df.index, dtype=np.int64)


# ----------------------------------------------------------------------------------------------
# Top-k and the summary
# ----------------------------------------------------------------------------------------------


def top_k(
    df: pd.DataFrame, k: int, keys: Sequence[str], by: str = "epsilon", ties: Sequence[str] = ("rank", "view")
) -> pd.DataFrame:
    """The `k` best rows of every `keys` group, sorted by the keys, then best first (index kept).

    Best: `by` descending (NaN last); `by="rank"`: ascending, unranked rows (rank < 0) last. Ties by
    the `ties` columns present (ascending), then row order."""
    if int(k) < 1:
        raise ValueError(f"top_k must be >= 1, got {k}")
    if by not in df.columns:
        raise ValueError(f"{by!r} is not a column of the results table ({sorted(df.columns)})")
    score = df[by].astype(float)
    score = score.where(score >= 0, np.inf) if by == "rank" else -score
    work = df.assign(_score=score, _row=np.arange(len(df)))
    order = [*keys, "_score", *(t for t in ties if t in df.columns and t != by), "_row"]
    work = work.sort_values(order, na_position="last", kind="stable")
    top = work.groupby(list(keys), sort=False).head(int(k)) if keys else work.head(int(k))
    return top.drop(columns=["_score", "_row"])


def summarize(
    df: pd.DataFrame, k: int = 10, keys: Sequence[str] = SUMMARY_KEY, by: str = "epsilon"
) -> pd.DataFrame:
    """Per `keys` group (an object): the means over its `k` best grasps by `by` across all views
    (`top_k`) of TOPK_MEANS and force_closure_rate (the fraction of them with epsilon > 0), time_s
    (the mean over its views of the view's time), n_views, n_grasps and n_topk (grasps averaged,
    < k when it has fewer); columns `keys` + SUMMARY_METRICS, sorted by `keys`."""
    keys = list(keys)
    if len(df) == 0:
        return pd.DataFrame({c: [] for c in (*keys, *SUMMARY_METRICS)})
    top = top_k(df, k, keys, by)
    top = top.assign(
        force_closure_rate=(top["epsilon"] > 0).astype(float), n_contacts=top["n_contacts"].astype(float)
    )
    out = top.groupby(keys, sort=True).agg(
        **{m: (m, "mean") for m in (*TOPK_MEANS, "force_closure_rate")}, n_topk=("epsilon", "size")
    )
    out["time_s"] = df.groupby([*keys, "view"], sort=True)["time_s"].mean().groupby(keys, sort=True).mean()
    out["n_views"] = df.groupby(keys, sort=True)["view"].nunique()
    out["n_grasps"] = df.groupby(keys, sort=True).size()
    return out.reset_index()[[*keys, *SUMMARY_METRICS]]


# ----------------------------------------------------------------------------------------------
# Simulated rows
# ----------------------------------------------------------------------------------------------


def error_rows(df: pd.DataFrame) -> pd.Series:
    """(rows,) bool: the rows that could not be simulated (`sim_error`; files written before that
    column existed: `sim_reason` "error"). They are no outcome: no success rate counts them."""
    if "sim_error" in df.columns:
        return df["sim_error"].fillna(False).astype(bool)
    if "sim_reason" in df.columns:
        return df["sim_reason"].astype(str) == SIM_ERROR_REASON
    return pd.Series(False, index=df.index)
