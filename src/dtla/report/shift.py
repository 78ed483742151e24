"""The "Distribution shift" section of tables.md: Prompt-DTLA prompted from its own room, other
rooms, turned rooms, rooms whose prompt names another door than the ball, rooms whose ball names no
door (f) and no prompt (stages ``prompt_shift*``), with where the episodes went beside chance (a door
at random, :func:`chance_shares`), and the claims it decides (the reading recipe's:
:mod:`dtla.report.reading`).

- "Prompt-DTLA reads its task under shift": the return under (c) other room, other wall and (d)
  turned prompt is not below (a) same room by more than 0.10 (a model that goes where its prompt
  went drops; one that reads the target's colour does not), and, where the metrics hold the
  ``no_prompt`` condition (the same episodes without a prompt), above the model's own return with
  no prompt: both at once (:func:`dtla.report.statistics.all_of`).
- "Prompt-DTLA reads its task from the prompt": under ``cue_conflict`` (the mission names one door,
  the prompt another) the share of episodes whose first door is the prompt's colour is above the
  share at the named target and above the share at the prompt's position, both at once.
- "The turned recipe keeps today's result": its right-prompt return on GoToDoorNew is within
  0.05 of today's recipe's, not below it by more.

The shift conditions of one model, and the turned recipe beside ours, share their seeds, so every
claim is paired over seeds. Claims are computed here with the rules of :mod:`dtla.report.claims`
(margins: ``claims.margin_shift_return``, ``claims.margin_share``); a condition a metrics file lacks
builds no claim of it. The render function only formats. Reads only metrics files (the report
stage passes them in).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dtla.config import ClaimsConfig
from dtla.report.claims import RULES, Arm, Claim, Family, difference, family
from dtla.report.results import SeedValues

CONDITION_NAMES = {"same_room": "(a) same room", "same_wall": "(b) other room, same wall",
                   "other_wall": "(c) other room, other wall", "turned": "(d) turned prompt",
                   "cue_conflict": "(e) cue conflict", "no_cue": "(f) no cue", "no_prompt": "no prompt",
                   "no_cue_no_prompt": "(f) no cue, without its prompt"}
# The tables' column heads, in CONDITION_NAMES' order.
COLUMN_NAMES = {"same_room": "(a) same room", "same_wall": "(b) same wall", "other_wall": "(c) other wall",
                "turned": "(d) turned", "cue_conflict": "(e) cue conflict", "no_cue": "(f) no cue",
                "no_prompt": "no prompt", "no_cue_no_prompt": "(f) without its prompt"}
SHIFTED = ("other_wall", "turned")  # where colour and position disagree: the shares are reported
# The destination table: each condition's shares (dtla.training.shift.DESTINATIONS), "—" where a key
# names the target's own door by construction ((a): the prompt's colour and position are the
# target's; (c), (d): its colour).
DESTINATION_KEYS = ("target", "prompt_colour", "prompt_position", "other_door", "no_door")
# (f): the target is the door of the prompt's colour (the ball hidden from the policy); its twin's shares
# name the doors of the prompt it was not shown.
WENT = {"same_room": ("target", "other_door", "no_door"),
        "other_wall": ("target", "prompt_position", "other_door", "no_door"),
        "turned": ("target", "prompt_position", "other_door", "no_door"),
        "cue_conflict": DESTINATION_KEYS,
        "no_cue": ("target", "prompt_position", "other_door", "no_door"),
        "no_prompt": ("target", "other_door", "no_door"),
        "no_cue_no_prompt": ("target", "prompt_position", "other_door", "no_door")}
READS_TASK_MARGIN = -0.10
KEEPS_RESULT_MARGIN = -0.05
RECIPE_NAMES = {"prompt_dtla": "Prompt-DTLA", "prompt_dtla_paper": "Prompt-DTLA, paper's recipe",
                "prompt_dtla_turned": "Prompt-DTLA, turned recipe", "prompt_dtla_reading": "Prompt-DTLA, reading recipe"}
READING_STAGE = "prompt_dtla_reading"
BASELINE_NAMES = {"bc": "BC", "vpt_bc": "VPT-BC", "la_policy": "LA policy"}
ENVS = ("GoToDoorRandom", "GoToDoorNew")
READS_TASK = ("Ours (distribution shift): Prompt-DTLA reads its task, not where its prompt went: a prompt from "
              "another room (c) or a turned one (d) costs at most 0.10 of the same-room return (a), and returns "
              "more than no prompt where that was measured")
READS_PROMPT = ("Ours (distribution shift): Prompt-DTLA reads its task from the prompt: when the mission names one "
                "door and the prompt another (cue conflict), it goes first to the prompt's colour more often than "
                "to the named door and than to the prompt's position")
KEEPS_RESULT = ("Ours (distribution shift): the turned recipe keeps our recipe's result, the right prompt on "
                "GoToDoorNew within 0.05")


def recipe_name(stage: str) -> str:
    """A Prompt-DTLA stage in words; the reading recipe's leave-one-out variants
    (``prompt_dtla_reading_<variant>``) by their variant."""
    if stage in RECIPE_NAMES:
        return RECIPE_NAMES[stage]
    if stage.startswith(READING_STAGE + "_"):
        return f"{RECIPE_NAMES[READING_STAGE]}, variant {stage[len(READING_STAGE) + 1:]}"
    raise ValueError(f"unknown Prompt-DTLA stage {stage!r}")


def chance_shares(condition: str) -> dict[str, float]:
    """Where an episode that picks one of the four doors at random goes, in the condition's
    destinations (``WENT``): each door class's doors out of four (another door: those the other
    classes leave), none 0."""
    named = [key for key in WENT[condition] if key not in ("other_door", "no_door")]
    doors = {**{key: 1 for key in named}, "other_door": 4 - len(named), "no_door": 0}
    return {key: doors[key] / 4 for key in WENT[condition]}


def condition_values(metrics: dict[str, Any], env: str, condition: str, key: str = "return") -> list[float]:
    """One model's ``key`` (return or a share) under ``condition`` on ``env``, one value per seed."""
    return [by_env[env][condition][key] for by_env in metrics["seeds"].values()
            if key in by_env.get(env, {}).get(condition, {})]


