"""The paper's claims checked on our seeds: each compared quantity, its 95% confidence interval
over seeds, and a verdict. ``families.py`` groups them by claim, ``tables.py`` and ``figures.py``
only format what these return.

Seeds are the replicates: each method's value at a grid point is one number per seed (the
return of a whole evaluation), and an interval says how far the seeds' mean could be from the
mean of many seeds. Every interval is a t-interval from ``scipy.stats``:

- a **difference** of two methods' seed means, a **gain** with N (one method at two N) and a
  **difference of gains** are sums ``Σ c_i · mean_i`` of independent seed means: standard error
  ``sqrt(Σ c_i² s_i² / k_i)`` with Welch–Satterthwaite degrees of freedom, the quantile from
  ``scipy.stats.t`` (for two groups this is exactly Welch's interval,
  ``scipy.stats.ttest_ind(equal_var=False).confidence_interval()``). The groups are taken as
  independent although one seed's methods share its subset: unpaired, so if anything too wide.
- a **ratio** of two seed means: on the log scale by the delta method
  (``var log m ≈ s² / (k m²)``), the same Welch–Satterthwaite degrees of freedom, then
  exponentiated, so it stays positive and is asymmetric as a ratio's should be.

A verdict compares the interval with the paper's direction, ``quantity > threshold``:
**reproduces** when the whole interval is above it, **contradicted** when none of it is (the
interval excludes the paper's direction; a value exactly at the threshold on every seed counts,
since "beats" is then false), else **not resolved** with this many seeds. With one seed there is
no seed-to-seed variation to measure, hence no interval and no verdict but "not resolved".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from scipy import stats

from dtla.report.results import BASELINES, DEFAULT_VARIANT, NO_PRIOR_IDM, PROMPT_CONTROLS, no_prior_lam

CONFIDENCE = 0.95
# "over 40% improvement over the next best baseline" (paper, Insight #2): the ratio's threshold.
PAPER_RATIO = 1.4
REPRODUCES, CONTRADICTED = "reproduces", "contradicted"


@dataclass(frozen=True)
class Interval:
    """A point estimate and its 95% confidence interval; ``seeds`` is the fewest seeds of any term.

    ``low`` and ``high`` are -inf / inf where there is no interval (a term with one seed)."""

    estimate: float
    low: float
    high: float
    seeds: int


# A claim's setting: (name, value) pairs, such as (("env", "GoToDoorNew"), ("n", "10")); a table
# of a claim family has a column per name.
Setting = tuple[tuple[str, str], ...]
# Setting names shown by their value alone in words ("GoToDoorNew", not "env = GoToDoorNew").
VALUE_ONLY = ("env", "checkpoint", "prompt")


@dataclass(frozen=True)
class Claim:
    """One claim of the paper on one quantity in one setting: ``quantity`` (words) is
    ``interval`` (a difference, a gain or a ratio, as ``kind`` says), and the paper says it is
    above ``threshold``. ``statement`` is the claim's wording, the same in every setting; a claim
    made without a ``setting`` carries it in its statement, after the last ``"; "``."""

    statement: str
    quantity: str
    interval: Interval
    threshold: float
    kind: str  # "difference" or "ratio"
    setting: Setting = ()

    @property
    def verdict(self) -> str:
        return verdict(self.interval, self.threshold)

    @property
    def wording(self) -> str:
        """The claim's words without its setting."""
        return self.statement if self.setting else self.statement.rsplit("; ", 1)[0]

    @property
    def where(self) -> Setting:
        """The setting, as (name, value) pairs."""
        if self.setting or "; " not in self.statement:
            return self.setting
        return (("setting", self.statement.rsplit("; ", 1)[1]),)


def setting_words(setting: Setting) -> str:
    """``GoToDoorNew, n = 10``."""
    return ", ".join(value if name in VALUE_ONLY else f"{name} = {value}" for name, value in setting)


