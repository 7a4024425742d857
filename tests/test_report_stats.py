"""The report's statistics: Wilcoxon wrapper vs scipy and hand-computed cases, BH, Wilson."""

import math

import numpy as np
import pytest
import scipy.stats

from fingan.report.stats import benjamini_hochberg, wilcoxon_signed_rank, wilson_interval


def test_hand_computed_exact_small_case():
    # d = [1, 2, 3, -4, 5]: W+ = 1+2+3+5 = 11. Under H0 all 2^5 sign patterns are equally likely;
    # W+ >= 11 iff the negative ranks sum to <= 4: {}, {1}, {2}, {3}, {4}, {1,2}, {1,3} -> 7/32.
    r = wilcoxon_signed_rank([1.0, 2.0, 3.0, -4.0, 5.0], alternative="greater")
    assert r.method == "exact"
    assert r.statistic == 11.0
    assert r.pvalue == pytest.approx(7 / 32, abs=1e-15)
    assert (r.n_pairs, r.n_zero, r.n_used) == (5, 0, 5)
    # The other tail: W+ <= 11 iff negative sum >= 4: 32 - #{neg sum <= 3} = 32 - 5 = 27.
    assert wilcoxon_signed_rank([1.0, 2.0, 3.0, -4.0, 5.0], alternative="less").pvalue == pytest.approx(
        27 / 32
    )
    # All positive: only the all-plus pattern is as extreme.
    assert wilcoxon_signed_rank(np.arange(1.0, 11.0)).pvalue == pytest.approx(2.0**-10)


@pytest.mark.parametrize("alternative", ["greater", "less", "two-sided"])
def test_matches_scipy_exact_without_ties(alternative):
    rng = np.random.default_rng(0)
    d = rng.normal(0.3, 1.0, size=20)
    r = wilcoxon_signed_rank(d, alternative=alternative)
    ref = scipy.stats.wilcoxon(d, alternative=alternative, method="exact")
    assert r.method == "exact"
    assert r.pvalue == pytest.approx(float(ref.pvalue), rel=1e-12)
    ranks = scipy.stats.rankdata(np.abs(d))
    assert r.statistic == pytest.approx(ranks[d > 0].sum())  # W+ even for two-sided


@pytest.mark.parametrize("zero_method", ["wilcox", "pratt", "zsplit"])
def test_ties_use_normal_approximation_like_scipy(zero_method):
    d = np.array([0.5, 0.5, 1.0, -0.25, 2.0, 2.0, 2.0, -1.0, 3.0, 0.0, 4.0, 0.75])
    r = wilcoxon_signed_rank(d, alternative="greater", zero_method=zero_method)
    ref = scipy.stats.wilcoxon(
        d, alternative="greater", zero_method=zero_method, method="asymptotic", correction=False
    )
    assert r.method == "normal"
    assert "normal approximation" in r.reason
    assert r.pvalue == pytest.approx(float(ref.pvalue), rel=1e-12)
    assert r.n_zero == 1
    assert r.n_used == (11 if zero_method == "wilcox" else 12)


def test_wilcox_zeros_are_dropped_and_stay_exact():
    d = np.array([0.0, 0.0, 1.5, -0.5, 2.0, 3.0, 4.1, -0.2, 5.0, 6.0])
    r = wilcoxon_signed_rank(d, alternative="greater", zero_method="wilcox")
    ref = scipy.stats.wilcoxon(d[d != 0], alternative="greater", method="exact")
    assert r.method == "exact" and r.n_zero == 2 and r.n_used == 8
    assert r.pvalue == pytest.approx(float(ref.pvalue))
    assert r.min_p == 2.0**-8
    # pratt ranks the zeros, so the exact distribution no longer applies.
    assert wilcoxon_signed_rank(d, zero_method="pratt").method == "normal"


def test_all_zero_differences_give_p_one_not_an_exception():
    for zm in ("wilcox", "pratt", "zsplit"):
        r = wilcoxon_signed_rank(np.zeros(8), zero_method=zm)
        assert r.pvalue == 1.0 and r.method == "none"
        assert "all differences are zero" in r.reason


def test_too_few_pairs_is_nan_with_reason():
    r = wilcoxon_signed_rank([1.0, 2.0, np.nan, 3.0], min_pairs=5)
    assert math.isnan(r.pvalue) and r.n_pairs == 3
    assert "too few pairs" in r.reason and "min_pairs=5" in r.reason


