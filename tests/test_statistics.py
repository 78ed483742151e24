"""The statistics of the claims' verdicts (dtla.report.statistics), each against a case worked out
by hand.

t quantiles (97.5%): 4.302653 at 2 degrees of freedom, 2.776445 at 4. With 2 degrees of freedom
the t distribution has a closed form, F(t) = 1/2 + t / (2 sqrt(2 + t²)), which gives the p-values
below by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from statsmodels.stats.weightstats import ttost_ind

from dtla.report import statistics as st
from dtla.report.statistics import ContrastTest, PValues


def t2_cdf(t: float) -> float:
    """The t distribution's CDF at 2 degrees of freedom, by its closed form."""
    return 0.5 + t / (2 * math.sqrt(2 + t * t))


def test_paired_interval_and_one_sided_tests_by_hand():
    # Per-seed contrasts [0.1, 0.2, 0.3]: mean 0.2, sd 0.1, se 0.1 / sqrt(3) = 0.057735, t(0.975, 2) =
    # 4.302653: 0.2 ± 0.248414 = [-0.048414, +0.448414].
    test = st.paired_test([0.1, 0.2, 0.3], threshold=0.0, margin=0.05)
    assert (test.estimate, test.low, test.high, test.seeds, test.sd) == pytest.approx(
        (0.2, -0.048414, 0.448414, 3, 0.1), abs=1e-6)
    assert test.paired and not test.every_seed_the_same
    # Above 0: t = 0.2 / 0.057735 = 3.464102 (t² = 12): p = 1 - (1/2 + 3.464102 / (2 sqrt 14)) = 0.037090.
    assert test.p_above == pytest.approx(1 - t2_cdf(math.sqrt(12)), abs=1e-9)
    assert test.p_above == pytest.approx(0.037090, abs=1e-6)
    assert test.p_below == pytest.approx(1 - 0.037090, abs=1e-6)
    # TOST at ±0.05: above -0.05, t = 0.25 / 0.057735 = 4.330127: p = 0.024707; below +0.05, t = 2.598076
    # on the wrong side: p = F(2.598076) = 1/2 + 2.598076 / (2 sqrt 8.75) = 0.939155. TOST's p: the larger.
    assert test.p_over_low == pytest.approx(1 - t2_cdf(4.330127), abs=1e-6)
    assert test.p_over_low == pytest.approx(0.024707, abs=1e-6)
    assert test.p_within == test.p_under_high == pytest.approx(0.939155, abs=1e-6)


def test_paired_contrast_uses_the_seeds_both_arms_have():
    # a − b per seed: 0.4 − 0.2, 0.5 − 0.1, 0.6 − 0.3 = [0.2, 0.4, 0.3]: mean 0.3, sd 0.1, 0.3 ± 0.248414.
    a, b = {0: 0.4, 1: 0.5, 2: 0.6}, {0: 0.2, 1: 0.1, 2: 0.3}
    test = st.contrast_test([(1.0, a), (-1.0, b)], 0.0, 0.05)
    assert (test.estimate, test.low, test.high) == pytest.approx((0.3, 0.051586, 0.548414), abs=1e-6)
    # The same numbers unpaired (Welch, 4 df) would be 0.3 ± 2.776445 * 0.081650 = ± 0.226696: the pairing
    # matters, which is why it is used where it exists. Constant differences: the interval is the point.
    same = st.contrast_test([(1.0, a), (-1.0, {0: 0.1, 1: 0.2, 2: 0.3})], 0.0, 0.05)
    assert (same.low, same.high, same.sd) == (pytest.approx(0.3), pytest.approx(0.3), 0.0) and same.every_seed_the_same
    assert (same.p_above, same.p_below) == (0.0, 1.0)
    # A seed one arm lacks leaves the contrast, and the test says so: 2 seeds, arms of 3 and 2.
    short = st.contrast_test([(1.0, a), (-1.0, {0: 0.2, 1: 0.1})], 0.0, 0.05)
    assert (short.seeds, short.arm_seeds, short.estimate) == (2, (3, 2), pytest.approx(0.3))
    # A difference of gains is a four-arm contrast per seed: (0.6-0.2)-(0.5-0.2), (0.7-0.2)-(0.7-0.2),
    # (0.8-0.2)-(0.6-0.2) = [0.1, 0.0, 0.2]: mean 0.1, sd 0.1, 0.1 ± 0.248414.
    arms = [(1.0, {0: 0.6, 1: 0.7, 2: 0.8}), (-1.0, {s: 0.2 for s in range(3)}),
            (-1.0, {0: 0.5, 1: 0.7, 2: 0.6}), (1.0, {s: 0.2 for s in range(3)})]
    gains = st.contrast_test(arms, 0.0, 0.05)
    assert (gains.estimate, gains.low, gains.high) == pytest.approx((0.1, -0.148414, 0.348414), abs=1e-6)
    # One seed: no spread, no interval, no test.
    lone = st.contrast_test([(1.0, {0: 0.8}), (-1.0, {0: 0.2})], 0.0, 0.05)
    assert (lone.low, lone.high, lone.p_above, lone.p_below) == (-math.inf, math.inf, 1.0, 1.0)