def verdict(interval: Interval, threshold: float) -> str:
    """reproduces / contradicted / not resolved with k seeds, for the paper's ``quantity > threshold``."""
    if interval.low > threshold:
        return REPRODUCES
    if interval.high <= threshold:
        return CONTRADICTED
    return f"not resolved with {interval.seeds} seed{'s' if interval.seeds != 1 else ''}"


def _mean_and_variance_of_mean(values: Sequence[float]) -> tuple[float, float]:
    """The seed mean and its squared standard error s² / k (nan for a single seed)."""
    k = len(values)
    mean = sum(values) / k
    if k < 2:
        return mean, math.nan
    if min(values) == max(values):  # exactly, not up to the rounding of the mean
        return values[0], 0.0
    return mean, sum((v - mean) ** 2 for v in values) / (k - 1) / k


def _t_interval(estimate: float, terms: Sequence[tuple[float, int]], seeds: int) -> tuple[float, float]:
    """``estimate`` ± t · sqrt(Σ v_i), Welch–Satterthwaite degrees of freedom from the terms (v_i, k_i),
    v_i = c_i² s_i² / k_i the variance of one term, k_i its seeds."""
    if any(math.isnan(v) for v, _ in terms):
        return -math.inf, math.inf
    variance = sum(v for v, _ in terms)
    if variance == 0.0:  # every seed of every term the same: the interval is the point
        return estimate, estimate
    dof = variance ** 2 / sum(v ** 2 / (k - 1) for v, k in terms)
    half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, dof)) * math.sqrt(variance)
    return estimate - half, estimate + half


def contrast_interval(terms: Sequence[tuple[float, Sequence[float]]]) -> Interval:
    """Σ c_i · mean(values_i) over independent groups ``(c_i, values_i)``, with its Welch interval."""
    estimate, variances = 0.0, []
    for coefficient, values in terms:
        mean, variance = _mean_and_variance_of_mean(values)
        estimate += coefficient * mean
        variances.append((coefficient ** 2 * variance, len(values)))
    seeds = min(len(values) for _, values in terms)
    return Interval(estimate, *_t_interval(estimate, variances, seeds), seeds)


def difference_interval(a: Sequence[float], b: Sequence[float]) -> Interval:
    """mean(a) − mean(b) with Welch's 95% interval."""
    return contrast_interval([(1.0, a), (-1.0, b)])


def ratio_interval(a: Sequence[float], b: Sequence[float]) -> Interval:
    """mean(a) / mean(b), its 95% interval on the log scale (delta method), exponentiated."""
    (mean_a, var_a), (mean_b, var_b) = _mean_and_variance_of_mean(a), _mean_and_variance_of_mean(b)
    seeds = min(len(a), len(b))
    if mean_a <= 0 or mean_b <= 0:  # no log scale: no interval
        return Interval(mean_a / mean_b if mean_b else math.inf, -math.inf, math.inf, seeds)
    log_ratio = math.log(mean_a / mean_b)
    low, high = _t_interval(log_ratio, [(var_a / mean_a ** 2, len(a)), (var_b / mean_b ** 2, len(b))], seeds)
    return Interval(mean_a / mean_b, math.exp(low), math.exp(high), seeds)


# --- The claims, one function each -----------------------------------------------------------

@dataclass(frozen=True)
class Pairing:
    """Which LAM + decoder a claim of Table 1 sets against which VPT IDM (their results.csv
    ``variant``s), the claim in words, and the vanilla LAM's K (None with the prior)."""

    decoder: str
    idm: str
    statement: str
    quantity: str
    num_codes: int | None = None


# The three pairings of Table 1 (their Pairing.statement).
FAIR_WITH_PRIOR = "Insight #1, a LAM + decoder beats an IDM trained on the same labels (the same network, with the prior)"
FAIR_WITHOUT_PRIOR = ("Insight #1 without the prior on either side (the same network), a vanilla LAM + decoder "
                      "beats the plain VPT IDM")
