"""The reading study's table: what makes Prompt-DTLA read its prompt (docs/deviations.md,
"Does it read its prompt?").

One row per model of ``outputs.reading_study_stages`` (the full reading recipe, then each
leave-one-out variant), formatted from its policy-stage metrics (held-out returns, final and the
re-scored best checkpoint) and its ``prompt_shift`` metrics (each condition's return and where its
episodes went). A renderer only: the files are read by the report stage.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dtla.report.shift import mean_cell

ENVS = ("GoToDoorRandom", "GoToDoorNew")
# What each leave-one-out variant turns off (config.READING_VARIANTS).
VARIANT_NAMES = {"ball": "(i) off: the ball always shown", "door_pairs": "(ii) off: pairs of one target door",
                 "full_loss": "(iii) off: the loss on every trajectory", "no_colour_head": "(iv) off: no colour head",
                 "return_selection": "(v) off: the checkpoint by return alone"}
# The shift conditions the study shows (condition (f) "no_cue" where the shift stage scores it).
CONDITIONS = (("same_room", "(a) same room"), ("other_wall", "(c) other wall"), ("cue_conflict", "(e) cue conflict"),
              ("no_cue", "(f) no cue"), ("no_cue_no_prompt", "(f) without the prompt"), ("no_prompt", "no prompt"))
# Destination shares shown per condition (target = the ball's colour's door; in (f) the prompt's colour's).
SHARES = (("cue_conflict", ("target", "prompt_colour", "prompt_position", "no_door")),
          ("no_cue", ("target", "prompt_position", "other_door", "no_door")))


def model_label(stage: str) -> str:
    """``prompt_dtla_reading`` -> the full recipe; ``prompt_dtla_reading_<v>`` -> the lever it turns off."""
    variant = stage.removeprefix("prompt_dtla_reading").removeprefix("_")
    return "reading recipe (full)" if not variant else f"reading recipe, {VARIANT_NAMES.get(variant, variant)}"


def _metric(policy: dict[str, Any] | None, env: str, metric: str) -> list[float]:
    if not policy:
        return []
    return [row["value"] for row in policy["results"] if row["env"] == env and row["metric"] == metric]


def _condition(shift: dict[str, Any] | None, env: str, condition: str, key: str) -> list[float]:
    if not shift:
        return []
    return [by_env[env][condition][key] for by_env in shift["seeds"].values()
            if key in by_env.get(env, {}).get(condition, {})]


def render_reading_study(study: dict[tuple[str, int], tuple[dict[str, Any] | None, dict[str, Any] | None]]) -> str:
    """The section: ``study`` maps (model, N) to its (policy metrics, prompt_shift metrics), None
    where the file is not there yet. Returns per env, then cue-conflict and no-cue destination shares."""
    lines = ["## The reading study: what makes Prompt-DTLA read its prompt?", "",
             "The reading recipe (`prompt_dtla_reading`) and its leave-one-out variants, each the full recipe with one "
             "lever off (docs/deviations.md, \"Does it read its prompt?\"). Returns on held-out tasks, mean ± "
             "standard error over seeds (seeds in brackets): *final* the last checkpoint, *best* the checkpoint "
             "chosen on the selection episodes, re-scored on its own test episodes. Conditions as in the "
             "distribution-shift section; (f) no cue: the ball hidden from the policy's view, the prompt another "
             "room's demonstration whose target has this target's colour at another door.", ""]
    if not any(policy or shift for policy, shift in study.values()):
        return "\n".join(lines + ["No reading-study results yet: `dvc repro` runs the `prompt_dtla_reading*` and "
                                  "`prompt_shift_reading*` stages.", ""])
    for env in ENVS:
        lines += [f"### {env}", "",
                  "| model | final | best (re-scored) | " + " | ".join(name for _, name in CONDITIONS) + " |",
                  "|---|---|---|" + "---|" * len(CONDITIONS)]
        for (stage, n), (policy, shift) in study.items():
            cells = [mean_cell(_metric(policy, env, "final_return")), mean_cell(_metric(policy, env, "best_test_return"))]
            cells += [mean_cell(_condition(shift, env, condition, "return")) for condition, _ in CONDITIONS]
            lines.append(f"| {model_label(stage)}, N = {n} | " + " | ".join(cells) + " |")
        for condition, keys in SHARES:
            title = dict(CONDITIONS)[condition]
            lines += ["", f"Where the episodes went under {title} on {env} ({' / '.join(keys)}; mean share over "
                      "seeds; chance, a door drawn at random: 0.25 each):", "",
                      "| model | " + " | ".join(keys) + " |", "|---|" + "---|" * len(keys)]
            for (stage, n), (_, shift) in study.items():
                shares = [_condition(shift, env, condition, key) for key in keys]
                lines.append(f"| {model_label(stage)}, N = {n} | "
                             + " | ".join(f"{np.mean(s):.2f}" if s else "—" for s in shares) + " |")
        lines.append("")
    missing = [f"{model_label(stage)}, N = {n}" for (stage, n), (policy, shift) in study.items()
               if policy is None or shift is None]
    if missing:
        lines += ["Not yet run (a row shows —): " + "; ".join(missing) + ".", ""]
    return "\n".join(lines)
