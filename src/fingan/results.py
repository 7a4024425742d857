"""Grasp results: the column list, record -> table, the ranking, top-k and the per-object summary.

Every results table holds one row per grasp (docs/conventions.md, "Results"): the evaluation's
`grasps.parquet` (exactly `GRASP_COLUMNS`), `python -m fingan.sample`'s `grasps.parquet`, the
planner's `candidates.parquet`; the report and the simulator read them. Their columns come in the
order of `COLUMNS`, a producer's own extras after them (`grasp_table`).

- Rankings (`rank_by`, `ranking_score`): `epsilon` ranks every grasp by epsilon (the paper's
  evaluation); `execution` ranks only the grasps a robot could execute, those whose
  penetration_depth_mm is within `RankingLimits.max_penetration_mm` (and, with `force_limit`, whose
  required_force_n is within `max_force_n`), by epsilon; the others are unranked (rank -1) and never
  selected. A table with a `reachable` column (the pick test, `fingan.evaluation.reachability`)
  admits only its reachable rows: the paper's "first reachable grasp with lowest intersection and
  highest quality". `legacy_epsilon` ranks by the released code's metric.
- Ranks (`rank_order`, `rank_in_groups`, `rank_per_view`, `record_ranks`): within a group (an
  object's view), the ranking's score descending (NaN last), ties by a tiebreak ascending
  (interpenetration for sampled grasps, the planner's energy for its candidates; NaN last), then the
  producer's order; rank 0 = best.
- Top-k (`top_k`): per key (an object), the k best rows by a ranking or a column (descending;
  `rank` ascending, unranked rows, rank < 0, last), ties by `rank`, `view`, then row order; under
  `execution` inadmissible rows are never selected.
- Summary (`summarize`): per key, the means over the top-k grasps across all views of `TOPK_MEANS`
  and the force-closure rate (the fraction of them with epsilon > 0), the sampling time (the mean
  over views of each view's time), and the counts `SUMMARY_COLUMNS` name. Under `execution` an
  object with no admissible grasp keeps its row: n_topk 0, epsilon, legacy_epsilon and the
  force-closure rate 0 (it offers nothing to execute), the geometric means NaN.
- Simulated rows (`error_rows`): the rows `python -m fingan.simulate` could not simulate.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import pandas as pd
import torch

from .grasp import GraspRecord
from .schemas import RANK_BY, RankingLimits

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
    "penetration_depth_mm",
    "required_force_n",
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
TOPK_MEANS: tuple[str, ...] = (
    "epsilon",
    "legacy_epsilon",
    "interpenetration_cm3",
    "n_contacts",
    "penetration_depth_mm",
)
# Under the execution ranking, an object without an admissible grasp scores 0 on these.
_ZERO_WHEN_NONE: tuple[str, ...] = ("epsilon", "legacy_epsilon", "force_closure_rate")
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
    "penetration_depth_mm",
    "required_force_n",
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


def check_rank_by(rank_by: str, what: str = "rank_by") -> str:
    """`rank_by` if it is one of RANK_BY, else a ValueError naming the choices."""
    if rank_by not in RANK_BY:
        raise ValueError(f"{what}={rank_by!r}: use one of {', '.join(RANK_BY)}")
    return rank_by


def ranking_text(rank_by: str, limits: RankingLimits | None = None) -> str:
    """How `rank_by` orders grasps, in words for table captions."""
    lim = limits or RankingLimits()
    if rank_by == "execution":
        force = f" and required force ≤ {lim.max_force_n:g} N" if lim.force_limit else ""
        return f"the execution ranking (penetration depth ≤ {lim.max_penetration_mm:g} mm{force}, then ε)"
    return {"epsilon": "ε", "legacy_epsilon": "legacy ε"}.get(rank_by, f"`{rank_by}`")


def admissible(
    depth_mm: Any, required_force_n: Any = None, limits: RankingLimits | None = None
) -> np.ndarray:
    """(N,) bool: the grasps the execution ranking may pick (depth within the limit; with
    `force_limit`, the required force too). NaN depth or force is not admissible."""
    lim = limits or RankingLimits()
    depth = _numpy(depth_mm).astype(np.float64)
    ok = depth <= float(lim.max_penetration_mm)
    if lim.force_limit:
        if required_force_n is None:
            raise ValueError("ranking.force_limit needs the required_force_n column")
        ok &= _numpy(required_force_n).astype(np.float64) <= float(lim.max_force_n)
    return ok


def ranking_score(
    df: pd.DataFrame, rank_by: str = "epsilon", limits: RankingLimits | None = None
) -> pd.Series:
    """(rows,) float: higher is better, NaN is never better than a number (and, under `execution`,
    marks a row that must not be picked). epsilon / legacy_epsilon: that column; execution: epsilon
    where `admissible` (and `reachable`, where the table has that column), NaN elsewhere. A table without the columns a ranking needs is refused with
    the fix (results written before the column existed)."""
    check_rank_by(rank_by)
    need = ["epsilon"] if rank_by == "execution" else [rank_by]
    if rank_by == "execution":
        need.append("penetration_depth_mm")
        if (limits or RankingLimits()).force_limit:
            need.append("required_force_n")
    missing = [c for c in need if c not in df.columns]
    if missing:
        raise ValueError(
            f"rank_by={rank_by} needs the column(s) {missing}, which this results table lacks "
            "(written by an older fingan): rerun the evaluation that made it"
        )
    if rank_by != "execution":
        return df[rank_by].astype(float)
    ok = admissible(
        df["penetration_depth_mm"], df["required_force_n"] if "required_force_n" in df else None, limits
    )
    if "reachable" in df.columns:  # the pick test's tables: only grasps the robot can reach
        ok &= df["reachable"].fillna(False).astype(bool).to_numpy()
    return df["epsilon"].astype(float).where(ok)


def rank_order(epsilon: Any, tiebreak: Any = None, group: Any = None) -> np.ndarray:
    """(N,) int64 permutation, best first: by `group` (ascending), epsilon (or any score) descending
    (NaN last), `tiebreak` ascending (NaN last), then the input order (a stable sort)."""
    keys = [] if tiebreak is None else [_numpy(tiebreak).astype(np.float64)]
    keys.append(-_numpy(epsilon).astype(np.float64))
    if group is not None:
        keys.append(_numpy(group))
    return np.lexsort(keys).astype(np.int64)  # the last key is the primary one


def rank_in_groups(epsilon: Any, tiebreak: Any = None, group: Any = None, unranked: Any = None) -> np.ndarray:
    """(N,) int64 rank of every row within its group (0 = best), in `rank_order`'s order; rows where
    `unranked` (N,) bool is True get -1 and take no place."""
    score = _numpy(epsilon).astype(np.float64)
    if unranked is not None:
        unranked = np.asarray(unranked, dtype=bool)
        score = np.where(unranked, np.nan, score)  # last in the order; their ranks are then dropped
    order = rank_order(score, tiebreak, group)
    n = len(order)
    g = np.zeros(n, dtype=np.int64) if group is None else _numpy(group)[order]
    starts = np.r_[0, np.flatnonzero(g[1:] != g[:-1]) + 1] if n else np.zeros(0, dtype=np.int64)
    pos = np.arange(n) - np.repeat(starts, np.diff(np.r_[starts, n]))
    rank = np.empty(n, dtype=np.int64)
    rank[order] = pos
    if unranked is not None:
        rank[unranked] = -1
    return rank


def record_ranks(
    record: GraspRecord, view: torch.Tensor, rank_by: str = "epsilon", limits: RankingLimits | None = None
) -> torch.Tensor:
    """(B,) long rank of each grasp of `record` within its view (`view` (B,)) under `rank_by`:
    score descending, ties by interpenetration ascending, then row order; -1 for the grasps the
    execution ranking excludes."""
    check_rank_by(rank_by)
    score = record.legacy_epsilon if rank_by == "legacy_epsilon" else record.epsilon
    unranked = None
    if rank_by == "execution":
        unranked = ~admissible(record.penetration_depth_mm, record.required_force_n, limits)
    return torch.as_tensor(rank_in_groups(score, record.interpenetration_cm3, view, unranked))


def rank_per_view(
    df: pd.DataFrame, rank_by: str = "epsilon", limits: RankingLimits | None = None
) -> pd.Series:
    """(N,) int64 rank of every row within its (method, variant, dataset, split, object, view), 0 = best,
    under `rank_by` (`ranking_score`): score descending (NaN last), ties by interpenetration ascending,
    then row order; -1 for the rows the execution ranking excludes."""
    if len(df) == 0:
        return pd.Series([], dtype=np.int64, index=df.index)
    group = df.groupby([*SUMMARY_KEY, "view"], sort=False).ngroup().to_numpy()
    score = ranking_score(df, rank_by, limits)
    unranked = score.isna().to_numpy() if rank_by == "execution" else None
    rank = rank_in_groups(score, df["interpenetration_cm3"].astype(float), group, unranked)
    return pd.Series(rank, index=df.index, dtype=np.int64)


# ----------------------------------------------------------------------------------------------
# Top-k and the summary
# ----------------------------------------------------------------------------------------------


def top_k(
    df: pd.DataFrame,
    k: int,
    keys: Sequence[str],
    by: str = "epsilon",
    ties: Sequence[str] = ("rank", "view"),
    limits: RankingLimits | None = None,
) -> pd.DataFrame:
    """The `k` best rows of every `keys` group, sorted by the keys, then best first (index kept).

    Best: a ranking of RANK_BY (`ranking_score`; under `execution` the inadmissible rows are left
    out, so a group may give fewer than k, or none), or any column descending (NaN last);
    `by="rank"`: ascending, unranked rows (rank < 0) last. Ties by the `ties` columns present
    (ascending), then row order."""
    if int(k) < 1:
        raise ValueError(f"top_k must be >= 1, got {k}")
    if by in RANK_BY:
        score = -ranking_score(df, by, limits)
    elif by not in df.columns:
        raise ValueError(
            f"{by!r} is not a ranking ({', '.join(RANK_BY)}) or a column of the results table "
            f"({sorted(df.columns)})"
        )
    else:
        score = df[by].astype(float)
        score = score.where(score >= 0, np.inf) if by == "rank" else -score
    work = df.assign(_score=score, _row=np.arange(len(df)))
    if by == "execution":
        work = work[work["_score"].notna()]
    order = [*keys, "_score", *(t for t in ties if t in df.columns and t != by), "_row"]
    work = work.sort_values(order, na_position="last", kind="stable")
    top = work.groupby(list(keys), sort=False).head(int(k)) if keys else work.head(int(k))
    return top.drop(columns=["_score", "_row"])


def summarize(
    df: pd.DataFrame,
    k: int = 10,
    keys: Sequence[str] = SUMMARY_KEY,
    by: str = "epsilon",
    limits: RankingLimits | None = None,
) -> pd.DataFrame:
    """Per `keys` group (an object): the means over its `k` best grasps by `by` across all views
    (`top_k`) of TOPK_MEANS and force_closure_rate (the fraction of them with epsilon > 0), time_s
    (the mean over its views of the view's time), n_views, n_grasps and n_topk (grasps averaged,
    < k when it has fewer); columns `keys` + SUMMARY_METRICS, sorted by `keys`. A TOPK_MEANS column
    the table lacks (written by an older fingan) comes out NaN. Under `execution`, a group without
    an admissible grasp has n_topk 0 and 0 for epsilon, legacy_epsilon and force_closure_rate."""
    keys = list(keys)
    if len(df) == 0:
        return pd.DataFrame({c: [] for c in (*keys, *SUMMARY_METRICS)})
    df = df.assign(**{c: np.nan for c in TOPK_MEANS if c not in df.columns})
    top = top_k(df, k, keys, by, limits=limits)
    top = top.assign(
        force_closure_rate=(top["epsilon"] > 0).astype(float), n_contacts=top["n_contacts"].astype(float)
    )
    groups = df.groupby(keys, sort=True)
    out = top.groupby(keys, sort=True).agg(
        **{m: (m, "mean") for m in (*TOPK_MEANS, "force_closure_rate")}, n_topk=("epsilon", "size")
    )
    out = out.reindex(groups.size().index)  # groups with no admissible grasp: a row of NaN
    out["n_topk"] = out["n_topk"].fillna(0).astype(np.int64)
    empty = out["n_topk"] == 0
    for m in _ZERO_WHEN_NONE:
        out.loc[empty, m] = 0.0
    out["time_s"] = df.groupby([*keys, "view"], sort=True)["time_s"].mean().groupby(keys, sort=True).mean()
    out["n_views"] = groups["view"].nunique()
    out["n_grasps"] = groups.size()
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
