"""``reports/tables.md``: first the paper's claims at a glance and each claim's detail table, then
each paper table, our mean +- standard error over seeds beside the paper's value
(:mod:`dtla.report.paper`).

What a claim computes (its quantity, paired interval over seeds, verdict after the correction) is
:mod:`dtla.report.claims`, which claims make a family :mod:`dtla.report.families`; here they are
only formatted: one glance row per family, one table row per claim. Each table is one render
function registered in :data:`TABLES` (rows of results.csv and the params in, Markdown out);
Table 1 comes first, with the table of its LAMs (their statistics read from metrics files by the
report stage). Every table of the default pipeline reads only its rows (results.csv's empty
``variant``); those without the egocentric prior are named where shown. The bars (our own
thresholds on seed means) are checked here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Sequence

from dtla.config import Params
from dtla.report import claims
from dtla.report.claims import Claim
from dtla.report.families import claim_families
from dtla.report.paper import PAPER_TABLE1, PAPER_TABLE3, PAPER_TABLE4, PAPER_TABLE5
from dtla.report.results import (
    DEFAULT_VARIANT, ENVS, HEADLINE_N_UNLABELLED, NO_PRIOR_IDM, PROMPT_CONTROLS, TABLE5_METHODS, TEACHER_FORCED, aggregate,
    mean_and_standard_error, mean_or_none, no_prior_lam, table1_values, table5_values,
)

METHOD_LABELS = {"bc": "BC", "vpt_bc": "VPT-BC", "la_policy": "Latent Action Policy", "prompt_dtla": "Prompt-DTLA",
                 "prompt_dtla_paper": "Prompt-DTLA, paper's recipe"}
# The bars this reproduction is held to, at N = HEADLINE_N_UNLABELLED (1000).
BAR_PROMPT_DTLA_NEW = 0.40      # Prompt-DTLA's best return on GoToDoorNew (paper: 0.40)
BAR_RATIO = claims.PAPER_RATIO  # "over 40% improvement over the next best baseline"
BAR_BC_RANDOM = 0.64            # BC's best return on GoToDoorRandom (paper: 0.64)
BAR_OVER_WRONG_PROMPT = 0.10    # right prompt >= wrong prompt + this (final return, GoToDoorNew)
BAR_OVER_NO_PROMPT = 0.05       # right prompt >= no prompt + this


def lacking_words(values: Any) -> str:
    """`` (3 expected seeds missing)`` for a draft's cell whose seeds the params expect are not all there."""
    lacking = getattr(values, "lacking", 0)
    lacking = lacking if isinstance(lacking, int) else len(lacking)
    return f" ({lacking} expected seed{'s' if lacking != 1 else ''} missing)" if lacking else ""


def cell(values: list[float] | None) -> str:
    """``mean ± standard error (seeds)``; a lone seed has no error to show: ``value (1 seed)``; a
    draft's cell says how many expected seeds it lacks."""
    if not values:
        return "—" + lacking_words(values)
    mean, error = mean_and_standard_error(values)
    if len(values) == 1:
        return f"{mean:.3f} (1 seed)" + lacking_words(values)
    return f"{mean:.3f} ± {error:.3f} ({len(values)})" + lacking_words(values)


def paper_cell(value: tuple[float, float] | None) -> str:
    return "—" if value is None else f"{value[0]:.2f} ± {value[1]:.2f}"


CLAIMS_NOTE = (
    "Each claim of the paper (and some of ours) is checked on our seeds in every setting of its grid. Seed s of "
    "every method shares its expert, dataset, labelled subsets and LAM, so a claim is a contrast estimated on its "
    "per-seed values, *paired*: a t-interval with k − 1 degrees of freedom over the seeds both arms have (Welch's, "
    "*unpaired*, only where the arms share no seed); \"over 1.4× the baseline\" is the contrast PD − 1.4 · B > 0 "
    "against *each* baseline at once (an intersection-union test; the row shows the one that binds), its ratio "
    "beside it with Fieller's paired interval. Claims read unbiased numbers only: the best checkpoint re-scored on "
    "fresh test episodes, or the final checkpoint. Each setting is tested three ways (one-sided: above its "
    "threshold, below it, within the family's margin of it by TOST), each list corrected by Bonferroni within its "
    "family of k settings (each test at 2.5% / k), so that the chance of any wrong verdict in a family is at most "
    "5%. The interval shown is at that level (the *CI* column names it: 1 − 5% / k), so a verdict is where its "
    "interval lies: **reproduces** above the threshold, **contradicted** below it, **no difference that matters** "
    "inside the margin set in `claims` in params.yaml, else **not resolved**, with the seeds per arm that would "
    "resolve it at 80% power from the observed spread and effect, by the cheaper route (a direction, or no "
    "difference by TOST). A row marked ‡ is a claim of several contrasts whose shown interval does not alone "
    "show its verdict (another contrast decides it). *arms' means* are over the seeds the contrast uses. "
    "Method and reasons: [docs/statistics.md](../docs/statistics.md) (`src/dtla/report/statistics.py`)."
)


def _number(value: float) -> str:
    return f"{value:+.3f}"


def confidence_words(claim: Claim) -> str:
    """The level of the interval shown: ``99.5%``, and for a claim of several contrasts the upper end's too."""
    def percent(value: float) -> str:
        return f"{100 * value:.3g}%"

    low_level, high_level = claim.test_level, claim.test_level / len(claim.tests)
    if low_level == high_level:
        return percent(1 - 2 * low_level)
    return f"{percent(1 - low_level)} / {percent(1 - high_level)} one-sided"


def interval_words(claim: Claim) -> str:
    """``[low, high]`` at the verdict's level (:attr:`Claim.bounds`), ``[+0.000, +0.000] (every seed
    the same)`` or ``no interval (1 seed)``; an unpaired interval says so; ‡ where a claim of several
    contrasts is not decided by the interval shown (:func:`claims.interval_agrees`)."""
    interval = claim.interval
    low, high = claim.bounds
    if low == -float("inf"):
        return f"no interval ({interval.seeds} seed{'s' if interval.seeds != 1 else ''})"
    spread = f"[{_number(low)}, {_number(high)}]"
    if not interval.paired:
        spread += " unpaired (Welch)"
    if low == high:
        spread += " (every seed the same)"
    return spread + ("" if claims.interval_agrees(claim) else " ‡")