PAPERS_PAIRING = ("Insight #1 as the paper likely paired them, a LAM + decoder with the prior beats a VPT IDM "
                  "without it")


def table1_pairings(lam_num_codes: Sequence[int]) -> list[Pairing]:
    """Table 1's claims: the fair pairings, the same network on both sides (with the egocentric
    prior; without it, one per vanilla LAM's K), then the paper's likely one, a LAM with the prior
    against an IDM without it. The paper's direction: the decoder above the IDM."""
    return [
        Pairing(DEFAULT_VARIANT, DEFAULT_VARIANT, FAIR_WITH_PRIOR, "decoder − VPT IDM accuracy"),
        *(Pairing(no_prior_lam(k), NO_PRIOR_IDM, FAIR_WITHOUT_PRIOR, "vanilla-LAM decoder − plain VPT IDM accuracy", k)
          for k in lam_num_codes),
        Pairing(DEFAULT_VARIANT, NO_PRIOR_IDM, PAPERS_PAIRING, "decoder (prior) − plain VPT IDM accuracy"),
    ]


def decoder_beats_idm(values: dict[tuple[str, str, str, int], list[float]], env: str, n: int,
                      pairing: Pairing) -> Claim | None:
    """Insight #1 (Table 1): at n labelled trajectories the pairing's LAM + decoder decodes more
    held-out actions than its VPT IDM trained on the same labels. ``values``: (variant, method,
    env, n) -> accuracies."""
    decoder, idm = values.get((pairing.decoder, "lam_decoder", env, n)), values.get((pairing.idm, "vpt_idm", env, n))
    if not decoder or not idm:
        return None
    codes = () if pairing.num_codes is None else (("K", str(pairing.num_codes)),)
    return Claim(pairing.statement, pairing.quantity, difference_interval(decoder, idm), 0.0, "difference",
                 codes + (("env", env), ("n", str(n))))


def _tables34(values: dict[tuple, list[float]], method: str, n_labelled: int, n: int, metric: str,
              env: str) -> list[float] | None:
    table = 3 if method == "vpt_bc" else 4
    return values.get((table, method, env, n_labelled, n, metric))


# Whose claim a line of Tables 3-4 is: the default pipeline's, unless a setting is named.
TABLES34 = "Insight #1 downstream on Tables 3-4, with the prior"


def _tables34_setting(n_labelled: int, n: str, env: str, checkpoint: str, extra: Setting) -> Setting:
    return extra + (("L", str(n_labelled)), ("N", n), ("env", env), ("checkpoint", checkpoint))


def la_policy_beats_vpt_bc(values: dict[tuple, list[float]], n_labelled: int, n: int, metric: str,
                           checkpoint: str, env: str = "GoToDoorRandom", setting: str = TABLES34,
                           extra: Setting = ()) -> Claim | None:
    """Tables 3-4 (Insight #1 downstream): at (L, N) the LA policy returns more than VPT-BC.
    ``values``: results.csv aggregated, (table, method, env, L, N, metric) -> values over seeds;
    ``setting`` opens the statement (the pipeline without the prior names itself there), ``extra``
    leads the setting (a vanilla LAM's K)."""
    la, vpt = (_tables34(values, m, n_labelled, n, metric, env) for m in ("la_policy", "vpt_bc"))
    if not la or not vpt:
        return None
    return Claim(f"{setting}, the LA policy beats VPT-BC", "LA policy − VPT-BC return", difference_interval(la, vpt),
                 0.0, "difference", _tables34_setting(n_labelled, str(n), env, checkpoint, extra))


