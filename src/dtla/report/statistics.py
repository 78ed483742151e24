"""The statistics of the claims' verdicts: thin wrappers around ``scipy.stats`` and ``statsmodels``,
each named for what it answers (docs/statistics.md says why each was chosen).

Every seed is a replicate of the whole pipeline: seed s of every method shares its expert, its
dataset, its labelled subsets and its LAM, so two arms measured on the same seeds are *paired*,
and a contrast between them is estimated on its per-seed values (:func:`contrast_test`): a
one-sample t-test with ``k − 1`` degrees of freedom over the seeds both arms have. Only arms that
share no seed are compared unpaired, by Welch's test.

A contrast ``θ`` is tested against its claim's ``threshold`` t with a ``margin`` m set in advance
(params.yaml, ``claims``): three one-sided tests, ``θ > t`` (the claim holds), ``θ < t`` (it
does not) and TOST's ``t − m < θ < t + m`` (no difference that matters); :func:`bonferroni` corrects
each within a claim family, :func:`verdict` reads the corrected p-values, :func:`all_of` combines
the tests of a claim that must hold on several contrasts at once (an intersection-union test),
:func:`seeds_needed` says how many seeds would resolve an open one, :func:`fieller_interval` gives
a paired ratio's interval.

References: Colas, Sigaud & Oudeyer (2018), *How many random seeds?*; Henderson et al. (2018),
*Deep reinforcement learning that matters*; Agarwal et al. (2021), *Deep reinforcement learning at
the edge of the statistical precipice*; Schuirmann (1987) for TOST; Berger (1982); Fieller (1954).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace
from typing import Mapping, Sequence

import numpy as np
from scipy import stats
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.power import TTestIndPower, TTestPower
from statsmodels.stats.weightstats import ttost_ind, ttost_paired

REPRODUCES, CONTRADICTED = "reproduces", "contradicted"
NO_DIFFERENCE, NOT_RESOLVED = "no difference that matters", "not resolved"
VERDICTS = (REPRODUCES, CONTRADICTED, NO_DIFFERENCE, NOT_RESOLVED)


@dataclass(frozen=True)
class ContrastTest:
    """One contrast ``θ`` in one setting against its claim's threshold and margin.

    ``estimate`` and its ``confidence`` interval [``low``, ``high``] (-inf / inf where there is no
    spread to measure: one seed); ``seeds`` the seeds it rests on (paired: those every arm has),
    ``arm_seeds`` each arm's own count; ``sd`` the standard deviation of the per-seed contrasts
    (paired) or the two arms' pooled one (unpaired). The one-sided p-values: ``p_above`` of
    ``θ > threshold``, ``p_below`` of ``θ < threshold``, and TOST's halves ``p_over_low`` of
    ``θ > threshold − margin`` and ``p_under_high`` of ``θ < threshold + margin``."""

    estimate: float
    low: float
    high: float
    seeds: int
    arm_seeds: tuple[int, ...]
    paired: bool
    sd: float
    threshold: float
    margin: float
    p_above: float
    p_below: float
    p_over_low: float
    p_under_high: float
    # The standard error of ``estimate`` and its degrees of freedom (k − 1 paired, Welch–Satterthwaite
    # unpaired): :meth:`bounds` gives the interval at any level. nan where there is no spread.
    se: float = math.nan
    df: float = math.nan
    # Each arm's mean over the seeds the contrast uses (the same seeds for every arm when paired).
    arm_means: tuple[float, ...] = ()
    # In a draft report: the seeds the params expect that the arms lack (then no verdict is given).
    lacking: int = 0

    def bounds(self, low_level: float, high_level: float) -> tuple[float, float]:
        """The interval whose lower end is the one-sided ``1 − low_level`` bound and upper end the
        one-sided ``1 − high_level`` bound: the lower end is above a value exactly where the one-sided
        t-test of ``θ > value`` rejects at ``low_level``, and the upper end below it exactly where
        ``θ < value`` does at ``high_level`` (a symmetric two-sided interval where the levels are equal)."""
        if not math.isfinite(self.se):
            return self.low, self.high
        if self.se == 0.0:
            return self.estimate, self.estimate
        return (self.estimate - float(stats.t.ppf(1 - low_level, self.df)) * self.se,
                self.estimate + float(stats.t.ppf(1 - high_level, self.df)) * self.se)

    @property
    def p_within(self) -> float:
        """TOST's p-value: the larger of its two one-sided halves."""
        return max(self.p_over_low, self.p_under_high)

    @property
    def every_seed_the_same(self) -> bool:
        return self.seeds >= 2 and self.low == self.high