def seeds_words(claim: Claim) -> str:
    """The seeds a row rests on: ``3``; ``3 shared (arms: 10, 3)`` where an arm lacks a seed another
    has (the contrast and the arms' means use the shared ones); ``3 + 3 unpaired``; in a draft, the
    seeds the params expect that the arms lack."""
    interval = claim.interval
    lacking = f"; {claim.lacking} expected seed(s) missing" if claim.lacking else ""
    if not interval.paired:
        return " + ".join(str(k) for k in interval.arm_seeds) + " unpaired" + lacking
    if max(interval.arm_seeds) > interval.seeds:
        return f"{interval.seeds} shared (arms: {', '.join(str(k) for k in interval.arm_seeds)}){lacking}"
    return str(interval.seeds) + lacking


def arm_means_words(claim: Claim) -> str:
    """The shown contrast's arms' means over the seeds it uses: ``0.625 / 0.650``."""
    return " / ".join(f"{mean:.3f}" for mean in claim.interval.arm_means)


def ratio_words(claim: Claim) -> str:
    """``1.72× [1.50×, 2.01×]`` (the binding contrast's ratio, Fieller's interval at the verdict's level),
    and against several baselines the smallest ratio of means: ``; smallest 1.64× (BC)``."""
    if claim.ratio is None:
        return ""
    estimate, low, high = claim.ratio
    spread = f"[{low:.2f}×, {high:.2f}×]" if low != -float("inf") else "unbounded"
    words = f"{estimate:.2f}× {spread}"
    if len(claim.ratios) > 1:
        label, smallest = min(claim.ratios, key=lambda pair: pair[1])
        words += f"; smallest {smallest:.2f}× ({label})"
    return words


def _paper_side(claim: Claim) -> str:
    """``claimed: > 0``; a claim of several contrasts with different thresholds names each."""
    thresholds = dict.fromkeys((claim.against[i] if claim.against else "", test.threshold)
                               for i, test in enumerate(claim.tests))
    if len({t for _, t in thresholds}) == 1:
        return f"claimed: > {claim.threshold:g}"
    return "claimed: " + ", ".join(f"> {t:g} against {against}" for against, t in thresholds)


def _widest(found: claims.Family) -> Claim:
    """The family's claim with the most contrasts: its header names them all."""
    return max(found.claims, key=lambda claim: len(claim.tests))


def glance_note(alpha: float) -> str:
    """The glance table's statement of the error rate it controls (docs/statistics.md says why it holds)."""
    return (f"Verdicts corrected by Bonferroni within each claim (family): each one-sided test at {alpha / 2:.1%} / k "
            f"for a family of k settings, so that the chance of any wrong verdict (reproduces, contradicted or no "
            f"difference) in a family is at most {alpha:.0%}; each interval at that level (1 − {alpha:.0%} / k), paired "
            "over seeds, so a verdict is where its interval lies ([how](../docs/statistics.md)). The number to remember "
            "is the setting with the most seeds (the paper's headline setting among those where it is one).")


def render_glance(families: Sequence[claims.Family]) -> str:
    """The claims at a glance: a row per claim family, its four verdicts counted over its settings
    (after correction within the family), where each holds, the number to remember with its
    interval at the verdict's level, and a link to its detail table."""
    if not families:
        return ""
    lacking = any(claims.NO_VERDICT in found.counts for found in families)
    parts = [
        "## The paper's claims at a glance",
        "",
        glance_note(2 * families[0].claims[0].level),
        "",
        "| claim | reproduces | contradicted | no difference that matters | not resolved | "
        + ("no verdict (seeds missing) | " if lacking else "") + "where | "
        "the number to remember, CI at the verdict's level | details |",
        "|:---|---:|---:|---:|---:|" + ("---:|" if lacking else "") + ":---|:---|:---|",
    ]
    for found in families:
        claim = found.headline_claim
        ratio = f", ratio {ratio_words(claim)}" if claim.ratio else ""
        number = (f"{claim.quantity} at {claims.setting_words(claim.where)} (seeds: {seeds_words(claim)}): "
                  f"**{_number(claim.interval.estimate)}** {confidence_words(claim)} {interval_words(claim)}{ratio} "
                  f"({_paper_side(claim)})")
        counts = found.counts
        cells = [str(counts[word]) for word in claims.VERDICTS] + ([str(counts.get(claims.NO_VERDICT, 0))]
                                                                   if lacking else [])
        parts.append(f"| {found.title} | {' | '.join(cells)} | {claims.verdict_summary(found)} | {number} | "
                     f"[{len(found.claims)} setting{'s' if len(found.claims) != 1 else ''}](#{found.key}) |")
    parts += ["", "![Each claim's number to remember with its interval at the verdict's level](figures/claims.png)"]
    return "\n".join(parts) + "\n"


def render_family(found: claims.Family) -> str:
    """A claim family's detail table: its wording once, in the heading; a row per setting with the
    quantity, its interval at the verdict's level (paired unless marked), the arms' means on the
    same seeds, its seeds, the verdict after correction, and where it is not resolved the seeds per
    arm that would resolve it and by which route. A claim of several contrasts names the one shown
    (the one that decides); a ratio claim shows the ratio beside its contrast."""
    names = [name for name, _ in found.claims[0].where]
    first = _widest(found)
    against = any(len(claim.tests) > 1 for claim in found.claims)
    ratio = any(claim.ratio is not None for claim in found.claims)
    note = f" ({found.note})" if found.note else ""
    parts = [f'<a id="{found.key}"></a>', "", f"### Claim: {found.wording}{note}", "",
             "| " + " | ".join(names) + (" | against (shown)" if against else "")
             + f" | {first.quantity} ({_paper_side(first)}) | CI at the verdict's level | arms' means | seeds"
             + (" | ratio, Fieller" if ratio else "") + " | verdict (Bonferroni) | seeds needed (80% power) |",
             "|" + ":---|" * (len(names) + against) + "---:|:---|:---|:---|" + ("---:|" if ratio else "")
             + ":---|---:|"]
    for claim in found.claims:
        where = dict(claim.where)
        cells = [where.get(name, "") for name in names] + ([claim.against_shown] if against else [])
        cells += [_number(claim.interval.estimate), f"{confidence_words(claim)} {interval_words(claim)}",
                  arm_means_words(claim), seeds_words(claim)]
        cells += [ratio_words(claim)] if ratio else []
        cells += [f"**{claim.verdict}**", claim.seeds_needed]
        parts.append("| " + " | ".join(cells) + " |")
    return "\n".join(parts) + "\n"