def _expecting(metrics: dict[str, Any], values: dict[int, float]) -> SeedValues:
    """``values`` with the seeds the report expects of the model (``metrics["expected_seeds"]``, set
    by the report stage) that it lacks: a claim on them gives no verdict (a draft report's)."""
    found = SeedValues(values)
    found.lacking = frozenset(metrics.get("expected_seeds", ())) - set(values)
    return found


def condition_by_seed(metrics: dict[str, Any], env: str, condition: str, key: str = "return") -> SeedValues:
    """One model's ``key`` under ``condition`` on ``env``, {seed: value} (seeds that lack it left out,
    and counted as lacking where the report expects them)."""
    return _expecting(metrics, {int(seed): by_env[env][condition][key] for seed, by_env in metrics["seeds"].items()
                                if key in by_env.get(env, {}).get(condition, {})})


def reads_task_under_shift(metrics: dict[str, Any], label: str, env: str, condition: str,
                           rules: ClaimsConfig = RULES) -> Claim | None:
    """(c) or (d) minus (a), "> -0.10" (the paper's future-work question), and, where the metrics
    hold ``no_prompt``, (c) or (d) minus no prompt, "> 0": both paired over the model's seeds."""
    shifted, same = condition_by_seed(metrics, env, condition), condition_by_seed(metrics, env, "same_room")
    if not shifted or not same:
        return None
    margin = rules.margin_shift_return
    tests, against = [difference(shifted, same, READS_TASK_MARGIN, margin, rules)], ["(a) same room"]
    if none := condition_by_seed(metrics, env, "no_prompt"):
        tests.append(difference(shifted, none, 0.0, margin, rules))
        against.append("no prompt")
    return Claim(READS_TASK, "return under the shift − its reference", tuple(tests),
                 (("model", label), ("env", env), ("condition", CONDITION_NAMES[condition])), tuple(against))


def reads_task_from_prompt(metrics: dict[str, Any], label: str, env: str, rules: ClaimsConfig = RULES) -> Claim | None:
    """Under ``cue_conflict``: the prompt's-colour share minus the named target's, and minus the
    prompt position's, each "> 0", paired over seeds; None where the condition was not scored."""
    colour, target, position = (condition_by_seed(metrics, env, "cue_conflict", key)
                                for key in ("prompt_colour", "target", "prompt_position"))
    if not colour or not target or not position:
        return None
    tests = tuple(difference(colour, other, 0.0, rules.margin_share, rules) for other in (target, position))
    return Claim(READS_PROMPT, "prompt-colour share − the other's share", tests, (("model", label), ("env", env)),
                 ("the named door", "the prompt's position"))


def turned_keeps_result(turned: Arm, today: Arm, n: int, rules: ClaimsConfig = RULES) -> Claim | None:
    """The turned recipe's right-prompt final return on GoToDoorNew minus today's recipe's, "> -0.05",
    paired over seeds ({seed: return} each)."""
    if not turned or not today:
        return None
    return Claim(KEEPS_RESULT, "turned − our recipe, final return",
                 (difference(turned, today, KEEPS_RESULT_MARGIN, rules.margin_shift_return, rules),),
                 (("env", "GoToDoorNew"), ("prompt", "right prompt"), ("N", str(n))))


