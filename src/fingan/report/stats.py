"""Statistics of the report: paired one-sided Wilcoxon signed-rank tests, Benjamini–Hochberg, Wilson.

Every test is over objects: one pair per object (inner join on the object), the difference
`d = treatment - baseline` is computed here and handed to `scipy.stats.wilcoxon(d, ...)` explicitly.

Zero differences (`zero_method`, stated beside every test):
- ``"wilcox"`` (default): zero differences are dropped before ranking; the test runs on the
  non-zero ones (the exact null distribution is that of ``n_nonzero`` pairs).
- ``"pratt"``: zeros are ranked with the others, then their ranks are dropped (more conservative);
  the normal approximation is adjusted (Cureton 1967). The exact distribution no longer applies.
- ``"zsplit"``: zeros are ranked and half their rank sum goes to each sign. Not exact either.

p-value method: ``"exact"`` (the exact null distribution of W+) when the differences the test
ranks have no ties, no zeros are ranked and there are at most `exact_max_n` of them; otherwise the
normal approximation with scipy's tie (and Pratt) correction and no continuity correction
(``"normal"``). All differences zero gives p = 1 (no evidence either way) instead of scipy's nan;
fewer than `min_pairs` pairs gives p = nan with the reason.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import scipy.stats

ZERO_METHODS = ("wilcox", "pratt", "zsplit")
ALTERNATIVES = ("greater", "less", "two-sided")

ZERO_METHOD_DOC = {
    "wilcox": "zero differences are discarded before ranking (Wilcoxon 1945); n counts the non-zero pairs",
    "pratt": "zero differences are ranked, then their ranks dropped (Pratt 1959); normal approximation adjusted",
    "zsplit": "zero differences are ranked and their rank sum split equally between the two signs",
}


@dataclass(frozen=True)
class WilcoxonResult:
    """One paired signed-rank test.

    `n_pairs`: finite pairs given; `n_zero`: pairs with d == 0; `n_used`: pairs that enter the
    null distribution (n_pairs - n_zero for "wilcox", n_pairs otherwise); `statistic`: W+ (sum of
    the ranks of the positive differences; for "zsplit" half the zero ranks are included);
    `method`: "exact", "normal" or "none" (no test computed); `reason`: why p is what it is when
    it is not a plain test result ("" otherwise); `min_p`: the smallest p an exact one-sided test on
    the non-zero differences can reach (2**-n_nonzero), to show when alpha is out of reach.
    """

    alternative: str
    zero_method: str
    n_pairs: int
    n_zero: int
    n_used: int
    has_ties: bool
    statistic: float
    pvalue: float
    method: str
    reason: str
    min_p: float

    def as_dict(self) -> dict:
        return asdict(self)


def wilcoxon_signed_rank(
    d,
    *,
    alternative: str = "greater",
    zero_method: str = "wilcox",
    min_pairs: int = 5,
    exact_max_n: int = 50,
    decimals: int = 12,
) -> WilcoxonResult:
    """Paired Wilcoxon signed-rank test on explicit differences `d` (n,) = treatment - baseline.

    `alternative`: "greater" (treatment larger), "less" or "two-sided". NaN differences are
    dropped (a pair with a missing value is no pair). `d` is rounded to `decimals` places first so
    that floating-point round-off does not break ties that are exact in the data.
    Raises ValueError for an unknown `zero_method` / `alternative` or a `d` that is not 1-D.
    """
    if zero_method not in ZERO_METHODS:
        raise ValueError(f"zero_method must be one of {ZERO_METHODS}, got {zero_method!r}")
    if alternative not in ALTERNATIVES:
        raise ValueError(f"alternative must be one of {ALTERNATIVES}, got {alternative!r}")
    d = np.asarray(d, dtype=np.float64)
    if d.ndim != 1:
        raise ValueError(f"differences must be a 1-D array (one per pair), got shape {d.shape}")
    d = np.round(d[np.isfinite(d)], decimals) + 0.0  # + 0.0 turns -0.0 into 0.0
    n_pairs = int(d.size)
    n_zero = int(np.count_nonzero(d == 0))
    n_used = n_pairs - n_zero if zero_method == "wilcox" else n_pairs
    ranked = d[d != 0] if zero_method == "wilcox" else d
    nonzero = d[d != 0]
    # Ties among the zeros themselves are the zero_method's business, not a tie in the ranking.
    has_ties = bool(np.unique(np.abs(nonzero)).size < nonzero.size)
    min_p = 2.0**-nonzero.size
    common = dict(
        alternative=alternative,
        zero_method=zero_method,
        n_pairs=n_pairs,
        n_zero=n_zero,
        n_used=n_used,
        has_ties=has_ties,
        min_p=min_p,
    )

    if n_pairs < min_pairs:
        return WilcoxonResult(
            statistic=math.nan,
            pvalue=math.nan,
            method="none",
            reason=f"too few pairs: n={n_pairs} < min_pairs={min_pairs}",
            **common,
        )
    if n_zero == n_pairs:
        # scipy returns nan here ("wilcox"/"pratt"); identical samples are no evidence of a difference.
        return WilcoxonResult(
            statistic=0.0,
            pvalue=1.0,
            method="none",
            reason="all differences are zero: p = 1, no difference",
            **common,
        )

    exact = (not has_ties) and n_used <= exact_max_n and (zero_method == "wilcox" or n_zero == 0)
    method = "exact" if exact else "asymptotic"
    res = scipy.stats.wilcoxon(
        d, zero_method=zero_method, alternative=alternative, method=method, correction=False
    )
    reasons = []
    if not exact:
        why = []
        if has_ties:
            why.append("tied |differences|")
        if zero_method != "wilcox" and n_zero:
            why.append(f"zeros ranked ({zero_method})")
        if n_used > exact_max_n:
            why.append(f"n={n_used} > {exact_max_n}")
        reasons.append("normal approximation: " + ", ".join(why))
    if alternative == "two-sided":
        # scipy reports min(W+, W-) for two-sided tests; keep W+ so the column means one thing.
        ranks = scipy.stats.rankdata(np.abs(ranked))
        stat = float(ranks[ranked > 0].sum())
        if zero_method == "zsplit":
            stat += float(ranks[ranked == 0].sum()) / 2
    else:
        stat = float(res.statistic)
    return WilcoxonResult(
        statistic=stat,
        pvalue=float(res.pvalue),
        method="exact" if exact else "normal",
        reason="; ".join(reasons),
        **common,
    )


def benjamini_hochberg(pvalues) -> np.ndarray:
    """Benjamini–Hochberg adjusted p-values (q-values) for a family (m,) of p-values.

    `scipy.stats.false_discovery_control(method="bh")` over the finite p-values: NaN p-values are
    not part of the family (m counts the finite ones) and stay NaN. Reject H0_i at FDR level a
    when q_i <= a.
    """
    p = np.asarray(pvalues, dtype=np.float64)
    if p.ndim != 1:
        raise ValueError(f"p-values must be 1-D, got shape {p.shape}")
    out = np.full(p.shape, np.nan)
    ok = np.isfinite(p)
    if not ok.any():
        return out
    if np.any((p[ok] < 0) | (p[ok] > 1)):
        raise ValueError("p-values must lie in [0, 1]")
    out[ok] = scipy.stats.false_discovery_control(p[ok], method="bh")
    return out


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval (lower, upper) for a binomial proportion; (nan, nan) when n == 0.

    `scipy.stats.binomtest(k, n).proportion_ci(method="wilson")`.
    """
    if n <= 0:
        return (math.nan, math.nan)
    if not 0 <= successes <= n:
        raise ValueError(f"successes must be in [0, n={n}], got {successes}")
    ci = scipy.stats.binomtest(int(successes), int(n)).proportion_ci(
        confidence_level=confidence, method="wilson"
    )
    return (float(ci.low), float(ci.high))


def paired_success_test(treatment, baseline) -> tuple[int, int, float]:
    """Exact one-sided McNemar test on paired binary outcomes (one pair per object): (only the
    treatment succeeded, only the baseline succeeded, p) with H1 "the treatment succeeds more often".
    Under H0 each discordant pair goes either way with probability 1/2, so p is the binomial upper
    tail of the treatment's discordant count; p = nan without discordant pairs."""
    a = np.asarray(treatment, dtype=bool)
    b = np.asarray(baseline, dtype=bool)
    if a.shape != b.shape:
        raise ValueError(f"paired outcomes need the same shape, got {a.shape} and {b.shape}")
    n10, n01 = int((a & ~b).sum()), int((~a & b).sum())
    if n10 + n01 == 0:
        return n10, n01, math.nan
    return n10, n01, float(scipy.stats.binomtest(n10, n10 + n01, 0.5, alternative="greater").pvalue)