def render_claims(families: Sequence[claims.Family]) -> str:
    """Every claim family's detail table, under one heading."""
    if not families:
        return ""
    return "\n".join(["## Each claim, setting by setting", "", CLAIMS_NOTE + " The numbers come from the tables "
                      "below.", ""] + [render_family(found) for found in families])


def render_sensitivity(by_scale: dict[float, Sequence[claims.Family]], scales_words: str = "") -> str:
    """The margins' sensitivity: every family's verdicts counted at the margins as set and at each
    scale of :data:`claims.MARGIN_SCALES`, then each setting whose verdict changes."""
    if 1.0 not in by_scale or not by_scale[1.0]:
        return ""
    counts, changes = claims.margin_sensitivity(by_scale)
    scales = sorted(by_scale)
    parts = ["## The margins' sensitivity", "",
             "Every claim family's verdicts again with every margin of `claims` in params.yaml halved and doubled "
             "(the margins' history: [docs/statistics.md](../docs/statistics.md#when-the-margins-were-set)). A "
             "margin decides only *no difference that matters*: a directional verdict does not depend on it.", "",
             "| margins | " + " | ".join(claims.VERDICTS) + " |", "|:---|" + "---:|" * len(claims.VERDICTS)]
    for scale in scales:
        parts.append(f"| × {scale:g}{' (as set)' if scale == 1.0 else ''} | "
                     + " | ".join(str(counts[scale][word]) for word in claims.VERDICTS) + " |")
    parts += [""]
    if not changes:
        return "\n".join(parts + ["No setting's verdict changes."]) + "\n"
    parts += [f"The {len(changes)} setting(s) whose verdict changes:", "",
              "| claim | setting | " + " | ".join(f"× {scale:g}" for scale in scales) + " |",
              "|:---|:---|" + ":---|" * len(scales)]
    for change in changes:
        parts.append(f"| {change.title} | {claims.setting_words(change.setting)} | " + " | ".join(change.verdicts) + " |")
    return "\n".join(parts) + "\n"


def table1_bar(values: dict[tuple[str, str, str, int], list[float]], env: str) -> list[str]:
    """The bar of Table 1 (the default decoder against the paper's at every n) on one env's numbers."""
    ns = sorted({n for (_, _, e, n) in values if e == env})
    decoder = {n: mean_or_none(values[key]) for n in ns if (key := (DEFAULT_VARIANT, "lam_decoder", env, n)) in values}
    paper = {n: PAPER_TABLE1[n]["lam_decoder"][0] for n in decoder if n in PAPER_TABLE1}
    if not paper:
        return []
    meets = [n for n in paper if round(decoder[n], 2) >= paper[n]]
    status = "met" if len(meets) == len(paper) else f"not met at n = {', '.join(str(n) for n in paper if n not in meets)}"
    return [f"Bar (decoder ≥ the paper's value to two decimals at every n): {status}."]


def _lams(params: Params, no_prior_codes: Sequence[int]) -> list[tuple[str, str]]:
    """(variant, words) of the LAM with the prior and of the vanilla LAM at each K of ``no_prior_codes``."""
    return [(DEFAULT_VARIANT, f"LAM with the prior (K = {params.lam.num_codes})")] + [
        (no_prior_lam(k), f"vanilla LAM, no prior (K = {k})") for k in no_prior_codes]


def _no_prior_columns(params: Params) -> list[tuple[str, str, str]]:
    """Table 1's columns without the prior, after today's four: (header, variant, method)."""
    return [("plain VPT IDM, no prior (ours)", NO_PRIOR_IDM, "vpt_idm")] + [
        (f"vanilla LAM (K = {k}) + decoder, no prior (ours)", no_prior_lam(k), "lam_decoder")
        for k in params.no_prior.lam_num_codes]


def render_table1(rows: list[dict[str, Any]], params: Params) -> str:
    values = table1_values(rows)
    if not values:
        return ""
    extra = _no_prior_columns(params)
    parts = [
        "## Table 1: action decoding accuracy, VPT IDM vs LAM + action decoder",
        "",
        "Accuracy on every transition of held-out trajectories (held-out tasks, never trained on), "
        "mean ± standard error over seeds (number of seeds in brackets). "
        "The paper reports one set of numbers (its GoToDoorRandom data); we show them beside both envs. "
        "With the egocentric prior (the default run): our VPT IDM is the LAM's own IDM network (the same encoder "
        "and input) trained on the labels, so that the baseline is not handicapped (docs/deviations.md). "
        "Without it (`no_prior` in params.yaml): the vanilla LAM's IDM sees the whole difference map through a "
        "flatten head (LAPO's network), at K = " + " and ".join(str(k) for k in params.no_prior.lam_num_codes)
        + " codes, and the plain VPT IDM is that same network trained on the labels. Each pairing of one network "
        "with itself is fair; the paper's gap is likely the LAM with the prior against an IDM without it.",
    ]
    for env in ENVS:
        ns = sorted({n for (_, _, e, n) in values if e == env})
        if not ns:
            continue
        parts += ["", f"### {env}", "",
                  "| labelled trajectories | VPT IDM, prior (ours) | VPT IDM (paper) | LAM + decoder, prior (ours) "
                  "| action decoder (paper) | " + " | ".join(header for header, _, _ in extra) + " |",
                  "|---:|---:|---:|---:|---:|" + "---:|" * len(extra)]
        for n in ns:
            paper = PAPER_TABLE1.get(n, {})
            ours = [cell(values.get((variant, method, env, n))) for _, variant, method in extra]
            parts.append(
                f"| {n} | {cell(values.get((DEFAULT_VARIANT, 'vpt_idm', env, n)))} | {paper_cell(paper.get('vpt_idm'))} "
                f"| {cell(values.get((DEFAULT_VARIANT, 'lam_decoder', env, n)))} | {paper_cell(paper.get('lam_decoder'))} | "
                + " | ".join(ours) + " |"
            )
        parts += [""] + table1_bar(values, env)
    return "\n".join(parts) + "\n"


