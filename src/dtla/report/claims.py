"""The paper's claims checked on our seeds: each compared quantity, its confidence interval over
seeds at the level its family's correction applies, and a verdict corrected within its claim family. ``families.py`` groups them by
claim, ``tables.py`` and ``figures.py`` only format what these return; the statistics are
:mod:`dtla.report.statistics` (docs/statistics.md).

Seeds are the replicates, and the design is paired: seed s of every method shares its expert,
dataset, labelled subsets and LAM. So every claim is a contrast over arms given per seed
(``{seed: value}``): a difference of two methods, a gain with N (one method at two N), a
difference of gains, the right prompt against a control, a shift condition against another on the
same model, and Insight #2's "over 1.4x the baseline" as ``PD − 1.4 · B > 0``. Its per-seed
values are the contrast on each seed both arms have, and its interval a t-interval with ``k − 1``
degrees of freedom (:func:`statistics.contrast_test`; Welch's, unpaired, only for arms that share
no seed). A ratio is shown beside its contrast with Fieller's interval on the same seeds.

Each claim is tested three ways against its threshold and its family's margin (params.yaml,
``claims``): above it, below it, within the margin of it (TOST). A claim that must hold on several
contrasts at once (over 1.4x *each* baseline) combines them by :func:`statistics.all_of`. A family of k
settings corrects each of the three lists of p-values by Bonferroni (:func:`family`), each
one-sided test at ``alpha / (2 k)``, so that any wrong verdict in the family has probability at
most ``alpha``, and shows each setting's interval at that level (:attr:`Claim.bounds`): a verdict
is where that interval lies. The verdicts: **reproduces**, **contradicted**, **no difference that
matters**, else **not resolved**, with the seeds that would resolve it at the params' power by the
cheaper of the directional and TOST routes (:func:`_seeds_needed_words`). A claim outside a
family is a family of one.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Mapping, Sequence

from dtla.config import ClaimsConfig
from dtla.report import statistics
from dtla.report.results import BASELINES, DEFAULT_VARIANT, NO_PRIOR_IDM, PROMPT_CONTROLS, no_prior_lam
# The four verdict words are the claims' vocabulary too (``claims.REPRODUCES``, ...), hence re-exported.
from dtla.report.statistics import (  # noqa: F401
    CONTRADICTED, NO_DIFFERENCE, NOT_RESOLVED, REPRODUCES, VERDICTS, ContrastTest, PValues,
)

# "over 40% improvement over the next best baseline" (paper, Insight #2): the ratio's threshold.
PAPER_RATIO = 1.4
RULES = ClaimsConfig()  # params.yaml's defaults, for a claim built without params

# A per-seed arm: {seed: value}.
Arm = Mapping[int, float]
# A claim's setting: (name, value) pairs, such as (("env", "GoToDoorNew"), ("n", "10")); a table
# of a claim family has a column per name.
Setting = tuple[tuple[str, str], ...]
# Setting names shown by their value alone in words ("GoToDoorNew", not "env = GoToDoorNew").
VALUE_ONLY = ("env", "checkpoint", "prompt")


def interval_of(arms: Sequence[tuple[float, Arm]], threshold: float, margin: float,
                rules: ClaimsConfig = RULES) -> ContrastTest:
    """The contrast ``Σ c_i · arm_i`` tested against ``threshold`` with ``margin``, its interval at
    ``1 − rules.alpha`` (95%)."""
    return statistics.contrast_test(arms, threshold, margin, 1 - rules.alpha)


def difference(a: Arm, b: Arm, threshold: float, margin: float, rules: ClaimsConfig = RULES) -> ContrastTest:
    """a − b, paired on the seeds both have."""
    return interval_of([(1.0, a), (-1.0, b)], threshold, margin, rules)


@dataclass(frozen=True)
class Claim:
    """One claim of the paper on one quantity in one setting: ``quantity`` (words) is tested by
    ``tests`` (one contrast each, all of which must hold; ``against`` names each), and the paper
    says it is above each test's threshold. ``statement`` is the claim's wording, the same in every
    setting; a claim made without a ``setting`` carries it in its statement, after the last
    ``"; "``. ``ratio_arms``: (numerator, denominator) per seed of a ratio shown beside its contrast
    (Fieller's interval, :attr:`ratio`); ``ratios``: (label, ratio of means on the seeds both have)
    of every contrast's ratio, where the claim holds against several. ``family_size`` (the settings
    of its family, k), ``adjusted`` (Bonferroni within the family: ``min(1, k · p)``) and
    ``seeds_needed`` (in words: ``"7 (holds)"``, ``"> 50"``; empty unless not resolved) are set by
    :func:`family`; outside one, the claim is a family of one. Each one-sided test is read at
    ``level`` (``alpha / 2``) on the adjusted p-values, i.e. at ``alpha / (2 k)`` on its own.
    :attr:`lacking`: in a draft report (``--draft``), the seeds the params expect that its arms lack
    (no verdict is given then)."""

    statement: str
    quantity: str
    tests: tuple[ContrastTest, ...]
    setting: Setting = ()
    against: tuple[str, ...] = ()
    ratio_arms: tuple[Arm, Arm] | None = None
    ratios: tuple[tuple[str, float], ...] = ()
    adjusted: PValues | None = None
    level: float = RULES.alpha / 2
    family_size: int = 1
    seeds_needed: str = ""

    @property
    def lacking(self) -> int:
        """In a draft report, the seeds the params expect that the arms of its contrasts lack."""
        return sum(test.lacking for test in self.tests)

    @property
    def raw(self) -> PValues:
        """The setting's one-sided p-values before correction (:func:`statistics.all_of`)."""
        return statistics.all_of(self.tests)

    @property
    def p_values(self) -> PValues:
        return self.adjusted or self.raw

    @property
    def verdict(self) -> str:
        """The verdict from the corrected p-values; none (``NO_VERDICT``) where seeds are lacking."""
        if self.lacking:
            return NO_VERDICT
        return statistics.verdict(self.p_values, self.level)

    @property
    def test_level(self) -> float:
        """Each one-sided test's own level: ``alpha / (2 k)`` in a family of k settings."""
        return self.level / self.family_size

    @property
    def shown(self) -> int:
        """The index of the test shown: the one that decides the verdict. Contradicted: the contrast
        furthest below its threshold (smallest p of "does not hold"); no difference: the one whose
        upper half of TOST decides (smallest p of "below threshold + margin"); otherwise the one that
        binds "holds" (the largest p of "holds")."""
        indices = range(len(self.tests))
        if len(self.tests) > 1 and not self.lacking:
            word = self.verdict
            if word == CONTRADICTED:
                return min(indices, key=lambda i: self.tests[i].p_below)
            if word == NO_DIFFERENCE:
                return min(indices, key=lambda i: self.tests[i].p_under_high)
        return max(indices, key=lambda i: (self.tests[i].p_above, -self.tests[i].estimate + self.tests[i].threshold))

    @property
    def interval(self) -> ContrastTest:
        """The shown test: its estimate, its 95% interval and seeds."""
        return self.tests[self.shown]

    @property
    def bounds(self) -> tuple[float, float]:
        """The shown test's interval at the level the verdict applies: its lower end the one-sided
        bound at ``alpha / (2 k)`` (every contrast of a claim must clear its threshold: an
        intersection-union test, no further correction), its upper end at ``alpha / (2 k c)`` for a
        claim of c contrasts (Bonferroni over them: "below on some contrast"). So a single-contrast
        claim's verdict is exactly where this interval lies (:func:`interval_agrees`)."""
        return self.interval.bounds(self.test_level, self.test_level / len(self.tests))

    @property
    def confidence(self) -> float:
        """The two-sided confidence of :attr:`bounds` for one contrast: ``1 − alpha / k``."""
        return 1 - 2 * self.test_level

    @property
    def ratio(self) -> tuple[float, float, float] | None:
        """(ratio, low, high): Fieller's interval of ``ratio_arms`` at the confidence of :attr:`bounds`'
        lower end, so it excludes the paper's ratio exactly where the contrast's lower end clears 0."""
        if self.ratio_arms is None:
            return None
        return statistics.fieller_interval(*self.ratio_arms, 1 - 2 * self.test_level)

    @property
    def threshold(self) -> float:
        return self.interval.threshold

    @property
    def against_shown(self) -> str:
        return self.against[self.shown] if self.against else ""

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