def _degenerate_p(estimate: float, threshold: float, margin: float) -> tuple[float, float, float, float]:
    """p-values where every seed's contrast is the same: the tests are certain (0) or void (1). A
    value exactly at the threshold on every seed (a tie at the ceiling, say) is on neither side: it
    is no difference, within any margin."""
    return (float(estimate <= threshold), float(estimate >= threshold),
            float(estimate <= threshold - margin), float(estimate >= threshold + margin))


def paired_test(values: Sequence[float], threshold: float, margin: float, confidence: float = 0.95,
                arm_seeds: tuple[int, ...] = (), arm_means: tuple[float, ...] = ()) -> ContrastTest:
    """The per-seed contrasts ``values`` (one per seed both arms have): their mean, its t-interval
    with ``k − 1`` degrees of freedom (``scipy.stats.t``), one-sided t-tests of the mean against
    ``threshold`` (``scipy.stats.ttest_1samp``) and TOST against ``threshold ± margin``
    (``statsmodels.stats.weightstats.ttost_paired``, the contrasts against zeros)."""
    x = np.asarray(values, dtype=float)
    k = len(x)
    arm_seeds = arm_seeds or (k,)
    mean = float(x.mean())
    if k < 2:  # no seed-to-seed variation to measure: no interval, no test
        return ContrastTest(mean, -math.inf, math.inf, k, arm_seeds, True, math.nan, threshold, margin, 1.0, 1.0, 1.0, 1.0,
                            arm_means=arm_means)
    sd = float(x.std(ddof=1))
    if sd <= 1e-12 * max(1.0, abs(mean)):  # every seed the same, up to the rounding of a difference
        return ContrastTest(mean, mean, mean, k, arm_seeds, True, 0.0, threshold, margin,
                            *_degenerate_p(mean, threshold, margin), se=0.0, df=k - 1, arm_means=arm_means)
    half = float(stats.t.ppf(0.5 + confidence / 2, k - 1)) * sd / math.sqrt(k)
    above = float(stats.ttest_1samp(x, threshold, alternative="greater").pvalue)
    below = float(stats.ttest_1samp(x, threshold, alternative="less").pvalue)
    _, (_, over_low, _), (_, under_high, _) = ttost_paired(x, np.zeros(k), threshold - margin, threshold + margin)
    return ContrastTest(mean, mean - half, mean + half, k, arm_seeds, True, sd, threshold, margin,
                        above, below, float(over_low), float(under_high), sd / math.sqrt(k), k - 1, arm_means)