# The LAMs' statistics shown beside Table 1 (the report stage reads them from metrics files).
LAM_STATISTICS = (("codes_in_use", "codes in use"), ("reconstruction_loss", "reconstruction loss"))


def render_lam_codes(lams: dict[str, dict[str, list[float]]], params: Params) -> str:
    """The LAMs behind Table 1's decoders, one row per variant: ``lams`` is variant -> statistic
    (``codes_in_use``, ``reconstruction_loss``, ``purity/<env>``) -> values over seeds."""
    if not any(lams.values()):
        return ""
    n = min(params.labelled.n_trajectories)
    parts = [
        "## The latent action models behind Table 1",
        "",
        "Per LAM, mean ± standard error over seeds: the codes in use in its last training window, its final "
        "reconstruction loss, and the *purity* of its codes on each env's held-out transitions: the share of "
        "transitions that carry their code's majority action, pooled over codes (from the code x action counts "
        f"of its decoder at n = {n}; the LAM is the same at every n). A decoder of the codes alone can be no more "
        "accurate than their purity.",
        "",
        "| LAM | " + " | ".join(label for _, label in LAM_STATISTICS) + " | "
        + " | ".join(f"purity {env}" for env in ENVS) + " |",
        "|:---|" + "---:|" * (len(LAM_STATISTICS) + len(ENVS)),
    ]
    for variant, label in _lams(params, params.no_prior.lam_num_codes):
        stats = lams.get(variant, {})
        cells = [cell(stats.get(key)) for key, _ in LAM_STATISTICS] + [cell(stats.get(f"purity/{env}")) for env in ENVS]
        parts.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(parts) + "\n"


def _at_least(value: float, bar: float) -> bool:
    """``value >= bar``, forgiving float noise in a mean (0.1 + 0.3 >= 0.4)."""
    return value >= bar - 1e-9


def _ratio(value: float, baseline: float) -> str:
    return f"{value / baseline:.2f}×" if baseline > 0 else "∞×"


def bar_line(label: str, met: bool | None, numbers: str = "") -> str:
    """``Bar (label): met (numbers).``; ``not evaluated`` where a number is missing."""
    status = "not evaluated (results missing)" if met is None else ("met" if met else "not met")
    return f"Bar ({label}): {status}" + (f" ({numbers})" if numbers and met is not None else "") + "."


# Tables 3-5's columns of ours per env: the paper's protocol, the same checkpoint re-scored on fresh
# test episodes, the final checkpoint.
RETURN_COLUMNS = ("best_return", "best_test_return", "final_return")


def _returns_note(params: Params) -> str:
    pol = params.policies
    return (f"Return on held-out tasks, mean ± standard error over seeds (number of seeds in brackets): "
            f"*best, paper's protocol* is the best of {pol.eval_checkpoints} evaluation checkpoints of "
            f"{pol.eval_episodes} episodes each, chosen and scored on the same episodes (the only number the paper "
            f"reports; biased upwards by the choice); *best, re-scored* is that checkpoint scored again on fresh "
            f"test episodes (unbiased; — where the run did not re-score it); *final* is the final checkpoint on "
            f"{pol.final_eval_episodes} episodes per env. The claims read only the re-scored best and the final.")


# --- Table 2: hyperparameters ----------------------------------------------------------------

def _fmt(value: Any) -> str:
    if value is None:
        return "not given"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value)


def _augmentations(augmentation: Any) -> str:
    names = [name.replace("_", " ") for name in ("colour_permutation", "rotation") if getattr(augmentation, name)]
    return ", ".join(names) or "none"