# The verdict of a draft report's row whose arms lack a seed the params expect.
NO_VERDICT = "no verdict (seeds missing)"


def interval_agrees(claim: Claim) -> bool:
    """Whether the verdict is where :attr:`Claim.bounds` lies: above the threshold (reproduces),
    below it (contradicted), inside the margin around it (no difference that matters), else across
    one of them (not resolved). Always so for a claim of one contrast; for several, the shown
    contrast's interval can sit inside the band while another contrast's leaves it (the report marks
    such rows)."""
    test, (low, high) = claim.interval, claim.bounds
    threshold, margin = test.threshold, test.margin
    if claim.lacking:
        return True
    # (A tie at the threshold on every seed, [t, t], is inside the band: no difference.)
    where = (REPRODUCES if low > threshold else CONTRADICTED if high < threshold
             else NO_DIFFERENCE if threshold - margin < low and high < threshold + margin else NOT_RESOLVED)
    return where == claim.verdict


def setting_words(setting: Setting) -> str:
    """``GoToDoorNew, n = 10``."""
    return ", ".join(value if name in VALUE_ONLY else f"{name} = {value}" for name, value in setting)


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


def decoder_beats_idm(values: dict[tuple[str, str, str, int], Arm], env: str, n: int,
                      pairing: Pairing, rules: ClaimsConfig = RULES) -> Claim | None:
    """Insight #1 (Table 1): at n labelled trajectories the pairing's LAM + decoder decodes more
    held-out actions than its VPT IDM trained on the same labels (the same seed's subset on both
    sides: paired). ``values``: (variant, method, env, n) -> {seed: accuracy}; margin
    ``rules.margin_accuracy``."""
    decoder, idm = values.get((pairing.decoder, "lam_decoder", env, n)), values.get((pairing.idm, "vpt_idm", env, n))
    if not decoder or not idm:
        return None
    codes = () if pairing.num_codes is None else (("K", str(pairing.num_codes)),)
    return Claim(pairing.statement, pairing.quantity, (difference(decoder, idm, 0.0, rules.margin_accuracy, rules),),
                 codes + (("env", env), ("n", str(n))))