def final_returns(policy_metrics: dict[str, Any] | None, env: str, metric: str = "final_return") -> list[float]:
    """A policy stage's final-checkpoint ``metric`` on ``env``, one per seed (its results rows)."""
    if not policy_metrics:
        return []
    return [row["value"] for row in policy_metrics["results"] if row["env"] == env and row["metric"] == metric]


def final_returns_by_seed(policy_metrics: dict[str, Any] | None, env: str, metric: str = "final_return") -> Arm:
    """:func:`final_returns` as {seed: value}."""
    if not policy_metrics:
        return {}
    return _expecting(policy_metrics, {row["seed"]: row["value"] for row in policy_metrics["results"]
                                       if row["env"] == env and row["metric"] == metric})


def mean_cell(values: list[float], digits: int = 2) -> str:
    if not values:
        return "—"
    mean = float(np.mean(values))
    if len(values) < 2:
        return f"{mean:.{digits}f} ({len(values)})"
    return f"{mean:.{digits}f} ± {np.std(values, ddof=1) / math.sqrt(len(values)):.{digits}f} ({len(values)})"


def _lacking_words(metrics: dict[str, Any] | None) -> str:
    """`` (draft: seeds 3, 4 missing)`` where a model's scores lack seeds the report expects."""
    lacking = sorted(set(metrics.get("expected_seeds", ())) - {int(s) for s in metrics["seeds"]}) if metrics else []
    return f" (draft: seed{'s' * (len(lacking) != 1)} {', '.join(map(str, lacking))} missing)" if lacking else ""


def _shares(metrics: dict[str, Any], env: str, condition: str) -> str:
    """A condition's destination shares (mean over seeds) in ``DESTINATION_KEYS`` order, "—" for a
    key the condition does not separate from the target."""
    parts = [condition_values(metrics, env, condition, key) if key in WENT[condition] else None
             for key in DESTINATION_KEYS]
    return " / ".join("—" if not p else f"{np.mean(p):.2f}" for p in parts)


def _chance(condition: str) -> str:
    """:func:`chance_shares` in ``DESTINATION_KEYS`` order, as :func:`_shares` writes a row."""
    chance = chance_shares(condition)
    return " / ".join(f"{chance[key]:.2f}" if key in chance else "—" for key in DESTINATION_KEYS)