def test_unpaired_welch_only_where_no_seed_is_shared():
    # [0.4, 0.5, 0.6] on seeds 0-2 against [0.1, 0.2, 0.3] on seeds 3-5: SE² = 0.01/3 + 0.01/3, SE =
    # 0.081650, Welch df = 4: 0.3 ± 2.776445 * 0.081650 = [0.073304, 0.526696].
    test = st.contrast_test([(1.0, {0: 0.4, 1: 0.5, 2: 0.6}), (-1.0, {3: 0.1, 4: 0.2, 5: 0.3})], 0.0, 0.05)
    assert not test.paired and test.arm_seeds == (3, 3)
    assert (test.estimate, test.low, test.high) == pytest.approx((0.3, 0.073304, 0.526696), abs=1e-6)
    # Its p-values are scipy's Welch tests and statsmodels' TOST on unequal variances.
    a, b = np.array([0.4, 0.5, 0.6, 0.9]), np.array([0.1, 0.25, 0.3])
    test = st.welch_test(a, b, 0.1, 0.05)
    scipy_ci = stats.ttest_ind(a, b, equal_var=False).confidence_interval()
    assert (test.low, test.high) == pytest.approx((scipy_ci.low, scipy_ci.high))
    assert test.p_above == pytest.approx(stats.ttest_ind(a - 0.1, b, equal_var=False, alternative="greater").pvalue)
    assert test.p_within == pytest.approx(ttost_ind(a, b, 0.05, 0.15, usevar="unequal")[0])
    with pytest.raises(ValueError, match="none in common"):
        st.contrast_test([(1.0, {0: 1.0}), (-1.0, {1: 1.0}), (1.0, {2: 1.0})], 0.0, 0.05)


def test_fieller_interval_is_the_paired_test_inverted():
    # b constant: the ratio's interval is a's t-interval over b's mean: (2 ± 4.302653 / sqrt 3) / 1 =
    # [-0.484138, 4.484138]. By the quadratic: A = 1, B = 2, C = 4 − 18.512821 / 3 = −2.170940, roots
    # 2 ± sqrt(4 + 2.170940).
    ratio, low, high = st.fieller_interval({0: 1.0, 1: 2.0, 2: 3.0}, {0: 1.0, 1: 1.0, 2: 1.0})
    assert (ratio, low, high) == pytest.approx((2.0, -0.484138, 4.484138), abs=1e-6)
    # At either end ρ of the interval the paired contrast a − ρ b has an end of its interval at 0 exactly.
    a, b = {0: 0.71, 1: 0.63, 2: 0.74}, {0: 0.44, 1: 0.21, 2: 0.33}
    ratio, low, high = st.fieller_interval(a, b)
    assert ratio == pytest.approx(2.08 / 0.98)
    assert st.contrast_test([(1.0, a), (-low, b)], 0.0, 0.05).low == pytest.approx(0.0, abs=1e-9)
    assert st.contrast_test([(1.0, a), (-high, b)], 0.0, 0.05).high == pytest.approx(0.0, abs=1e-9)
    # A denominator that could be zero: no bounded interval.
    assert st.fieller_interval({0: 1.0, 1: 2.0}, {0: -1.0, 1: 1.5})[1:] == (-math.inf, math.inf)