def test_roundoff_does_not_break_ties():
    # 0.3 - 0.2 != 0.1 in floating point; the differences are equal in the data.
    x = np.array([0.3, 0.7, 0.9, 1.2, 0.5])
    d = x - (x - 0.1)
    assert np.unique(d).size > 1
    r = wilcoxon_signed_rank(d)
    assert r.has_ties and r.method == "normal"


def test_invalid_arguments():
    with pytest.raises(ValueError, match="zero_method"):
        wilcoxon_signed_rank([1, 2, 3, 4, 5], zero_method="drop")
    with pytest.raises(ValueError, match="alternative"):
        wilcoxon_signed_rank([1, 2, 3, 4, 5], alternative="bigger")
    with pytest.raises(ValueError, match="1-D"):
        wilcoxon_signed_rank(np.ones((2, 3)))


def test_benjamini_hochberg_hand_computed():
    # Sorted: 0.005, 0.01, 0.03, 0.04 -> m p/j = 0.02, 0.02, 0.04, 0.04 (already monotone).
    q = benjamini_hochberg([0.01, 0.04, 0.03, 0.005])
    np.testing.assert_allclose(q, [0.02, 0.04, 0.04, 0.02])
    # Running minimum matters: 3*0.04/1 = 0.12, 3*0.045/2 = 0.0675, 3*0.05/3 = 0.05 -> all 0.05.
    np.testing.assert_allclose(benjamini_hochberg([0.04, 0.045, 0.05]), [0.05, 0.05, 0.05])
    # Capped at 1; NaN is not part of the family (m = 2 here).
    np.testing.assert_allclose(benjamini_hochberg([0.6, np.nan, 0.9]), [0.9, np.nan, 0.9])
    assert np.isnan(benjamini_hochberg([np.nan])).all()


def test_wilson_interval():
    lo, hi = wilson_interval(8, 10)
    assert (lo, hi) == (pytest.approx(0.49016, abs=1e-5), pytest.approx(0.94332, abs=1e-5))
    z = scipy.stats.norm.ppf(0.975)
    lo, hi = wilson_interval(0, 12)
    assert lo == 0.0 and hi == pytest.approx(z * z / (12 + z * z))  # closed form at k = 0
    lo, hi = wilson_interval(12, 12)
    assert hi == 1.0 and lo == pytest.approx(12 / (12 + z * z))
    assert all(math.isnan(v) for v in wilson_interval(0, 0))


def test_paired_success_test_is_the_exact_discordant_tail():
    """Hand-computed: 3 objects only the treatment held, 1 only the baseline, 2 both, 1 neither:
    P(X >= 3 | X ~ Bin(4, 1/2)) = (4 + 1) / 16. Concordant pairs do not move p; no discordant
    pair: nan; 14 to 0: 2^-14."""
    from fingan.report.stats import paired_success_test

    a = [1, 1, 1, 0, 1, 1, 0]
    b = [0, 0, 0, 1, 1, 1, 0]
    assert paired_success_test(a, b) == (3, 1, pytest.approx(5 / 16))
    assert paired_success_test(a + [1] * 10, b + [1] * 10)[2] == pytest.approx(5 / 16)
    assert paired_success_test(b, a) == (1, 3, pytest.approx(15 / 16))
    assert math.isnan(paired_success_test([1, 0], [1, 0])[2])
    assert paired_success_test([1] * 14, [0] * 14)[2] == pytest.approx(2.0**-14)
    with pytest.raises(ValueError, match="same shape"):
        paired_success_test([1, 0], [1])


def test_pick_pairs_table_pairs_by_object_and_leaves_out_errors():
    import pandas as pd

    from fingan.report.tables import pick_pairs_table

    def row(obj, method, success, reason="x"):
        return dict(
            dataset="egad", object=obj, shape="cnn", method=method, sim_success=success, sim_reason=reason
        )

    outcomes = {"o1": (True, False), "o2": (True, True), "o3": (False, True), "o4": (True, False)}
    rows = [r for o, (m, a) in outcomes.items() for r in (row(o, "multifingan", m), row(o, "annealing", a))]
    # an object whose planner pick errored is not a pair
    rows += [row("o5", "multifingan", True, "success"), row("o5", "annealing", False, "error")]
    t = pick_pairs_table(pd.DataFrame(rows))
    assert len(t.rows) == 1
    cells = [c.text for c in t.rows[0]]
    assert cells[2:7] == ["4", "1", "2", "1", "0"]
    assert t.rows[0][7].value == pytest.approx(0.5)  # P(X >= 2 | Bin(3, 1/2)) = 4/8