def la_policy_scales_better(values: dict[tuple, list[float]], n_labelled: int, first: int, last: int,
                            metric: str, checkpoint: str, env: str = "GoToDoorRandom",
                            setting: str = TABLES34, extra: Setting = ()) -> Claim | None:
    """Tables 3-4: from N = ``first`` to ``last`` the LA policy gains more return than VPT-BC
    (VPT-BC "scales worse"): (LA_last − LA_first) − (VPT_last − VPT_first) > 0."""
    groups = [_tables34(values, m, n_labelled, n, metric, env)
              for m in ("la_policy", "vpt_bc") for n in (last, first)]
    if first == last or not all(groups):
        return None
    interval = contrast_interval(list(zip((1.0, -1.0, -1.0, 1.0), groups)))
    return Claim(f"{setting}, VPT-BC scales worse than the LA policy", "gain of the LA policy − gain of VPT-BC",
                 interval, 0.0, "difference", _tables34_setting(n_labelled, f"{first}→{last}", env, checkpoint, extra))


def best_baseline(values: dict[tuple, list[float]], env: str, n: int, metric: str) -> str | None:
    """The baseline with the highest seed mean at (env, N) in Table 5's ``values``; None if none ran."""
    means = [(sum(v) / len(v), method) for method in BASELINES if (v := values.get((method, env, n, metric)))]
    return max(means)[1] if means else None


def prompt_dtla_beats_baselines(values: dict[tuple, list[float]], n: int, metric: str, checkpoint: str,
                                baseline_label: dict[str, str]) -> Claim | None:
    """Insight #2 (Table 5): on GoToDoorNew at N, Prompt-DTLA returns over 1.4x the best baseline
    (the one with the highest mean). ``values``: Table 5's, (method, env, N, metric) -> values."""
    ours = values.get(("prompt_dtla", "GoToDoorNew", n, metric))
    baseline = best_baseline(values, "GoToDoorNew", n, metric)
    if not ours or baseline is None:
        return None
    return Claim("Insight #2, Prompt-DTLA beats every baseline on GoToDoorNew by over 40%",
                 "Prompt-DTLA / the best baseline", ratio_interval(ours, values[(baseline, "GoToDoorNew", n, metric)]),
                 PAPER_RATIO, "ratio", (("N", str(n)), ("checkpoint", checkpoint),
                                        ("best baseline", baseline_label[baseline])))


def prompt_dtla_scales(values: dict[tuple, list[float]], first: int, last: int, metric: str,
                       checkpoint: str) -> Claim | None:
    """Insight #2 (Table 5): Prompt-DTLA's return on GoToDoorNew grows from N = ``first`` to ``last``."""
    at_last, at_first = (values.get(("prompt_dtla", "GoToDoorNew", n, metric)) for n in (last, first))
    if first == last or not at_last or not at_first:
        return None
    return Claim("Insight #2, Prompt-DTLA scales with N on GoToDoorNew", "gain in return",
                 difference_interval(at_last, at_first), 0.0, "difference",
                 (("N", f"{first}→{last}"), ("checkpoint", checkpoint)))


# Ours, not the paper's: a policy that ignores its prompt scores the same with any prompt.
PROMPT_IS_USED = ("Ours (not in the paper), Prompt-DTLA uses its prompt: its final return with the right prompt "
                  "beats a same-room wrong-target prompt and no prompt")


def prompt_is_used(values: dict[tuple, list[float]], env: str, n: int, control: str,
                   method: str = "prompt_dtla") -> Claim | None:
    """At (env, N) the final return with the right prompt is above that with the ``control``
    prompt (``"wrong"`` or ``"none"``, :data:`PROMPT_CONTROLS`). ``values``: Table 5's."""
    right = values.get((method, env, n, PROMPT_CONTROLS["right"]))
    other = values.get((method, env, n, PROMPT_CONTROLS[control]))
    if not right or not other:
        return None
    return Claim(PROMPT_IS_USED, "right-prompt − control-prompt return", difference_interval(right, other), 0.0,
                 "difference", (("env", env), ("N", str(n)), ("prompt", control)))


# --- Families: one claim over the settings of its grid ----------------------------------------