def test_bonferroni_by_hand():
    # Each p times the 4 tests: [0.04, 0.16, 0.12, 0.02], capped at 1.
    assert st.bonferroni([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.04, 0.16, 0.12, 0.02])
    assert st.bonferroni([0.3]) == [0.3] and st.bonferroni([]) == []
    assert st.bonferroni([0.6, 0.5]) == pytest.approx([1.0, 1.0])


def test_tost_is_around_the_threshold_not_zero():
    # Per seed [-0.10, -0.11, -0.09] against threshold -0.10, margin 0.05: mean -0.10, sd 0.01, SE
    # 0.005774. TOST's halves: t = (-0.10 + 0.15) / 0.005774 = 8.660254 above -0.15 and t = -8.660254 below
    # -0.05, each p = 1/2 − 8.660254 / (2 sqrt(75 + 2)) = 0.006537 (a t with 2 df: F(t) = 1/2 + t / (2 sqrt(t² + 2))):
    # no difference that matters. Bounds at ±0.05 around 0 instead would put -0.10 outside them (p > 0.5).
    test = st.paired_test([-0.10, -0.11, -0.09], -0.10, 0.05)
    half = 0.5 - 8.660254 / (2 * math.sqrt(77))
    assert (test.p_over_low, test.p_under_high) == pytest.approx((half, half), abs=1e-6)
    assert test.p_within == pytest.approx(0.006537, abs=1e-6)
    assert st.verdict(st.all_of([test]), 0.025) == "no difference that matters"
    # Unpaired the same: Welch against the threshold's band. a − b = -0.10 with both arms' sd 0.01.
    welch = st.welch_test([0.40, 0.41, 0.39], [0.50, 0.51, 0.49], -0.10, 0.05)
    assert welch.p_within < 0.025 and st.verdict(st.all_of([welch]), 0.025) == "no difference that matters"


def test_the_no_difference_halves_of_several_contrasts_are_corrected():
    # Two contrasts: every one above −margin (largest p_over_low 0.001) and some below +margin, a union
    # of two one-sided tests: Bonferroni, 2 · 0.015 = 0.03 > 0.025, so not resolved; uncorrected, 0.015
    # would read "no difference".
    near = st.all_of([make(0.3, 0.7, 0.001, 0.015), make(0.3, 0.7, 0.001, 0.9)])
    assert near.within == pytest.approx(0.03)
    assert st.verdict(near, 0.025) == "not resolved"
    # One contrast: no correction, 0.015 < 0.025.
    assert st.verdict(st.all_of([make(0.3, 0.7, 0.001, 0.015)]), 0.025) == "no difference that matters"


def test_tost_power_and_seeds_needed_by_hand():
    # Effect 0 inside a margin of one sd, each half at 2.5%: the lower bound on TOST's power with n seeds
    # is 2 · (1 − F_nct(t_{0.975, n−1}; n − 1, sqrt n)) − 1, the two halves symmetric. Normal approximation:
    # n ≈ (z_0.975 + z_0.9)² = (1.959964 + 1.281552)² = 10.5, plus the t's: 13 (power 0.812; 12: 0.780).
    def power(n: int) -> float:
        return 2 * (1 - stats.nct.cdf(stats.t.ppf(0.975, n - 1), n - 1, math.sqrt(n))) - 1

    assert st.tost_power(0.0, 0.05, 0.05, 13, 0.025, 0.025) == pytest.approx(power(13))
    assert power(13) >= 0.8 > power(12)
    assert st.tost_seeds_needed(0.0, 0.05, 0.05, 0.025, 0.025, 0.8, 50) == 13
    # Outside the margin, or no spread: no TOST route.
    assert st.tost_seeds_needed(0.06, 0.05, 0.05, 0.025, 0.025, 0.8, 50) is None
    assert st.tost_seeds_needed(0.0, 0.05, math.nan, 0.025, 0.025, 0.8, 50) is None
    # A stricter level needs more seeds.
    assert st.tost_seeds_needed(0.0, 0.05, 0.05, 0.025 / 10, 0.025 / 10, 0.8, 50) > 13