def table2_rows(params: Params) -> list[tuple[str, str, Any, Any, str, str]]:
    """(component, hyperparameter, paper, ours, where ours is set, why ours differs) of Table 2 and A.2.

    The reason is shown only where the two values differ; a value fixed in code is the paper's.
    """
    lam, dec, lab, tr, mlp, pol = (params.lam, params.decoder, params.labelled, params.prompt_dtla,
                                   params.policy_mlp, params.policies)
    steps = sorted({tr.steps_for(n) for n in tr.n_unlabelled})
    tr_steps = steps[0] if len(steps) == 1 else (
        f"{steps[0]} to {steps[-1]}: clip({tr.steps_per_trajectory:g} N, {tr.min_train_steps}, {tr.train_steps})")
    code = "code (`models/encoder.py`)"
    augmentation = "GoToDoor's symmetries, a deviation (docs/deviations.md)"
    return [
        ("Image encoder / decoder", "channels", [16, 32, 32, 64], lam.encoder.channels, "`lam.encoder.channels`", ""),
        ("Image encoder / decoder", "use batch norm", True, True, code, ""),
        ("Image encoder / decoder", "kernel sizes", [3, 3, 2, 2], lam.encoder.kernel_sizes, "`lam.encoder.kernel_sizes`", ""),
        ("Image encoder / decoder", "stride", 1, 1, code, ""),
        ("Image encoder / decoder", "padding", "VALID", "VALID", code, ""),
        ("Latent action model", "embedding dim", 256, lam.embedding_dim, "`lam.embedding_dim`", ""),
        ("Latent action model", "β", 0.05, lam.beta, "`lam.beta`", ""),
        ("Latent action model", "commitment loss weight", 1.0, lam.commitment_weight, "`lam.commitment_weight`", ""),
        ("Latent action model", "ema decay", 0.999, lam.ema_decay, "`lam.ema_decay`", ""),
        ("Latent action model", "num latent codes", 60, lam.num_codes, "`lam.num_codes`", ""),
        ("Latent action model", "code dim", 64, lam.code_dim, "`lam.code_dim`", ""),
        ("Latent action model", "context len", 1, 1, "code (the IDM sees o_t and o_t+1)", ""),
        ("Latent action model", "mlp sizes", [128, 128], lam.hidden_sizes, "`lam.hidden_sizes`", ""),
        ("Latent action model", "num gradient updates", 50_000, lam.train_steps, "`lam.train_steps`",
         "CPU budget; the codes are pure after ~300 updates (docs/deviations.md)"),
        ("Latent action model", "lr", 3e-4, lam.learning_rate, "`lam.learning_rate`", ""),
        ("Latent action model", "lr schedule", "linear-constant", "linear-constant", "code (`training/lam.py`)", ""),
        ("Latent action model", "lr warmup steps", 10_000, lam.warmup_steps, "`lam.warmup_steps`",
         "scaled down with the number of updates"),
        ("Action decoder", "mlp sizes", [128, 128], dec.hidden_sizes, "`decoder.hidden_sizes`", ""),
        ("Action decoder", "lr", 3e-4, dec.learning_rate, "`decoder.learning_rate`", ""),
        ("Action decoder", "num gradient updates", 10_000, lab.max_steps, "`labelled.max_steps`",
         f"at most that many: early stopping on validation accuracy (patience {lab.patience} × "
         f"{lab.eval_every} updates) ends it sooner on ~10-75 labelled trajectories"),
        ("Transformer", "number of stitched trajectories K", 2, tr.stitched_trajectories,
         "`prompt_dtla.stitched_trajectories`", ""),
        ("Transformer", "batch size", 128, tr.batch_size, "`prompt_dtla.batch_size`", ""),
        ("Transformer", "num eval rollouts", 50, pol.eval_episodes, "`policies.eval_episodes`", ""),
        ("Transformer", "learning rate", 3e-4, tr.learning_rate, "`prompt_dtla.learning_rate`",
         "learns faster within our update budget (docs/deviations.md); `prompt_dtla_paper` keeps "
         f"{tr.paper_recipe_learning_rate:g}"),
        ("Transformer", "layer sizes", [128, 128], tr.feedforward_dim, "`prompt_dtla.feedforward_dim`",
         "read as the feedforward width (the paper does not say which layers)"),
        ("Transformer", "embedding dimension", 128, tr.embedding_dim, "`prompt_dtla.embedding_dim`", ""),
        ("Transformer", "num layers", 1, tr.n_layers, "`prompt_dtla.n_layers`", ""),
        ("Transformer", "num attention heads", 3, tr.n_heads, "`prompt_dtla.n_heads`",
         f"3 does not divide the embedding dimension {tr.embedding_dim}" if tr.embedding_dim % 3 else ""),
        ("Transformer", "activation", "gelu", "gelu", "code (`models/transformer.py`)", ""),
        ("Transformer", "dropout", 0.1, tr.dropout, "`prompt_dtla.dropout`", ""),
        ("Transformer", "num gradient updates", 50_000, tr_steps, "`prompt_dtla.*train_steps`",
         "CPU budget; small subsets are memorised within ~1.5k updates"),
        ("Transformer", "augmentation", "none", _augmentations(tr.augmentation), "`prompt_dtla.augmentation`",
         augmentation + "; `prompt_dtla_paper` is the paper's recipe without them"),
        ("Transformer", "stitched trajectories from", "one task", "tasks with the same target door, recoloured into one room"
         if tr.stitch_across_tasks else "one task", "`prompt_dtla.stitch_across_tasks`",
         "GoToDoor's colour symmetry makes them trajectories of one task, a deviation (docs/deviations.md); "
         "`prompt_dtla_paper` stitches within tasks"),
        ("Policy MLP (A.2)", "num gradient updates", 25_000,
         f"{mlp.min_train_steps} to {mlp.train_steps}: clip({mlp.steps_per_trajectory:g} N, {mlp.min_train_steps}, "
         f"{mlp.train_steps})", "`policy_mlp.*train_steps`", "CPU budget; small subsets are memorised early"),
        ("Policy MLP (A.2)", "mlp sizes", None, mlp.hidden_sizes, "`policy_mlp.hidden_sizes`", ""),
        ("Policy MLP (A.2)", "dropout", None, mlp.dropout, "`policy_mlp.dropout`", ""),
        ("Policy MLP (A.2)", "weight decay", None, mlp.weight_decay, "`policy_mlp.weight_decay`", ""),
        ("Policy MLP (A.2)", "lr", None, mlp.learning_rate, "`policy_mlp.learning_rate`", ""),
        ("Policy MLP (A.2)", "batch size", None, mlp.batch_size, "`policy_mlp.batch_size`", ""),
        ("Policy MLP (A.2)", "augmentation", "none", _augmentations(mlp.augmentation), "`policy_mlp.augmentation`",
         augmentation),
        ("Evaluation (A.2)", "evaluation checkpoints", 20, pol.eval_checkpoints, "`policies.eval_checkpoints`", ""),
        ("Evaluation (A.2)", "rollouts per checkpoint", 50, pol.eval_episodes, "`policies.eval_episodes`", ""),
        ("Evaluation (A.2)", "final-checkpoint rollouts per env", None, pol.final_eval_episodes,
         "`policies.final_eval_episodes`", "the paper reports only the best checkpoint, a number biased upwards"),
    ]


def render_table2(rows: list[dict[str, Any]], params: Params) -> str:
    parts = [
        "## Table 2: hyperparameters, the paper's and ours",
        "",
        "Ours are read from this run's `params.yaml` (or fixed in code where said). "
        "A reason is given where they differ; where the paper gives no value we had to choose one.",
        "",
        "| component | hyperparameter | paper | ours | set by | why ours differs |",
        "|:---|:---|---:|---:|:---|:---|",
    ]
    for component, name, paper, ours, where, reason in table2_rows(params):
        differs = _fmt(paper) != _fmt(ours)
        why = (reason or ("not given in the paper" if paper is None else "this run's params.yaml")) if differs else ""
        parts.append(f"| {component} | {name} | {_fmt(paper)} | {_fmt(ours)} | {where} | {why} |")
    return "\n".join(parts) + "\n"