def _tables34(values: dict[tuple, Arm], method: str, n_labelled: int, n: int, metric: str, env: str) -> Arm | None:
    table = 3 if method == "vpt_bc" else 4
    return values.get((table, method, env, n_labelled, n, metric))


# Whose claim a line of Tables 3-4 is: the default pipeline's, unless a setting is named.
TABLES34 = "Insight #1 downstream on Tables 3-4, with the prior"


def _tables34_setting(n_labelled: int, n: str, env: str, checkpoint: str, extra: Setting) -> Setting:
    return extra + (("L", str(n_labelled)), ("N", n), ("env", env), ("checkpoint", checkpoint))


def la_policy_beats_vpt_bc(values: dict[tuple, Arm], n_labelled: int, n: int, metric: str,
                           checkpoint: str, env: str = "GoToDoorRandom", setting: str = TABLES34,
                           extra: Setting = (), rules: ClaimsConfig = RULES) -> Claim | None:
    """Tables 3-4 (Insight #1 downstream): at (L, N) the LA policy returns more than VPT-BC, paired
    over seeds. ``values``: results.csv by seed, (table, method, env, L, N, metric) -> {seed: value};
    ``setting`` opens the statement (the pipeline without the prior names itself there), ``extra``
    leads the setting (a vanilla LAM's K)."""
    la, vpt = (_tables34(values, m, n_labelled, n, metric, env) for m in ("la_policy", "vpt_bc"))
    if not la or not vpt:
        return None
    return Claim(f"{setting}, the LA policy beats VPT-BC", "LA policy − VPT-BC return",
                 (difference(la, vpt, 0.0, rules.margin_return, rules),),
                 _tables34_setting(n_labelled, str(n), env, checkpoint, extra))