def test_the_four_verdicts_and_their_precedence():
    level = 0.025
    assert st.verdict(PValues(0.01, 0.99, 0.5), level) == "reproduces"
    assert st.verdict(PValues(0.99, 0.01, 0.5), level) == "contradicted"
    assert st.verdict(PValues(0.3, 0.7, 0.01), level) == "no difference that matters"
    assert st.verdict(PValues(0.3, 0.7, 0.2), level) == "not resolved"
    # Above the threshold and inside the margin at once: the direction first.
    assert st.verdict(PValues(0.01, 0.99, 0.01), level) == "reproduces"
    # On crafted intervals: [0.001, 0.002, 0.003] against 0 with margin 0.03 is 0.002 ± 0.002484 =
    # [-0.000484, +0.004484]: not clearly above 0 (p 0.037) but well inside ±0.03.
    inside = st.paired_test([0.001, 0.002, 0.003], 0.0, 0.03)
    assert (inside.low, inside.high) == pytest.approx((-0.000484, 0.004484), abs=1e-6)
    assert st.verdict(st.all_of([inside]), level) == "no difference that matters"
    above = st.paired_test([0.1, 0.2, 0.3], -0.1, 0.05)  # [-0.048, +0.448] above -0.1
    below = st.paired_test([-0.3, -0.4, -0.5], 0.0, 0.05)  # [-0.648, -0.152]
    across = st.paired_test([0.1, 0.2, 0.3], 0.0, 0.05)  # [-0.048, +0.448]: 0 inside, and ±0.05 too narrow
    assert [st.verdict(st.all_of([t]), level) for t in (above, below, across)] == [
        "reproduces", "contradicted", "not resolved"]
    # A tie on every seed is on neither side of the threshold: within the margin, no difference; a
    # constant just below it is contradicted.
    assert st.verdict(st.all_of([st.paired_test([0.0] * 3, 0.0, 0.05)]), level) == "no difference that matters"
    assert st.verdict(st.all_of([st.paired_test([-0.01] * 3, 0.0, 0.05)]), level) == "contradicted"


def make(p_above: float, p_below: float, p_over_low: float = 0.5, p_under_high: float = 0.5) -> ContrastTest:
    return ContrastTest(0.0, -1.0, 1.0, 3, (3, 3), True, 0.1, 0.0, 0.05, p_above, p_below, p_over_low, p_under_high)


def test_intersection_union_over_baselines():
    # Holds against each: the largest p (0.2), so one baseline that is not beaten decides.
    decisive, open_ = make(0.001, 0.999), make(0.2, 0.8)
    assert st.all_of([decisive, open_]).above == 0.2
    assert st.verdict(st.all_of([decisive, open_]), 0.025) == "not resolved"
    assert st.verdict(st.all_of([decisive, make(0.01, 0.99)]), 0.025) == "reproduces"
    # Contradicted against one is enough, with Bonferroni over the two: 2 * 0.004 = 0.008.
    contradicted = make(0.996, 0.004)
    assert st.all_of([decisive, contradicted]).below == pytest.approx(0.008)
    assert st.verdict(st.all_of([decisive, contradicted]), 0.025) == "contradicted"
    assert st.all_of([make(0.9, 0.02), make(0.9, 0.02)]).below == pytest.approx(0.04)  # not < 0.025
    # No difference that matters: every one above −margin (largest: 0.01) and one below +margin
    # (Bonferroni: 2 * 0.003 = 0.006), the larger of the two.
    near = st.all_of([make(0.3, 0.7, 0.01, 0.003), make(0.3, 0.7, 0.001, 0.9)])
    assert near.within == pytest.approx(0.01)
    # One test: its own p-values, TOST's the larger half.
    assert st.all_of([make(0.3, 0.7, 0.01, 0.02)]) == PValues(0.3, 0.7, 0.02)