@dataclass(frozen=True)
class Family:
    """One claim over every setting it is checked in: a row of the claims-at-a-glance table and
    one detail table. ``key`` is the detail table's anchor, ``title`` the glance row's words,
    ``headline`` the setting of the claim a reader should remember (the first claim if none)."""

    key: str
    title: str
    claims: tuple[Claim, ...]
    headline: Setting = ()

    @property
    def wording(self) -> str:
        return self.claims[0].wording

    @property
    def headline_claim(self) -> Claim:
        wanted = set(self.headline)
        return next((claim for claim in self.claims if wanted <= set(claim.where)), self.claims[0])


def family(key: str, title: str, found: Sequence[Claim | None], headline: Setting = ()) -> Family | None:
    """The family of the claims that could be evaluated (None where a claim's results are missing);
    None if none could."""
    claims = tuple(claim for claim in found if claim is not None)
    return Family(key, title, claims, headline) if claims else None


# A verdict's settings that no box describes are listed up to this many, else counted.
LISTED = 3


# Verdicts in the order a summary names them.
def _verdict_rank(word: str) -> int:
    return 0 if word == REPRODUCES else 1 if word == CONTRADICTED else 2


def _is_number(value: str) -> bool:
    try:
        float(value)
    except ValueError:
        return False
    return True


def _values_words(name: str, chosen: Sequence[str], order: Sequence[str]) -> str:
    """``n = 10-20`` for a run of two or more consecutive numbers of the grid, else ``n = 10, 50``;
    values that are not numbers, which may hold commas themselves ("Prompt-DTLA, N = 1000"), are
    joined by "or"."""
    positions = [order.index(value) for value in chosen]
    if not all(_is_number(value) for value in chosen):
        values = " or ".join(chosen)
    elif len(chosen) >= 2 and positions == list(range(positions[0], positions[0] + len(chosen))):
        values = f"{chosen[0]}-{chosen[-1]}"
    else:
        values = ", ".join(chosen)
    return values if name in VALUE_ONLY else f"{name} = {values}"


def verdict_summary(found: Family) -> str:
    """The family's verdicts counted over its settings, in words: ``reproduces at n = 10-20 (6 of
    10); not resolved with 3 seeds at n = 50-75 (4 of 10)``. A verdict's settings are named by the
    values they take on each axis where those values describe exactly its cells (the other axes,
    where it takes every value, are left out); a group no such box describes is ``elsewhere`` when it
    is the only one, else only counted."""
    claims, total = found.claims, len(found.claims)
    names = [name for name, _ in claims[0].where]
    grid = {name: list(dict.fromkeys(dict(claim.where).get(name, "") for claim in claims)) for name in names}
    groups: dict[str, list[Claim]] = {}
    for claim in claims:
        groups.setdefault(claim.verdict, []).append(claim)
    if len(groups) == 1:
        (word,) = groups
        return f"{word} everywhere ({total} of {total})"
    described: dict[str, str | None] = {}
    for word, members in groups.items():
        chosen = {name: [v for v in grid[name] if any(dict(c.where).get(name, "") == v for c in members)]
                  for name in names}
        box = [c for c in claims if all(dict(c.where).get(name, "") in chosen[name] for name in names)]
        narrowed = [name for name in names if len(chosen[name]) < len(grid[name])]
        if len(box) == len(members) and narrowed:
            described[word] = ", ".join(_values_words(n, chosen[n], grid[n]) for n in narrowed)
        elif len(members) <= LISTED:
            described[word] = " and ".join(setting_words(c.where) for c in members)
        else:
            described[word] = None
    loose = [word for word, where in described.items() if where is None]
    parts = []
    for word in sorted(groups, key=_verdict_rank):
        where = described[word]
        place = f"at {where}" if where else ("elsewhere" if len(loose) == 1 else "")
        parts.append(" ".join(filter(None, (word, place))) + f" ({len(groups[word])} of {total})")
    return "; ".join(parts)