def la_policy_scales_better(values: dict[tuple, Arm], n_labelled: int, first: int, last: int,
                            metric: str, checkpoint: str, env: str = "GoToDoorRandom",
                            setting: str = TABLES34, extra: Setting = (), rules: ClaimsConfig = RULES) -> Claim | None:
    """Tables 3-4: from N = ``first`` to ``last`` the LA policy gains more return than VPT-BC
    (VPT-BC "scales worse"): (LA_last − LA_first) − (VPT_last − VPT_first) > 0, per seed."""
    groups = [_tables34(values, m, n_labelled, n, metric, env)
              for m in ("la_policy", "vpt_bc") for n in (last, first)]
    if first == last or not all(groups):
        return None
    test = interval_of(list(zip((1.0, -1.0, -1.0, 1.0), groups)), 0.0, rules.margin_return, rules)
    return Claim(f"{setting}, VPT-BC scales worse than the LA policy", "gain of the LA policy − gain of VPT-BC",
                 (test,), _tables34_setting(n_labelled, f"{first}→{last}", env, checkpoint, extra))


RATIO_STATEMENT = "Insight #2, Prompt-DTLA beats every baseline on GoToDoorNew by over 40%"


def prompt_dtla_beats_baselines(values: dict[tuple, Arm], n: int, metric: str, checkpoint: str,
                                baseline_label: dict[str, str], rules: ClaimsConfig = RULES,
                                method: str = "prompt_dtla", statement: str = RATIO_STATEMENT) -> Claim | None:
    """Insight #2 (Table 5): on GoToDoorNew at N, Prompt-DTLA returns over 1.4x *each* baseline that
    ran: per seed ``PD_s − 1.4 · B_s > 0`` against every baseline at once (an intersection-union
    test, :func:`statistics.all_of`; contradicted where it is contradicted against one). Shown: the
    baseline that binds, with the ratio PD / B and its Fieller interval beside the contrast.
    ``values``: Table 5's by seed, (method, env, N, metric) -> {seed: value}; ``method``, ``statement``:
    another Prompt-DTLA recipe's row of ``values`` and its claim's words."""
    ours = values.get((method, "GoToDoorNew", n, metric))
    ran = [method for method in BASELINES if values.get((method, "GoToDoorNew", n, metric))]
    if not ours or not ran:
        return None
    tests = tuple(interval_of([(1.0, ours), (-PAPER_RATIO, values[(method, "GoToDoorNew", n, metric)])], 0.0,
                              rules.margin_ratio_contrast, rules) for method in ran)
    found = Claim(statement, f"Prompt-DTLA − {PAPER_RATIO} × baseline return", tests,
                  (("N", str(n)), ("checkpoint", checkpoint)), tuple(baseline_label[m] for m in ran))
    arms = [values[(method, "GoToDoorNew", n, metric)] for method in ran]
    ratios = tuple((baseline_label[m], statistics.fieller_interval(ours, arm)[0]) for m, arm in zip(ran, arms))
    return replace(found, ratio_arms=(ours, arms[found.shown]), ratios=ratios)


def prompt_dtla_scales(values: dict[tuple, Arm], first: int, last: int, metric: str,
                       checkpoint: str, rules: ClaimsConfig = RULES) -> Claim | None:
    """Insight #2 (Table 5): Prompt-DTLA's return on GoToDoorNew grows from N = ``first`` to ``last``."""
    at_last, at_first = (values.get(("prompt_dtla", "GoToDoorNew", n, metric)) for n in (last, first))
    if first == last or not at_last or not at_first:
        return None
    return Claim("Insight #2, Prompt-DTLA scales with N on GoToDoorNew", "gain in return",
                 (difference(at_last, at_first, 0.0, rules.margin_return, rules),),
                 (("N", f"{first}→{last}"), ("checkpoint", checkpoint)))