def welch_test(a: Sequence[float], b: Sequence[float], threshold: float, margin: float,
               confidence: float = 0.95) -> ContrastTest:
    """mean(a) − mean(b) of two arms that share no seed: Welch's interval and one-sided tests
    (``scipy.stats.ttest_ind(equal_var=False)``, the threshold taken off ``a``) and TOST
    (``statsmodels.stats.weightstats.ttost_ind(usevar="unequal")``)."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    estimate = float(x.mean() - y.mean())
    seeds = min(len(x), len(y))
    if seeds < 2:
        return ContrastTest(estimate, -math.inf, math.inf, seeds, (len(x), len(y)), False, math.nan, threshold, margin,
                            1.0, 1.0, 1.0, 1.0, arm_means=(float(x.mean()), float(y.mean())))
    sd = math.sqrt((x.var(ddof=1) + y.var(ddof=1)) / 2)
    if sd <= 1e-12 * max(1.0, abs(estimate)):
        return ContrastTest(estimate, estimate, estimate, seeds, (len(x), len(y)), False, 0.0, threshold, margin,
                            *_degenerate_p(estimate, threshold, margin), se=0.0, df=float(welch_df(x, y)),
                            arm_means=(float(x.mean()), float(y.mean())))
    welch = stats.ttest_ind(x, y, equal_var=False)
    interval = welch.confidence_interval(confidence)
    above = float(stats.ttest_ind(x - threshold, y, equal_var=False, alternative="greater").pvalue)
    below = float(stats.ttest_ind(x - threshold, y, equal_var=False, alternative="less").pvalue)
    _, (_, over_low, _), (_, under_high, _) = ttost_ind(x, y, threshold - margin, threshold + margin, usevar="unequal")
    return ContrastTest(estimate, float(interval.low), float(interval.high), seeds, (len(x), len(y)), False, sd,
                        threshold, margin, above, below, float(over_low), float(under_high),
                        math.sqrt(x.var(ddof=1) / len(x) + y.var(ddof=1) / len(y)), welch_df(x, y),
                        (float(x.mean()), float(y.mean())))


def welch_df(x: np.ndarray, y: np.ndarray) -> float:
    """The Welch–Satterthwaite degrees of freedom of mean(x) − mean(y)."""
    vx, vy = x.var(ddof=1) / len(x), y.var(ddof=1) / len(y)
    if vx + vy == 0:
        return float(len(x) + len(y) - 2)
    return float((vx + vy) ** 2 / (vx ** 2 / (len(x) - 1) + vy ** 2 / (len(y) - 1)))


def contrast_test(arms: Sequence[tuple[float, Mapping[int, float]]], threshold: float, margin: float,
                  confidence: float = 0.95) -> ContrastTest:
    """``Σ c_i · arm_i`` over arms ``(c_i, {seed: value})``: paired on the seeds every arm has (a
    seed one arm lacks leaves the contrast, and ``arm_seeds`` beside ``seeds`` says so), Welch's
    unpaired test where two arms share no seed at all. Raises for three or more arms without a
    common seed (no per-seed contrast, and a Welch contrast of many arms is not offered here)."""
    common = sorted(set.intersection(*(set(values) for _, values in arms)))
    arm_seeds = tuple(len(values) for _, values in arms)
    # A draft report's arms carry the seeds the params expect that they lack (results.SeedValues).
    lacking = sum(len(getattr(values, "lacking", ())) for _, values in arms)
    if lacking:
        return replace(_contrast_test(arms, common, arm_seeds, threshold, margin, confidence), lacking=lacking)
    return _contrast_test(arms, common, arm_seeds, threshold, margin, confidence)


def _contrast_test(arms: Sequence[tuple[float, Mapping[int, float]]], common: list[int], arm_seeds: tuple[int, ...],
                   threshold: float, margin: float, confidence: float) -> ContrastTest:
    if common:
        per_seed = [sum(c * values[seed] for c, values in arms) for seed in common]
        means = tuple(float(np.mean([values[seed] for seed in common])) for _, values in arms)
        return paired_test(per_seed, threshold, margin, confidence, arm_seeds, means)
    if len(arms) != 2:
        raise ValueError(f"a contrast of {len(arms)} arms whose seeds {[sorted(v) for _, v in arms]} have none in common")
    (ca, a), (cb, b) = arms
    return welch_test([ca * v for v in a.values()], [-cb * v for v in b.values()], threshold, margin, confidence)


def fieller_interval(a: Mapping[int, float], b: Mapping[int, float], confidence: float = 0.95) -> tuple[float, float, float]:
    """mean(a) / mean(b) on the seeds both have, and Fieller's interval with their per-seed
    covariance: the ρ where the paired t-test of ``a − ρ b`` does not reject, i.e. the solutions of
    ``(m_a − ρ m_b)² ≤ t² (s_aa − 2ρ s_ab + ρ² s_bb) / k``. So the interval excludes ρ exactly where
    the paired test of ``a − ρ b = 0`` rejects at that level: the ratio and the contrast agree.
    (-inf, inf) where the denominator is not clearly above zero (or one seed)."""
    common = sorted(set(a) & set(b))
    x, y = np.array([a[s] for s in common]), np.array([b[s] for s in common])
    k = len(common)
    ma, mb = float(x.mean()), float(y.mean())
    ratio = ma / mb if mb else math.inf
    if k < 2:
        return ratio, -math.inf, math.inf
    t2 = float(stats.t.ppf(0.5 + confidence / 2, k - 1)) ** 2 / k
    covariance = np.cov(x, y, ddof=1)
    saa, sab, sbb = float(covariance[0, 0]), float(covariance[0, 1]), float(covariance[1, 1])
    # The quadratic A ρ² − 2 B ρ + C ≤ 0.
    quad_a, quad_b, quad_c = mb ** 2 - t2 * sbb, ma * mb - t2 * sab, ma ** 2 - t2 * saa
    if quad_a <= 0:
        return ratio, -math.inf, math.inf
    # The estimate m_a / m_b always solves the inequality, so the discriminant is >= 0 but for rounding.
    root = math.sqrt(max(quad_b ** 2 - quad_a * quad_c, 0.0))
    return ratio, (quad_b - root) / quad_a, (quad_b + root) / quad_a


@dataclass(frozen=True)
class PValues:
    """A setting's three one-sided p-values: the claim holds, it does not, no difference that matters."""

    above: float
    below: float
    within: float


def all_of(tests: Sequence[ContrastTest]) -> PValues:
    """The p-values of a claim that must hold on every contrast of ``tests`` at once (Prompt-DTLA
    over 1.4x *each* baseline; the shifted return above the same room's *and* above no prompt).

    - holds: every ``θ_i > t_i`` (an intersection-union test: the largest p_above; Berger 1982);
    - does not: some ``θ_i < t_i``, a union of k one-sided tests: Bonferroni, ``min(1, k · min p_below)``;
    - no difference that matters: ``min_i (θ_i − t_i)`` within its margin, i.e. every ``θ_i > t_i − m_i``
      (largest p_over_low) and some ``θ_i < t_i + m_i`` (Bonferroni on p_under_high), the larger of
      the two.
    With one test these are its own p-values (TOST's p the larger of its halves)."""
    k = len(tests)
    return PValues(max(t.p_above for t in tests), min(1.0, k * min(t.p_below for t in tests)),
                   max(max(t.p_over_low for t in tests), min(1.0, k * min(t.p_under_high for t in tests))))