def render_shift(shift: dict[tuple[str, int], dict[str, Any] | None], policies: dict[tuple[str, int], dict | None],
                 baselines: dict[str, dict | None], baseline_n: int, episodes: int) -> str:
    """The section: per env, a returns table (a row per Prompt-DTLA model, ``shift``: (stage, N) ->
    its prompt_shift metrics, None if missing; ``policies``: the same keys -> its policy-stage
    metrics, for the standard controls; the baselines' reference row, ``baselines``: method -> its
    metrics at ``baseline_n``) and a table of where the episodes went; then the claims."""
    lines = ["## Distribution shift: does Prompt-DTLA read its task or go where its prompt went?", "",
             f"Final models, {episodes} episodes per env and condition (the same start states for every model and "
             "condition of a seed, each seed's own; of the test tasks, on GoToDoorRandom those that a turned prompt can "
             "show: one of their turns is held out too: a subset of the test tasks, so its rows are not on the same tasks "
             "as the baselines' reference row and the *controls*, which are scored on every test task), return mean ± "
             "standard error over seeds (seeds in brackets). "
             "Prompts are the test tasks' demonstrations (GoToDoorNew's for GoToDoorNew but in (e)), never one that starts at its episode's "
             "start (the agent's cell and heading; the rule of Table 5's prompts too): (a) the episode's own task; "
             "(b) another room whose door of the target's colour is on the same wall; (c) on another wall; (d) the "
             "episode's own task turned by 1-3 quarter turns, the turned room no training task; (e) cue conflict: "
             "another room whose target colour is another door of the episode's room than the ball's, its target "
             "position a third door (on GoToDoorNew from GoToDoorRandom's demonstrations: every GoToDoorNew "
             "target is pink, the ball's colour); (f) no cue: the ball hidden from the policy's view (still in the "
             "room, an obstacle it cannot see), the prompt (c)'s, so only the prompt's colour names the target and "
             "its position another door; *no prompt*: the same episodes without one; *(f) without its prompt*: "
             "(f)'s very episodes, the ball hidden too, without their prompt. *controls*: the policy stage's own "
             "right / same-room wrong / no prompt returns. The baselines take no prompt: one reference row.", "",
             "*Went*: the door each episode reached, the first whose approach cell the agent arrives at facing that "
             "door and stays at, still facing it, for its next step, else the one where the episode ends (walking "
             "through an approach cell or turning on it to head elsewhere reaches no door): the door of the ball's colour (the target) / of the prompt's target colour "
             "/ at the prompt's target position / another door / none, mean share over seeds; \"—\" where the "
             "prompt's door is the target's by construction (under (f) the target is the door of the prompt's "
             "colour; its no-prompt twin's shares name the doors of the prompt it was not shown). *Chance*: an "
             "episode that picks one of the four doors at random. By this rule the BFS oracle's episodes all reach the "
             "target, and >= 99.6% of its successes with 10-30% random actions do.", ""]
    for env in ENVS:
        lines += [f"### {env}", "",
                  f"| method | {' | '.join(COLUMN_NAMES.values())} | controls: right / wrong / none |",
                  "|---|" + "---|" * (len(COLUMN_NAMES) + 1)]
        for (stage, n), metrics in shift.items():
            label = f"{recipe_name(stage)}, N = {n}" + _lacking_words(metrics)
            own = policies.get((stage, n))
            controls = " / ".join(f"{np.mean(v):.2f}" if (v := final_returns(own, env, m)) else "—"
                                  for m in ("final_return", "final_return_wrong_prompt", "final_return_no_prompt"))
            cells = ([mean_cell(condition_values(metrics, env, c)) for c in CONDITION_NAMES] if metrics is not None
                     else ["—"] * len(CONDITION_NAMES))
            lines.append(f"| {label} | {' | '.join(cells)} | {controls} |")
        for method, metrics in baselines.items():
            lines.append(f"| {BASELINE_NAMES[method]}, N = {baseline_n} (no prompt) | "
                         f"{mean_cell(final_returns(metrics, env))} |" + " — |" * len(COLUMN_NAMES))
        lines += ["", f"Where the episodes went on {env} (target / prompt's colour / prompt's position / other door / "
                  "no door):", "",
                  f"| method | {' | '.join(COLUMN_NAMES[c] for c in WENT)} |",
                  "|---|" + "---|" * len(WENT),
                  f"| chance (a door at random) | {' | '.join(_chance(c) for c in WENT)} |"]
        for (stage, n), metrics in shift.items():
            cells = ([_shares(metrics, env, c) for c in WENT] if metrics is not None else ["—"] * len(WENT))
            lines.append(f"| {recipe_name(stage)}, N = {n} | {' | '.join(cells)} |")
        lines.append("")
    lines += ["![Where the shift episodes went, per model and condition, with chance marked]"
              "(figures/destination_shares.png)", ""]
    if any(metrics is not None for metrics in shift.values()):
        lines += ["Its claims are tables of the claims section above ([reads its task](#shift-reads-task), "
                  "[the turned recipe keeps the result](#shift-turned-keeps)).", ""]
    else:
        lines += ["No shift results yet: `dvc repro` runs the `prompt_shift*` stages.", ""]
    return "\n".join(lines)


def shift_families(shift: dict[tuple[str, int], dict[str, Any] | None],
                   policies: dict[tuple[str, int], dict | None], rules: ClaimsConfig = RULES) -> list[Family]:
    """The distribution-shift claims as claim families (the glance table, the detail tables and the
    figure take them as they take the paper's): every model x env x shifted condition, every model
    x env under cue conflict (where scored), and the turned recipe against ours at each N both ran.
    ``rules``: params.yaml's ``claims``."""
    reads = [reads_task_under_shift(metrics, f"{recipe_name(stage)}, N = {n}", env, condition, rules)
             for (stage, n), metrics in shift.items() if metrics for env in ENVS for condition in SHIFTED]
    prompt = [reads_task_from_prompt(metrics, f"{recipe_name(stage)}, N = {n}", env, rules)
              for (stage, n), metrics in shift.items() if metrics for env in ENVS]
    keeps = [turned_keeps_result(final_returns_by_seed(metrics, "GoToDoorNew"),
                                 final_returns_by_seed(policies.get(("prompt_dtla", n)), "GoToDoorNew"), n, rules)
             for (stage, n), metrics in policies.items() if stage == "prompt_dtla_turned"]
    headline = (("model", f"{RECIPE_NAMES['prompt_dtla']}, N = {min((n for s, n in shift if s == 'prompt_dtla'), default=0)}"),
                ("env", "GoToDoorNew"), ("condition", CONDITION_NAMES["other_wall"]))
    return [found for found in (
        family("shift-reads-task", "Ours (distribution shift): Prompt-DTLA reads its task under shift", reads, headline,
               rules),
        family("shift-reads-prompt", "Ours (distribution shift): Prompt-DTLA reads its task from the prompt", prompt,
               headline[:2], rules),
        family("shift-turned-keeps", "Ours (distribution shift): the turned recipe keeps our recipe's result", keeps,
               rules=rules))
        if found]
