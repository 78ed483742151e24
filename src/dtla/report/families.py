"""Which claims make each claim family: one claim of the paper (or of ours) over every setting of
the grid it is checked in, from results.csv's rows and the params.

Each builder returns its families in the order ``reports/tables.md`` shows them; the claims-at-a-glance
table, the detail tables and ``reports/figures/claims.png`` are all rendered from the one list
:func:`claim_families` returns, so they cannot disagree. A new study adds its builder to
:data:`FAMILY_BUILDERS`.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Callable, Sequence

from dtla.config import Params
from dtla.report import claims
from dtla.report.claims import Family
from dtla.report.results import (
    BASELINES, ENVS, NO_PRIOR_IDM, PROMPT_CONTROLS, aggregate_by_seed, no_prior_lam, table1_values, table5_values,
)

# How a checkpoint is named in a claim's setting (results.csv metric -> words). Claims read only
# unbiased numbers: the best checkpoint (chosen on the validation curve) re-scored on fresh test
# episodes, and the final checkpoint; never ``best_return``, chosen and scored on the same episodes
# (the paper's protocol, biased upwards; Tables 3-5 show it beside them). A results file without
# ``best_test_return`` has no best-checkpoint claims (docs/statistics.md).
CHECKPOINT = {"best_test_return": "best checkpoint, re-scored", "final_return": "final checkpoint"}
# Method names of Insight #2's baselines, as its rows name the one that binds.
BASELINE_LABELS = {"bc": "BC", "vpt_bc": "VPT-BC", "la_policy": "Latent Action Policy"}


def table1_families(rows: list[dict[str, Any]], params: Params) -> list[Family]:
    """Insight #1 on Table 1, one family per pairing: fair with the prior, fair without it (every
    vanilla LAM's K), the paper's likely pairing; each over env x n."""
    values = table1_values(rows, by_seed=True)
    rules = params.claims
    pairings = claims.table1_pairings(params.no_prior.lam_num_codes)
    grid = [(env, n) for env in ENVS for n in sorted({n for (_, _, e, n) in values if e == env})]
    # The paper's Table 1 is its GoToDoorRandom data: the headline's env where the seeds tie.
    first_n = (("env", ENVS[0]),)
    first_k = (("K", str(params.no_prior.lam_num_codes[0])),) if params.no_prior.lam_num_codes else ()
    specs = [
        ("insight-1-fair-prior", "Insight #1 (Table 1), the fair pairing with the prior", claims.FAIR_WITH_PRIOR, ()),
        ("insight-1-fair-no-prior", "Insight #1 (Table 1), the fair pairing without the prior",
         claims.FAIR_WITHOUT_PRIOR, first_k),
        ("insight-1-papers-pairing", "Insight #1 (Table 1), the paper's likely pairing", claims.PAPERS_PAIRING, ()),
    ]
    return [found for key, title, statement, lead in specs
            if (found := claims.family(key, title, [claims.decoder_beats_idm(values, env, n, pairing, rules)
                                                     for pairing in pairings if pairing.statement == statement
                                                     for env, n in grid], lead + first_n, rules))]


def tables34_families(rows: list[dict[str, Any]], params: Params) -> list[Family]:
    """Insight #1 downstream on Tables 3-4 (GoToDoorRandom, the paper's env there), with the prior
    and without it (VPT-BC on the plain VPT IDM's labels, the LA policy on each vanilla LAM of
    ``no_prior.policy_num_codes``): the LA policy beats VPT-BC at each (L, N, checkpoint), and
    gains more from the smallest N to the largest."""
    pol, rules = params.policies, params.claims
    ns = sorted(pol.n_unlabelled)
    settings = [("prior", "with the prior", claims.TABLES34, [((), aggregate_by_seed(rows))]),
                ("no-prior", "without the prior",
                 "Insight #1 downstream without the prior (vanilla LAM; plain VPT IDM)",
                 [((("K", str(k)),), {**aggregate_by_seed(rows, NO_PRIOR_IDM), **aggregate_by_seed(rows, no_prior_lam(k))})
                  for k in params.no_prior.policy_num_codes])]
    families = []
    for key, words, statement, by_k in settings:
        lead = by_k[0][0] if by_k else ()
        headline = lead + (("L", str(pol.table5_n_labelled)), ("checkpoint", CHECKPOINT["best_test_return"]))
        beats = [claims.la_policy_beats_vpt_bc(values, n_labelled, n, metric, checkpoint, setting=statement, extra=k,
                                               rules=rules)
                 for k, values in by_k for n_labelled in pol.n_labelled for metric, checkpoint in CHECKPOINT.items()
                 for n in ns]
        scales = [claims.la_policy_scales_better(values, n_labelled, ns[0], ns[-1], metric, checkpoint,
                                                 setting=statement, extra=k, rules=rules)
                  for k, values in by_k for n_labelled in pol.n_labelled for metric, checkpoint in CHECKPOINT.items()]
        families += [found for found in (
            claims.family(f"insight-1-downstream-{key}", f"Insight #1 downstream (Tables 3-4) {words}: the LA policy "
                          "beats VPT-BC", beats, headline + (("N", str(ns[-1])),), rules),
            claims.family(f"insight-1-scaling-{key}", f"Insight #1 downstream (Tables 3-4) {words}: VPT-BC scales "
                          "worse", scales, headline, rules)) if found]
    return families


def table5_families(rows: list[dict[str, Any]], params: Params) -> list[Family]:
    """Insight #2 on Table 5 (GoToDoorNew): Prompt-DTLA over 1.4x every baseline at the largest N
    of the baselines' grid where it and a baseline ran, and its gain from the smallest N to the
    largest; on both checkpoints."""
    values, rules = table5_values(rows, params.policies.table5_n_labelled, by_seed=True), params.claims
    ns = sorted(params.policies.n_unlabelled)
    ratio, gain = [], []
    for metric, checkpoint in CHECKPOINT.items():
        both = [n for n in ns if ("prompt_dtla", "GoToDoorNew", n, metric) in values
                and any((baseline, "GoToDoorNew", n, metric) in values for baseline in BASELINES)]
        if both:
            ratio.append(claims.prompt_dtla_beats_baselines(values, both[-1], metric, checkpoint, BASELINE_LABELS, rules))
        ran = [n for n in ns if ("prompt_dtla", "GoToDoorNew", n, metric) in values]
        if ran:
            gain.append(claims.prompt_dtla_scales(values, ran[0], ran[-1], metric, checkpoint, rules))
    best = (("checkpoint", CHECKPOINT["best_test_return"]),)
    return [found for found in (
        claims.family("insight-2-ratio", "Insight #2 (Table 5): Prompt-DTLA over 1.4× every baseline", ratio, best,
                      rules),
        claims.family("insight-2-scaling", "Insight #2 (Table 5): Prompt-DTLA scales with N", gain, best, rules))
        if found]


def prompt_families(rows: list[dict[str, Any]], params: Params) -> list[Family]:
    """Ours: Prompt-DTLA (our recipe) returns more with the right prompt than with a wrong or no
    prompt, at every N it runs, on both envs (final checkpoint)."""
    values = table5_values(rows, params.policies.table5_n_labelled, by_seed=True)
    ns = sorted({key[2] for key in values if key[0] == "prompt_dtla"})
    found = [claims.prompt_is_used(values, env, n, control, rules=params.claims)
             for env in ENVS for n in ns for control in PROMPT_CONTROLS if control != "right"]
    headline = (("env", "GoToDoorNew"), ("N", str(max(params.policies.n_unlabelled))), ("prompt", "wrong"))
    family = claims.family("prompt-is-used", "Ours: Prompt-DTLA uses its prompt", found, headline, params.claims)
    return [family] if family else []


# The seed our recipe's learning rate and update budget were chosen on (docs/deviations.md,
# Prompt-DTLA): the claims those choices touch are shown again without it.
TUNING_SEED = 0


def without_tuning_seed(rows: list[dict[str, Any]], params: Params) -> list[Family]:
    """Insight #2 and the prompt-is-used claims again on every seed but :data:`TUNING_SEED`, beside
    the full set: a verdict that holds only with the seed its recipe was chosen on says so. Each is a
    family of its own (corrected within itself). Not one of :data:`FAMILY_BUILDERS`: the report stage
    shows them after those (a comparison of two runs' verdicts leaves them out)."""
    seeds = sorted({row["seed"] for row in rows if row["seed"] is not None} - {TUNING_SEED})
    rest = [row for row in rows if row["seed"] != TUNING_SEED]
    if not seeds:
        return []
    words = f"without seed {TUNING_SEED}, the seed our recipe was chosen on"
    return [replace(found, key=f"{found.key}-without-seed-{TUNING_SEED}", title=f"{found.title} ({words})", note=words)
            for build in (table5_families, prompt_families) for found in build(rest, params)]


# The builders, in the order of reports/tables.md; each returns the families its results allow.
FAMILY_BUILDERS: Sequence[Callable[[list[dict[str, Any]], Params], list[Family]]] = (
    table1_families, tables34_families, table5_families, prompt_families,
)


def claim_families(rows: list[dict[str, Any]], params: Params) -> list[Family]:
    """Every claim family the results hold, in the order reports/tables.md shows them."""
    return [found for build in FAMILY_BUILDERS for found in build(rows, params)]