def bonferroni(p_values: Sequence[float]) -> list[float]:
    """Bonferroni's adjusted p-values, ``min(1, k · p)`` over the k tests
    (``statsmodels.stats.multitest.multipletests``, ``method="bonferroni"``): a test rejected where its
    adjusted p is below α is one rejected at α / k, so an interval at the level α / k shows exactly
    the rejections (docs/statistics.md, "Family-wise error control")."""
    if not p_values:
        return []
    return [float(p) for p in multipletests(list(p_values), method="bonferroni")[1]]


def verdict(p: PValues, level: float) -> str:
    """The verdict from (corrected) one-sided p-values, each tested at ``level``. Precedence: the
    claim's side first, then the other side (they cannot both be rejected: p_above + p_below = 1
    for a t-test), then no difference that matters, else not resolved. So an interval entirely
    above the threshold but inside the margin reads *reproduces* (the direction is decided; it is
    small, which the estimate shows)."""
    if p.above < level:
        return REPRODUCES
    if p.below < level:
        return CONTRADICTED
    if p.within < level:
        return NO_DIFFERENCE
    return NOT_RESOLVED


def seeds_needed(effect: float, sd: float, level: float, power: float, cap: int, paired: bool = True) -> int | None:
    """The seeds per arm a one-sided t-test at ``level`` needs to detect ``effect`` (the estimate's
    distance from the threshold) with probability ``power`` if the seeds vary as observed (``sd``):
    ``statsmodels.stats.power.TTestPower`` (paired: a one-sample test of the per-seed contrasts) or
    ``TTestIndPower`` (unpaired, equal arms), effect size ``effect / sd``. At least 2 (a t-test needs a
    spread); None where it exceeds ``cap``, where there is no effect (the estimate at the threshold)
    or no spread measured (one seed)."""
    if not (math.isfinite(sd) and sd > 0) or effect == 0 or not math.isfinite(effect):
        return None
    solver = TTestPower() if paired else TTestIndPower()
    size = abs(effect) / sd
    # The root finder fails where two seeds already suffice (a huge effect) or none would (a tiny one).
    if solver.power(size, 2, level, alternative="larger") >= power:  # (effect size, seeds per arm, level)
        return 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # statsmodels warns, then returns nan, where it finds no root
        try:
            n = float(solver.solve_power(effect_size=size, alpha=level, power=power, alternative="larger"))
        except (ValueError, RuntimeError):
            return None
    if not math.isfinite(n):
        return None
    needed = max(2, math.ceil(n - 1e-9))
    return needed if needed <= cap else None


def tost_power(effect: float, margin: float, sd: float, seeds: int, low_level: float, high_level: float,
               paired: bool = True) -> float:
    """A lower bound on TOST's power: the chance that both one-sided halves reject (``θ > t − m`` at
    ``low_level``, ``θ < t + m`` at ``high_level``) with ``seeds`` per arm, if the contrast's true
    distance from the threshold is ``effect`` and the seeds vary by ``sd``: ``P1 + P2 − 1`` from the
    noncentral t of each half (``scipy.stats.nct``; the two halves' rejections overlap, so their
    joint chance is at least that)."""
    df = seeds - 1 if paired else 2 * seeds - 2
    se = sd / math.sqrt(seeds) if paired else sd * math.sqrt(2 / seeds)
    over = float(stats.nct.sf(stats.t.ppf(1 - low_level, df), df, (effect + margin) / se))
    under = float(stats.nct.cdf(-stats.t.ppf(1 - high_level, df), df, (effect - margin) / se))
    return over + under - 1


def tost_seeds_needed(effect: float, margin: float, sd: float, low_level: float, high_level: float, power: float,
                      cap: int, paired: bool = True) -> int | None:
    """The fewest seeds per arm (2 to ``cap``) at which TOST would show "no difference that matters"
    with probability ``power`` (:func:`tost_power`) for a true distance ``effect`` from the threshold
    and spread ``sd``; None where ``effect`` is not inside the margin, there is no spread measured, or
    more than ``cap`` are needed."""
    if not (math.isfinite(sd) and sd > 0) or not math.isfinite(effect) or abs(effect) >= margin:
        return None
    return next((n for n in range(2, cap + 1) if tost_power(effect, margin, sd, n, low_level, high_level, paired)
                 >= power), None)