# --- Tables 3 and 4: VPT-BC and the LA policy over L and N ----------------------------------

def _ablation_rows(values: dict[tuple, list[float]], params: Params, table: int, method: str,
                   paper: dict[tuple[int, int], tuple[float, float]]) -> list[str]:
    """The shared layout of Tables 3 and 4: one row per (L, N), ours on both envs beside the paper's."""
    parts = ["| labelled trajectories (L) | unlabelled trajectories (N) | GoToDoorRandom best, paper's protocol (ours) "
             "| best, re-scored (ours) | final (ours) | best (paper) | GoToDoorNew best, paper's protocol (ours) "
             "| best, re-scored (ours) | final (ours) |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for n_labelled in params.policies.n_labelled:
        for n in sorted(params.policies.n_unlabelled):
            ours = [cell(values.get((table, method, env, n_labelled, n, metric)))
                    for env in ENVS for metric in RETURN_COLUMNS]
            parts.append(f"| {n_labelled} | {n} | {' | '.join(ours[:3])} | {paper_cell(paper.get((n_labelled, n)))} "
                         f"| {' | '.join(ours[3:])} |")
    return parts


def _ablation_table(rows: list[dict[str, Any]], params: Params, table: int, method: str,
                    paper: dict[tuple[int, int], tuple[float, float]]) -> list[str]:
    """A table of Tables 3-4: the default pipeline's rows, then those without the prior (VPT-BC on
    the plain VPT IDM's labels; the LA policy on each vanilla LAM of ``no_prior.policy_num_codes``)."""
    parts = ["", _returns_note(params) + " The paper reports GoToDoorRandom only.", ""]
    parts += _ablation_rows(aggregate(rows), params, table, method, paper)
    for variant, heading in _no_prior_policies(params, method):
        parts += ["", f"### Without the egocentric prior: {heading}", ""]
        parts += _ablation_rows(aggregate(rows, variant), params, table, method, paper)
    return parts


def _no_prior_policies(params: Params, method: str) -> list[tuple[str, str]]:
    """(variant, words) of each run of ``method`` (VPT-BC or the LA policy) without the prior."""
    if method == "vpt_bc":
        return [(NO_PRIOR_IDM, "VPT-BC on the plain VPT IDM's labels")]
    return [(no_prior_lam(k), f"the LA policy on the vanilla LAM (K = {k}), decoded by its own decoder")
            for k in params.no_prior.policy_num_codes]


def _has_table(rows: list[dict[str, Any]], table: int) -> bool:
    return any(row["table"] == table for row in rows)


def render_table3(rows: list[dict[str, Any]], params: Params) -> str:
    if not _has_table(rows, 3):
        return ""
    parts = ["## Table 3: VPT-BC (an MLP cloned on actions labelled by the VPT IDM)"]
    return "\n".join(parts + _ablation_table(rows, params, 3, "vpt_bc", PAPER_TABLE3)) + "\n"


def render_table4(rows: list[dict[str, Any]], params: Params) -> str:
    if not _has_table(rows, 4):
        return ""
    parts = ["## Table 4: Latent Action Policy (an MLP cloned on LAM codes, decoded by the action decoder)"]
    parts += _ablation_table(rows, params, 4, "la_policy", PAPER_TABLE4)
    return "\n".join(parts) + "\n"


# --- Table 5: Prompt-DTLA and the baselines --------------------------------------------------

def _table5_grid(params: Params, method: str, values: dict[tuple, list[float]] | None = None) -> list[int]:
    """The N at which ``method`` runs (``outputs.policy_grid``), and any other N it has results for
    (such as Prompt-DTLA on all 10,000 trajectories where a grid adds it)."""
    grid = {"prompt_dtla": params.prompt_dtla.n_unlabelled,
            "prompt_dtla_paper": params.prompt_dtla.paper_recipe_n_unlabelled}.get(method, params.policies.n_unlabelled)
    return sorted(set(grid) | {key[2] for key in (values or {}) if key[0] == method})


# The bars read the unbiased best checkpoint (chosen on the validation curve, re-scored on fresh
# test episodes), as the claims do; the paper's own number is best-of-checkpoints on the same episodes.
BAR_METRIC = "best_test_return"


def table5_bars(values: dict[tuple, list[float]]) -> list[str]:
    """Prompt-DTLA's and BC's bars at N = 1000 on the re-scored best checkpoint (:data:`BAR_METRIC`):
    Prompt-DTLA against *every* baseline (the smallest ratio decides), not only the best by mean."""
    n = HEADLINE_N_UNLABELLED
    ours = mean_or_none(values.get(("prompt_dtla", "GoToDoorNew", n, BAR_METRIC)))
    baselines = [(method, mean) for method in claims.BASELINES
                 if (mean := mean_or_none(values.get((method, "GoToDoorNew", n, BAR_METRIC)))) is not None]
    met, numbers = None, ""
    if ours is not None and len(baselines) == len(claims.BASELINES):
        met = _at_least(ours, BAR_PROMPT_DTLA_NEW) and all(_at_least(ours, BAR_RATIO * mean) for _, mean in baselines)
        ratios = ", ".join(f"{METHOD_LABELS[method]} {mean:.3f} ({_ratio(ours, mean)})" for method, mean in baselines)
        smallest = max(baselines, key=lambda pair: pair[1])
        numbers = f"{ours:.3f}; {ratios}; smallest ratio {_ratio(ours, smallest[1])} ({METHOD_LABELS[smallest[0]]})"
    lines = [bar_line(f"Prompt-DTLA's best return, re-scored, on GoToDoorNew at N={n} ≥ {BAR_PROMPT_DTLA_NEW:.2f} and "
                      f"≥ {BAR_RATIO}× every baseline's", met, numbers)]
    bc = mean_or_none(values.get(("bc", "GoToDoorRandom", n, BAR_METRIC)))
    lines.append(bar_line(f"BC's best return, re-scored, on GoToDoorRandom at N={n} ≥ {BAR_BC_RANDOM:.2f}",
                          None if bc is None else _at_least(bc, BAR_BC_RANDOM), "" if bc is None else f"{bc:.3f}"))
    return lines


def render_table5(rows: list[dict[str, Any]], params: Params) -> str:
    n_labelled = params.policies.table5_n_labelled
    values = table5_values(rows, n_labelled)
    if not values:
        return ""
    parts = [
        "## Table 5: Prompt-DTLA and the baselines on both envs",
        "",
        _returns_note(params) + f" VPT-BC and the LA policy are Tables 3-4's rows at L = {n_labelled}; Prompt-DTLA "
        "uses the action decoder of the same L. *Prompt-DTLA, paper's recipe* is trained as the paper describes, "
        "without our augmentations and stitching within tasks only (the paper's column shows its Prompt-DTLA).",
        "",
        "| unlabelled trajectories (N) | method | GoToDoorRandom best, paper's protocol (ours) | best, re-scored (ours) "
        "| final (ours) | best (paper) | GoToDoorNew best, paper's protocol (ours) | best, re-scored (ours) "
        "| final (ours) | best (paper) |",
        "|---:|:---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    ns = sorted({n for method in TABLE5_METHODS for n in _table5_grid(params, method, values)})
    for n in ns:
        for method in TABLE5_METHODS:
            if n not in _table5_grid(params, method, values):
                continue
            paper = PAPER_TABLE5.get(n, {}).get(method.removesuffix("_paper"))
            cells = []
            for i, env in enumerate(ENVS):
                cells += [cell(values.get((method, env, n, metric))) for metric in RETURN_COLUMNS]
                cells.append(paper_cell(paper[i] if paper else None))
            parts.append(f"| {n} | {METHOD_LABELS[method]} | " + " | ".join(cells) + " |")
    parts += [""] + table5_bars(values)
    return "\n".join(parts) + "\n"


# --- Prompt controls: is the prompt used? ----------------------------------------------------

def prompt_bar(values: dict[tuple, list[float]]) -> str:
    """Prompt-DTLA's final return on GoToDoorNew at N = 1000 with the right prompt must beat a
    same-room wrong-target prompt by 0.10 and no prompt by 0.05."""
    n = HEADLINE_N_UNLABELLED
    right, wrong, none = (mean_or_none(values.get(("prompt_dtla", "GoToDoorNew", n, metric)))
                          for metric in PROMPT_CONTROLS.values())
    met, numbers = None, ""
    if right is not None and wrong is not None and none is not None:
        met = _at_least(right, wrong + BAR_OVER_WRONG_PROMPT) and _at_least(right, none + BAR_OVER_NO_PROMPT)
        numbers = f"right {right:.3f}, wrong {wrong:.3f} ({right - wrong:+.3f}), none {none:.3f} ({right - none:+.3f})"
    return bar_line(f"the prompt is used: Prompt-DTLA's final return on GoToDoorNew at N={n} with the right prompt "
                    f"≥ wrong prompt + {BAR_OVER_WRONG_PROMPT:.2f} and ≥ no prompt + {BAR_OVER_NO_PROMPT:.2f}",
                    met, numbers)


def render_prompt_controls(rows: list[dict[str, Any]], params: Params) -> str:
    values = table5_values(rows, params.policies.table5_n_labelled)
    controls = list(PROMPT_CONTROLS.values())
    methods = [method for method in ("prompt_dtla", "prompt_dtla_paper")
               if any(key[0] == method and key[3] in ("final_return_wrong_prompt", "final_return_no_prompt")
                      for key in values)]
    if not methods:
        return ""
    parts = [
        "## Prompt controls: does Prompt-DTLA use its prompt?",
        "",
        f"Final-checkpoint return ({params.policies.final_eval_episodes} episodes per env, mean ± standard error over "
        "seeds) with the right prompt (a demonstration of the task), a *wrong* prompt (a demonstration in the same "
        "room with another target door) and *no* prompt. Not in the paper: a policy that ignores its prompt scores "
        "the same on all three.",
        "",
        "| method | unlabelled trajectories (N) | GoToDoorRandom right | wrong | none | GoToDoorNew right | wrong | none |",
        "|:---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for method in methods:
        for n in _table5_grid(params, method, values):
            cells = [cell(values.get((method, env, n, metric))) for env in ENVS for metric in controls]
            parts.append(f"| {METHOD_LABELS[method]} | {n} | " + " | ".join(cells) + " |")
    parts += ["", prompt_bar(values)]
    return "\n".join(parts) + "\n"


# --- Table 5 without the prior: the paper's pipeline end to end beside ours ------------------

# Prompt-DTLA's two recipes: (its cell in the table, its words in a sentence).
RECIPES = {"prompt_dtla": ("ours", "our recipe"), "prompt_dtla_paper": ("the paper's", "the paper's recipe")}


def prompt_dtla_diagnosis(label: str, ours: dict[str, float | None], prior: dict[str, float | None],
                          decoder: float | None) -> str | None:
    """Why a Prompt-DTLA without the prior returns what it does, in one sentence: of the actions its
    transformer gets wrong teacher-forced (1 − action accuracy), the decoder loses 1 − its Table 1
    accuracy even given the LAM's own codes, and the transformer's codes the rest. ``ours`` and
    ``prior``: metric -> mean of this row and of the same recipe with the prior. None where a number
    is missing."""
    code, action = (ours.get(metric) for metric in TEACHER_FORCED)
    right, prior_right = ours.get("final_return"), prior.get("final_return")
    if None in (code, action, right, decoder):
        return None
    versus = "" if prior_right is None else f" against {prior_right:.3f} with the prior ({right - prior_right:+.3f})"
    with_prior = [f" (with the prior: {prior[m]:.3f})" if prior.get(m) is not None else "" for m in TEACHER_FORCED]
    lost, by_decoder, by_latents = 1 - action, 1 - decoder, decoder - action
    if by_latents <= 0:
        cause = ("its predicted codes decode at least as well as the LAM's own: what is lost is the decoder's, "
                 "and the latents are not the cause")
    else:
        cause = (f"of the {lost:.3f} of actions lost, {by_decoder:.3f} the decoder loses even given the LAM's own "
                 f"code and {by_latents:.3f} the transformer's codes add: mostly "
                 + ("the decoder" if by_decoder >= by_latents else "the latents the transformer learns from"))
    return (f"- {label}: final return with the right prompt {right:.3f}{versus}. Teacher-forced, the transformer "
            f"predicts the LAM's code on {code:.3f} of the held-out transitions{with_prior[0]}, and the decoder turns "
            f"its prediction into the true action on {action:.3f}{with_prior[1]}; on the LAM's own codes the decoder "
            f"is {decoder:.3f} accurate (Table 1). So {cause}.")


def render_prompt_dtla_no_prior(rows: list[dict[str, Any]], params: Params) -> str:
    """Table 5's 2 x 2 of Prompt-DTLA at each N of ``no_prior.prompt_dtla_n_unlabelled``: {the LAM with
    the prior, each vanilla LAM} x {our recipe, the paper's}, with the prompt controls, the
    teacher-forced accuracies and the decoder's Table 1 accuracy at L, and why each row without the
    prior returns what it does."""
    lams, ns = _lams(params, params.no_prior.policy_num_codes), params.no_prior.prompt_dtla_n_unlabelled
    if len(lams) < 2 or not ns:
        return ""
    n_labelled = params.policies.table5_n_labelled
    values = {variant: table5_values(rows, n_labelled, variant) for variant, _ in lams}
    if not any(key[0] in RECIPES and key[2] in ns for by_key in values.values() for key in by_key):
        return ""
    table1 = table1_values(rows)
    metrics = ("best_return", *PROMPT_CONTROLS.values(), *TEACHER_FORCED)
    parts = [
        "## Table 5 without the prior: the paper's pipeline end to end beside ours",
        "",
        "Prompt-DTLA on the LAM with the egocentric prior and on the vanilla LAM, each trained by our recipe and by "
        f"the paper's, each decoded by its own LAM's decoder at L = {n_labelled}; the rows with the prior are Table "
        "5's. Returns as in Table 5 (*best*: the paper's protocol; the prompts' columns: the final checkpoint with "
        "the right, a wrong and no prompt, as in the prompt controls). *Teacher-forced*: on the held-out prompt "
        "demonstrations' transitions, given another demonstration of the task as prompt and the true history, the "
        "share where the transformer's prediction, snapped to the nearest code, is the LAM's code (*code*), and "
        "where the decoder turns it into the true action (*action*). *Decoder*: the decoder's Table 1 accuracy on "
        "the LAM's own codes. Mean ± standard error over seeds.",
    ]
    for n in ns:
        for env in ENVS:
            parts += ["", f"### N = {n}, {env}", "",
                      "| LAM | recipe | best, paper's protocol | final, right prompt | wrong | none | teacher-forced code "
                      f"| teacher-forced action | decoder (Table 1, n = {n_labelled}) |",
                      "|:---|:---|---:|---:|---:|---:|---:|---:|---:|"]
            sentences = []
            for variant, lam in lams:
                decoder = table1.get((variant, "lam_decoder", env, n_labelled))
                for method, (recipe, recipe_words) in RECIPES.items():
                    cells = [cell(values[variant].get((method, env, n, metric))) for metric in metrics]
                    parts.append(f"| {lam} | {recipe} | " + " | ".join(cells + [cell(decoder)]) + " |")
                    if variant != DEFAULT_VARIANT:
                        ours, prior = ({m: mean_or_none(values[v].get((method, env, n, m))) for m in metrics}
                                       for v in (variant, DEFAULT_VARIANT))
                        sentences.append(prompt_dtla_diagnosis(f"{lam[0].upper()}{lam[1:]}, {recipe_words}", ours, prior,
                                                               mean_or_none(decoder)))
            sentences = [sentence for sentence in sentences if sentence]
            parts += [""] + sentences if sentences else []
    return "\n".join(parts) + "\n"


# The tables after Table 1 and its LAMs, in the order tables.md shows them.
TABLES: tuple[Callable[[list[dict[str, Any]], Params], str], ...] = (
    render_table2, render_table3, render_table4, render_table5, render_prompt_controls, render_prompt_dtla_no_prior,
)


def render_tables(rows: list[dict[str, Any]], params: Params, missing: Sequence[Path] = (),
                  lams: dict[str, dict[str, list[float]]] | None = None,
                  families: Sequence[claims.Family] | None = None,
                  sensitivity: dict[float, Sequence[claims.Family]] | None = None) -> str:
    """tables.md: the claims at a glance, each claim's detail table, then every table of results,
    and first, in a draft, what its inputs lack (``missing``: ``"path: what"`` each). ``lams``: the LAMs' statistics beside
    Table 1 (:func:`render_lam_codes`), read by the report stage; ``families``: the claim families
    (:func:`dtla.report.families.claim_families` of ``rows`` unless given)."""
    families = claim_families(rows, params) if families is None else families
    sections = [render_glance(families), render_claims(families), render_sensitivity(sensitivity or {}),
                render_table1(rows, params),
                render_lam_codes(lams or {}, params)]
    sections += [render(rows, params) for render in TABLES]
    header = ("# Results\n\nGenerated by the `report` stage from `reports/results.csv` and `params.yaml`; "
              "do not edit by hand.\n\n")
    if missing:
        header += (f"**Draft** (`python -m dtla.stages.report --draft`): the inputs are incomplete, {len(missing)} "
                   "shortfall(s) against params.yaml. A cell short of seeds says how many expected seeds it lacks "
                   "(— where none has a number), a bar that needs one is not evaluated, and a claim whose arms lack "
                   "a seed has no verdict. Lacking:\n\n" + "".join(f"- `{problem}`\n" for problem in missing) + "\n")
    return header + "\n".join(s for s in sections if s)