def test_seeds_needed_against_the_noncentral_t():
    # Effect 0.1, sd 0.1 (d = 1), one-sided 2.5%, 80% power. Normal approximation: (z_0.975 + z_0.8)² / d²
    # = (1.959964 + 0.841621)² = 7.85, plus about z²/2 = 1.9 for the t: ~9.8, so 10. Exactly: the
    # power of a one-sample t-test with n seeds is 1 − F_nct(t_{0.975, n−1}; n − 1, d sqrt n).
    def power(n: int, d: float = 1.0) -> float:
        return 1 - stats.nct.cdf(stats.t.ppf(0.975, n - 1), n - 1, d * math.sqrt(n))

    assert st.seeds_needed(0.1, 0.1, 0.025, 0.8, 50) == 10
    assert power(10) >= 0.8 > power(9)  # 0.803 and 0.748
    assert st.seeds_needed(-0.1, 0.1, 0.025, 0.8, 50) == 10  # the distance from the threshold, either side
    # Unpaired, equal arms: about twice the normal approximation, 2 * 7.85 + 1, so 17 per arm.
    assert st.seeds_needed(0.1, 0.1, 0.025, 0.8, 50, paired=False) == 17
    # A huge effect: 2 (a t-test needs a spread); a tiny one, none measured, or one seed: beyond the cap.
    assert st.seeds_needed(5.0, 0.1, 0.025, 0.8, 50) == 2
    assert st.seeds_needed(0.001, 0.1, 0.025, 0.8, 50) is None
    assert st.seeds_needed(0.0, 0.1, 0.025, 0.8, 50) is None
    assert st.seeds_needed(0.1, math.nan, 0.025, 0.8, 50) is None
    assert st.seeds_needed(0.05, 0.1, 0.025, 0.8, 30) is None  # 34 > 30


def test_every_list_is_read_at_alpha_over_2k_so_any_wrong_verdict_is_at_most_alpha():
    # docs/statistics.md, "Family-wise error control": with each one-sided test of all three lists at
    # alpha / (2 k), a setting errs only by a true null rejected at that level (at the threshold itself,
    # by one of two), so a family of k errs anywhere with probability at most k · 2 · alpha / (2 k) = alpha.
    # The level each list is read at, in a family of k = 4: 0.05 / 8 = 0.00625, just below decides and
    # just above does not, for holds, does not hold and no difference alike.
    from dtla.report import claims
    from dtla.report.claims import Claim

    edge = 0.05 / 8
    for below_edge, word in ((0.99 * edge, None), (1.01 * edge, "not resolved")):
        for side, decided in (("above", "reproduces"), ("below", "contradicted"), ("within", "no difference that matters")):
            p = {"above": (below_edge, 1 - below_edge, 0.5, 0.5), "below": (1 - below_edge, below_edge, 0.5, 0.5),
                 "within": (0.5, 0.5, below_edge, below_edge)}[side]
            found = claims.family("f", "t", [Claim("c", "q", (make(*p),))] + [Claim("c", "q", (make(0.5, 0.5),))] * 3)
            assert found.claims[0].verdict == (word or decided), (side, below_edge)
            assert found.claims[0].test_level == pytest.approx(edge)


def test_a_verdict_is_where_its_interval_at_the_verdict_level_lies():
    # Families of 4 one-contrast settings, some at the threshold, some at its margin, some far: every
    # verdict is where Claim.bounds lies (above, below, inside the margin, across), which the 95% interval
    # alone would not say: 10 seeds, sd 0.02 or 0.08, margin 0.05.
    from dtla.report import claims
    from dtla.report.claims import Claim

    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(25):
        found = claims.family("f", "t", [Claim("c", "q", (st.paired_test(rng.normal(theta, sd, 10), 0.0, 0.05),))
                                         for theta, sd in zip(rng.choice([0.0, 0.01, 0.03, 0.05, -0.02, -0.06], 4),
                                                              rng.choice([0.02, 0.08], 4))])
        assert all(claims.interval_agrees(claim) for claim in found.claims)
        seen |= {claim.verdict for claim in found.claims}
    assert seen == {"reproduces", "contradicted", "no difference that matters", "not resolved"}
    # A wrong verdict would disagree: the same interval read at 95% beside a Bonferroni verdict.
    lone = Claim("c", "q", (st.paired_test([0.10, 0.15, 0.20], 0.0, 0.05),))  # 95%: [+0.026, +0.274]
    wide = claims.family("f", "t", [lone] * 4).claims[0]
    assert wide.verdict == "not resolved" and wide.bounds[0] < 0 < lone.interval.low