# Ours, not the paper's: a policy that ignores its prompt scores the same with any prompt.
PROMPT_IS_USED = ("Ours (not in the paper), Prompt-DTLA uses its prompt: its final return with the right prompt "
                  "beats a same-room wrong-target prompt and no prompt")


def prompt_is_used(values: dict[tuple, Arm], env: str, n: int, control: str,
                   method: str = "prompt_dtla", rules: ClaimsConfig = RULES) -> Claim | None:
    """At (env, N) the final return with the right prompt is above that with the ``control``
    prompt (``"wrong"`` or ``"none"``, :data:`PROMPT_CONTROLS`), paired over seeds (the same model).
    ``values``: Table 5's by seed."""
    right = values.get((method, env, n, PROMPT_CONTROLS["right"]))
    other = values.get((method, env, n, PROMPT_CONTROLS[control]))
    if not right or not other:
        return None
    return Claim(PROMPT_IS_USED, "right-prompt − control-prompt return",
                 (difference(right, other, 0.0, rules.margin_return, rules),),
                 (("env", env), ("N", str(n)), ("prompt", control)))


# --- Families: one claim over the settings of its grid ----------------------------------------

@dataclass(frozen=True)
class Family:
    """One claim over every setting it is checked in: a row of the claims-at-a-glance table and
    one detail table. ``key`` is the detail table's anchor, ``title`` the glance row's words,
    ``headline`` the paper's own headline setting of the claim where it has one (:attr:`headline_claim`)."""

    key: str
    title: str
    claims: tuple[Claim, ...]
    headline: Setting = ()
    note: str = ""  # what sets the family apart from another of the same claim (its detail table's heading)

    @property
    def wording(self) -> str:
        return self.claims[0].wording

    @property
    def counts(self) -> dict[str, int]:
        """How many settings have each of the four verdicts (after correction), in their order; a
        draft's settings without a verdict are counted under :data:`NO_VERDICT` where there are any."""
        counts = {word: sum(claim.verdict == word for claim in self.claims) for word in VERDICTS}
        lacking = sum(claim.verdict == NO_VERDICT for claim in self.claims)
        return {**counts, NO_VERDICT: lacking} if lacking else counts

    @property
    def headline_claim(self) -> Claim:
        """The number to remember, by one rule (docs/statistics.md, "The number to remember"): of the
        settings with the most seeds, the paper's headline setting (``headline``) where it is one of
        them, else the first in the table's order."""
        most = max(claim.interval.seeds for claim in self.claims)
        candidates = [claim for claim in self.claims if claim.interval.seeds == most]
        wanted = set(self.headline)
        return next((claim for claim in candidates if wanted and wanted <= set(claim.where)), candidates[0])


def _seeds_needed_words(claim: Claim, rules: ClaimsConfig) -> str:
    """The seeds per arm that would resolve an open setting at ``rules.power``, by the cheaper of two
    routes at the levels the verdict applies (:attr:`Claim.bounds`): a directional verdict (a
    one-sided t-test of the estimate's side of the threshold: ``alpha / (2 k)`` above, ``/ c`` more
    below for a claim of c contrasts) or, where the estimate is inside the margin, *no difference
    that matters* (TOST, its halves at those two levels). ``"7 (holds)"``, ``"12 (no difference)"``,
    ``"> 50"`` beyond the cap, or why there is no number."""
    shown = claim.interval
    if shown.seeds < 2:
        return f"unknown ({shown.seeds} seed: no spread measured)"
    effect, low_level = shown.estimate - shown.threshold, claim.test_level
    high_level = low_level / len(claim.tests)
    routes = []
    directional = statistics.seeds_needed(effect, shown.sd, low_level if effect > 0 else high_level, rules.power,
                                          rules.max_seeds_needed, shown.paired)
    if directional is not None:
        routes.append((directional, "holds" if effect > 0 else "does not hold"))
    within = statistics.tost_seeds_needed(effect, shown.margin, shown.sd, low_level, high_level, rules.power,
                                          rules.max_seeds_needed, shown.paired)
    if within is not None:
        routes.append((within, "no difference"))
    if not routes:
        return f"> {rules.max_seeds_needed}"
    needed, route = min(routes)
    return f"{needed} ({route})"


