"""The reading recipe's claims (stage ``prompt_dtla_reading``): does it read its task from its
prompt, does it keep our recipe's result, and does Insight #2 hold for it?

- "The reading recipe reads its task from its prompt", two families:
  - under (e) cue conflict and (f) no cue (:mod:`dtla.training.shift`), on each env, the share of
    episodes that go to the door of the prompt's target colour is above every other destination's
    share of the partition (:data:`dtla.report.shift.WENT`: under (e) the ball's door, the prompt's
    position, another door, none; under (f), where the policy does not see the ball and the
    prompt's colour is the target's, the prompt's position, another door, none), all at once (margin
    ``claims.margin_share``);
  - under (f), on each env, the return above that of the same episodes without their prompt (the
    twin ``no_cue_no_prompt``; margin ``claims.margin_shift_return``).
- "The reading recipe keeps our result": its same-room (right-prompt) GoToDoorNew return minus
  ours (``prompt_dtla``) at the same N, above ``-claims.margin_return``, on the final and the
  re-scored best checkpoint.
- "Over 1.4x every baseline": Insight #2's contrast (:func:`dtla.report.claims.prompt_dtla_beats_baselines`)
  with the reading recipe in Prompt-DTLA's place, at its N, on both checkpoints.

Every contrast is paired over the seeds both arms have (a model's conditions share its seeds; the
reading recipe's seed s shares seed s's expert, dataset and LAM with ours and with the baselines),
Bonferroni-corrected within its family (:func:`dtla.report.claims.family`). One small function per
claim; :func:`reading_families` builds them from the metrics files the report stage read, and
builds none where the reading recipe is no model of the params' grid.
"""

from __future__ import annotations

from typing import Any

from dtla.config import ClaimsConfig
from dtla.report.claims import RULES, Arm, Claim, Family, difference, family, prompt_dtla_beats_baselines
from dtla.report.shift import (
    CONDITION_NAMES, READING_STAGE, WENT, condition_by_seed, final_returns_by_seed, recipe_name,
)

# The destination that the prompt's target colour names, per condition: under (f) the target is
# the door of the prompt's colour (the ball names none).
PROMPT_COLOUR = {"cue_conflict": "prompt_colour", "no_cue": "target"}
READ_CONDITIONS = tuple(PROMPT_COLOUR)
DESTINATION_WORDS = {"target": "the ball's door", "prompt_colour": "the prompt's colour",
                     "prompt_position": "the prompt's position", "other_door": "another door", "no_door": "no door"}
# Table 5's metric of each checkpoint a claim reads (dtla.report.families.CHECKPOINT's).
CHECKPOINTS = {"best_test_return": "best checkpoint, re-scored", "final_return": "final checkpoint"}
BASELINE_LABELS = {"bc": "BC", "vpt_bc": "VPT-BC", "la_policy": "Latent Action Policy"}
ENVS = ("GoToDoorRandom", "GoToDoorNew")

READS_SHARES = ("Ours (the reading recipe): it reads its task from its prompt: under cue conflict (e) and with no "
                "cue in the room (f) it goes to the prompt's target colour more often than to any other destination")
READS_RETURN = ("Ours (the reading recipe): it reads its task from its prompt: with no cue in the room (f) it "
                "returns more with its prompt than on the same episodes without it")
KEEPS_RESULT = ("Ours (the reading recipe): it keeps our recipe's result, its same-room GoToDoorNew return no "
                "lower than ours by more than the return margin")
RATIO = "Insight #2 for the reading recipe: it beats every baseline on GoToDoorNew by over 40%"


def reads_prompt_colour(metrics: dict[str, Any], label: str, env: str, condition: str,
                        rules: ClaimsConfig = RULES) -> Claim | None:
    """Under ``condition`` ((e) or (f)) on ``env``: the prompt-colour share minus each other
    destination's share, each "> 0", paired over the model's seeds; None where the metrics lack a share."""
    colour = PROMPT_COLOUR[condition]
    others = [key for key in WENT[condition] if key != colour]
    arms = {key: condition_by_seed(metrics, env, condition, key) for key in (colour, *others)}
    if not all(arms.values()):
        return None
    tests = tuple(difference(arms[colour], arms[key], 0.0, rules.margin_share, rules) for key in others)
    return Claim(READS_SHARES, "prompt-colour share − the other's share", tests,
                 (("model", label), ("env", env), ("condition", CONDITION_NAMES[condition])),
                 tuple(DESTINATION_WORDS[key] for key in others))


