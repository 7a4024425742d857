"""Calibration: how far the analytic scores predict physics success.

For every simulated grasp (rows with `sim_success`, errors left out), per method, engine and
protocol: the success rate in bins of each predictor (with a 95% Wilson interval) and the area under
the ROC curve of the predictor as a score for success. Predictors (`PREDICTORS`): epsilon (higher
should hold better), required_force_n = m g / epsilon and penetration_depth_mm (lower should hold
better; their AUC is of the negated value, so 0.5 = no information and 1 = a perfect ranking for
every predictor).

AUC is the Mann-Whitney probability that a random success scores above a random failure, ties
counted one half: (sum of the successes' ranks - n1 (n1 + 1) / 2) / (n1 n0), with average ranks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from scipy.stats import rankdata

from ..results import error_rows
from .stats import wilson_interval


@dataclass(frozen=True)
class Predictor:
    column: str
    label: str
    higher_is_better: bool
    edges: tuple[float, ...]  # bin edges; the last bin is open (>= edges[-1])


PREDICTORS: tuple[Predictor, ...] = (
    Predictor("epsilon", "ε (Ferrari–Canny)", True, (0.0, 0.05, 0.1, 0.15, 0.2, 0.3)),
    # the BH8-280 squeezes with about 45 N in total (conf/ranking/default.yaml)
    Predictor(
        "required_force_n", "required squeeze m g / ε (N)", False, (0.0, 15.0, 30.0, 45.0, 90.0, 200.0)
    ),
    Predictor("penetration_depth_mm", "penetration depth (mm)", False, (0.0, 0.5, 1.0, 2.0, 4.0, 8.0)),
)
GROUP = ("method", "sim_engine", "sim_protocol")


def roc_auc(score: np.ndarray, success: np.ndarray) -> float:
    """Area under the ROC curve of `score` (N,) for the labels `success` (N,) bool; NaN when one
    class is empty. Infinite scores rank as extremes; NaN scores are left out."""
    score = np.asarray(score, dtype=np.float64)
    y = np.asarray(success, dtype=bool)
    keep = ~np.isnan(score)
    score, y = score[keep], y[keep]
    n1, n0 = int(y.sum()), int((~y).sum())
    if n1 == 0 or n0 == 0:
        return math.nan
    r = rankdata(score)
    return float((r[y].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def _bin_labels(edges: tuple[float, ...]) -> list[str]:
    out = [f"[{a:g}, {b:g})" for a, b in zip(edges[:-1], edges[1:])]
    return out + [f"≥ {edges[-1]:g}"]


# what makes a simulated grasp the same grasp: one input's top-1 is also in another's top-10
GRASP_IDENTITY = ("method", "variant", "dataset", "object", "view", "rank", "sim_engine", "sim_protocol")


def simulated_rows(sim: pd.DataFrame) -> pd.DataFrame:
    """The rows with an outcome (sim_success set, not sim_error), with the group columns filled;
    a grasp simulated by several inputs (the same GRASP_IDENTITY) counts once."""
    if "sim_success" not in sim.columns:
        return sim.iloc[:0]
    rows = sim[sim["sim_success"].notna()].copy()
    rows = rows[~error_rows(rows)]
    rows["sim_success"] = rows["sim_success"].astype(bool)
    for c, default in (("method", ""), ("sim_engine", "pybullet"), ("sim_protocol", "")):
        rows[c] = rows[c].fillna(default).astype(str) if c in rows.columns else default
    key = [c for c in GRASP_IDENTITY if c in rows.columns]
    if {"object", "rank"} <= set(key):
        rows = rows.drop_duplicates(subset=key, keep="first")
    return rows


def calibration_bins(sim: pd.DataFrame) -> pd.DataFrame:
    """Per GROUP and predictor and bin: n, successes, rate, ci_low, ci_high (predictors the table
    lacks are skipped)."""
    rows = simulated_rows(sim)
    out = []
    for key, g in rows.groupby(list(GROUP), sort=True):
        for p in PREDICTORS:
            if p.column not in g.columns:
                continue
            x = g[p.column].astype(float).to_numpy()
            idx = np.digitize(x, p.edges[1:], right=False)  # 0 .. len(edges) - 1; inf -> last
            for b, label in enumerate(_bin_labels(p.edges)):
                sel = (idx == b) & ~np.isnan(x)
                n, k = int(sel.sum()), int(g["sim_success"].to_numpy()[sel].sum())
                lo, hi = wilson_interval(k, n)
                out.append(
                    {
                        **dict(zip(GROUP, key)),
                        "predictor": p.column,
                        "bin": label,
                        "n": n,
                        "successes": k,
                        "rate": k / n if n else math.nan,
                        "ci_low": lo,
                        "ci_high": hi,
                    }
                )
    return pd.DataFrame(out)


def calibration_auc(sim: pd.DataFrame) -> pd.DataFrame:
    """Per GROUP: n, success rate and the AUC of every predictor (oriented so 1 = perfect)."""
    rows = simulated_rows(sim)
    out = []
    for key, g in rows.groupby(list(GROUP), sort=True):
        rec = {**dict(zip(GROUP, key)), "n": len(g), "success_rate": float(g["sim_success"].mean())}
        for p in PREDICTORS:
            if p.column in g.columns:
                x = g[p.column].astype(float).to_numpy()
                rec[f"auc_{p.column}"] = roc_auc(x if p.higher_is_better else -x, g["sim_success"].to_numpy())
            else:
                rec[f"auc_{p.column}"] = math.nan
        out.append(rec)
    return pd.DataFrame(out)


def calibration_figure(sim: pd.DataFrame, names: dict[str, str] | None = None) -> Figure | None:
    """Success rate (95% Wilson bars) against each predictor's bins, one line per GROUP; None when
    nothing was simulated."""
    bins = calibration_bins(sim)
    if bins.empty:
        return None
    auc = calibration_auc(sim).set_index(list(GROUP))
    names = names or {}
    fig = Figure(figsize=(5.0 * len(PREDICTORS), 4.0))
    axes = fig.subplots(1, len(PREDICTORS), squeeze=False)[0]
    colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]
    for ax, p in zip(axes, PREDICTORS):
        here = bins[bins["predictor"] == p.column]
        labels = _bin_labels(p.edges)
        for i, (key, g) in enumerate(here.groupby(list(GROUP), sort=True)):
            g = g.set_index("bin").reindex(labels)
            x = np.arange(len(labels)) + (i - 0.5) * 0.08
            ok = g["n"].fillna(0).to_numpy() > 0
            rate = g["rate"].to_numpy(dtype=float)
            err = np.vstack(
                [rate - g["ci_low"].to_numpy(dtype=float), g["ci_high"].to_numpy(dtype=float) - rate]
            )
            a = auc.loc[key, f"auc_{p.column}"] if key in auc.index else math.nan
            name = " · ".join([names.get(key[0], key[0]), key[1], key[2]])
            ax.errorbar(
                x[ok], rate[ok], yerr=err[:, ok], marker="o", capsize=3, color=colors[i % len(colors)],
                label=f"{name} (AUC {a:.2f}, n {int(g['n'].sum())})",
            )  # fmt: skip
        ax.set_xticks(np.arange(len(labels)))
        ax.set_xticklabels(labels, rotation=30, ha="right", fontsize=8)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlabel(p.label)
        ax.set_ylabel("simulated success rate")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:  # a predictor the table lacks has no lines
            ax.legend(fontsize=7, loc="best")
    fig.suptitle("Calibration: physics success against the analytic scores (95% Wilson intervals)")
    fig.tight_layout()
    return fig