def correct(claims: Sequence[Claim], rules: ClaimsConfig = RULES) -> tuple[Claim, ...]:
    """The claims of one family of k settings with their p-values corrected by Bonferroni within it,
    each of the three lists (holds, does not, no difference that matters), read at ``alpha / 2``:
    each one-sided test at ``alpha / (2 k)``. Any wrong verdict anywhere in the family then has
    probability at most ``alpha`` (docs/statistics.md, "Family-wise error control"). An open setting
    gets the seeds that would resolve it (:func:`_seeds_needed_words`)."""
    level, k = rules.alpha / 2, len(claims)
    raw = [claim.raw for claim in claims]
    above, below, within = (statistics.bonferroni([getattr(p, side) for p in raw])
                            for side in ("above", "below", "within"))
    corrected = []
    for claim, p_above, p_below, p_within in zip(claims, above, below, within):
        claim = replace(claim, adjusted=PValues(p_above, p_below, p_within), level=level, family_size=k)
        if claim.verdict == NOT_RESOLVED:
            claim = replace(claim, seeds_needed=_seeds_needed_words(claim, rules))
        corrected.append(claim)
    return tuple(corrected)


def family(key: str, title: str, found: Sequence[Claim | None], headline: Setting = (),
           rules: ClaimsConfig = RULES) -> Family | None:
    """The family of the claims that could be evaluated (None where a claim's results are missing),
    their verdicts corrected within it (:func:`correct`); None if none could."""
    claims = tuple(claim for claim in found if claim is not None)
    return Family(key, title, correct(claims, rules), headline) if claims else None


# The margins' sensitivity: every family's verdicts again at the margins times these (docs/statistics.md).
MARGIN_SCALES = (0.5, 2.0)
MARGIN_KEYS = ("margin_accuracy", "margin_return", "margin_ratio_contrast", "margin_shift_return", "margin_share")


def scaled_margins(rules: ClaimsConfig, scale: float) -> ClaimsConfig:
    """``rules`` with every claim family's margin times ``scale`` (everything else as set)."""
    return rules.model_copy(update={key: getattr(rules, key) * scale for key in MARGIN_KEYS})


@dataclass(frozen=True)
class MarginChange:
    """A setting whose verdict changes with the margins: its family's title, its setting, and its
    verdict at each scale of ``scales`` (1 the margins as set)."""

    title: str
    setting: Setting
    verdicts: tuple[str, ...]


def margin_sensitivity(by_scale: Mapping[float, Sequence[Family]]) -> tuple[dict[float, dict[str, int]], list[MarginChange]]:
    """The verdict counts over all families at each margin scale (``by_scale``: scale -> the
    families computed with :func:`scaled_margins`, the same families in the same order), and each
    setting whose verdict differs from its verdict at scale 1."""
    scales = sorted(by_scale)
    counts = {scale: {word: sum(found.counts.get(word, 0) for found in by_scale[scale])
                      for word in VERDICTS} for scale in scales}
    changes = []
    for families in zip(*(by_scale[scale] for scale in scales)):
        for found in zip(*(family.claims for family in families)):
            verdicts = tuple(claim.verdict for claim in found)
            if len(set(verdicts)) > 1:
                changes.append(MarginChange(families[0].title, found[0].where, verdicts))
    return counts, changes


# A verdict's settings that no box describes are listed up to this many, else counted.
LISTED = 3


# Verdicts in the order a summary names them.
def _verdict_rank(word: str) -> int:
    return VERDICTS.index(word) if word in VERDICTS else len(VERDICTS)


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
    10); not resolved at n = 50-75 (4 of 10)``. A verdict's settings are named by the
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