def reads_beyond_no_prompt(metrics: dict[str, Any], label: str, env: str, rules: ClaimsConfig = RULES) -> Claim | None:
    """Under (f) on ``env``: the return minus that of the same episodes without their prompt, "> 0",
    paired over seeds; None where either was not scored."""
    prompted, twin = (condition_by_seed(metrics, env, c) for c in ("no_cue", "no_cue_no_prompt"))
    if not prompted or not twin:
        return None
    return Claim(READS_RETURN, "(f) return − the same episodes without the prompt",
                 (difference(prompted, twin, 0.0, rules.margin_shift_return, rules),),
                 (("model", label), ("env", env)))


def reading_keeps_result(reading: Arm, ours: Arm, n: int, checkpoint: str, rules: ClaimsConfig = RULES) -> Claim | None:
    """The reading recipe's same-room GoToDoorNew return minus ours at N ({seed: return} each),
    "> −claims.margin_return", paired over seeds."""
    if not reading or not ours:
        return None
    return Claim(KEEPS_RESULT, "reading − our recipe, same-room return",
                 (difference(reading, ours, -rules.margin_return, rules.margin_return, rules),),
                 (("env", "GoToDoorNew"), ("N", str(n)), ("checkpoint", checkpoint)))


def reading_beats_baselines(table5: dict[tuple, Arm], reading: Arm, n: int, metric: str, checkpoint: str,
                            rules: ClaimsConfig = RULES) -> Claim | None:
    """Insight #2 for the reading recipe: on GoToDoorNew at N its return (``reading``, {seed: value})
    over 1.4x each baseline of Table 5's ``table5`` ((method, env, N, metric) -> {seed: value}) that
    ran there, as :func:`~dtla.report.claims.prompt_dtla_beats_baselines` tests ours."""
    if not reading:
        return None
    values = {**table5, (READING_STAGE, "GoToDoorNew", n, metric): reading}
    return prompt_dtla_beats_baselines(values, n, metric, checkpoint, BASELINE_LABELS, rules, method=READING_STAGE,
                                       statement=RATIO)


def reading_families(shift: dict[tuple[str, int], dict[str, Any] | None],
                     policies: dict[tuple[str, int], dict[str, Any] | None], table5: dict[tuple, Arm],
                     rules: ClaimsConfig = RULES) -> list[Family]:
    """The reading recipe's claim families at every N its shift scores were read (``shift``: (stage,
    N) -> its prompt_shift metrics; ``policies``: the same keys -> its policy-stage metrics; ours is
    ``("prompt_dtla", N)`` there); ``table5``: Table 5's values by seed (the baselines). None where the
    reading recipe is not in the grid or its files are missing."""
    ns = sorted(n for stage, n in shift if stage == READING_STAGE)
    read = {n: shift[(READING_STAGE, n)] for n in ns if shift[(READING_STAGE, n)]}
    label = {n: f"{recipe_name(READING_STAGE)}, N = {n}" for n in ns}
    shares = [reads_prompt_colour(metrics, label[n], env, condition, rules)
              for n, metrics in read.items() for env in ENVS for condition in READ_CONDITIONS]
    returns = [reads_beyond_no_prompt(metrics, label[n], env, rules) for n, metrics in read.items() for env in ENVS]
    keeps, ratio = [], []
    for n in ns:
        for metric, checkpoint in CHECKPOINTS.items():
            reading = final_returns_by_seed(policies.get((READING_STAGE, n)), "GoToDoorNew", metric)
            ours = final_returns_by_seed(policies.get(("prompt_dtla", n)), "GoToDoorNew", metric)
            keeps.append(reading_keeps_result(reading, ours, n, checkpoint, rules))
            ratio.append(reading_beats_baselines(table5, reading, n, metric, checkpoint, rules))
    first = str(ns[0]) if ns else ""
    new_f = (("model", label.get(ns[0], "") if ns else ""), ("env", "GoToDoorNew"))
    best = (("N", first), ("checkpoint", CHECKPOINTS["best_test_return"]))
    return [found for found in (
        family("reading-reads-prompt", "Ours (the reading recipe): it goes to its prompt's colour first", shares,
               new_f + (("condition", CONDITION_NAMES["no_cue"]),), rules),
        family("reading-beats-no-prompt", "Ours (the reading recipe): with no cue, its prompt adds return", returns,
               new_f, rules),
        family("reading-keeps-result", "Ours (the reading recipe): it keeps our recipe's result", keeps,
               (("N", first), ("checkpoint", CHECKPOINTS["final_return"])), rules),
        family("reading-ratio", "Insight #2 for the reading recipe: over 1.4× every baseline", ratio, best, rules))
        if found]
