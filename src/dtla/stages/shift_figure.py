"""Stage ``shift_figure``: ``reports/figures/rollout_shift.png``, one GoToDoorNew episode per
Prompt-DTLA recipe under condition (c) (a prompt from another room whose pink target door stands on
another wall) and under condition (e) (cue conflict: a GoToDoorRandom demonstration whose target
colour is another door of the episode's room than the pink one, at a third position), each
condition's prompt above its episodes, as ``rollout_new.png`` shows the same-room prompt.

The same episode and prompt for every recipe (the first seed's models, each stage at the first N
the shift conditions score it at): per condition, the first of the shift episodes
(:func:`dtla.stages.prompt_shift.shift_specs`) whose optimal path takes at least ``MIN_STEPS``
steps. Each caption says where the episode went (:func:`dtla.training.shift.destination`). Each
row shows at most ``MAX_FRAMES`` frames.
"""

from __future__ import annotations

import matplotlib
import torch

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dtla.atomic import atomic_path  # noqa: E402
from dtla.config import Paths, load_params  # noqa: E402
from dtla.envs import Task  # noqa: E402
from dtla.envs.tasks import DOOR_NAMES  # noqa: E402
from dtla.report.shift import recipe_name  # noqa: E402
from dtla.stages import run_stage  # noqa: E402
from dtla.stages.prompt_shift import (  # noqa: E402
    condition_store, play_condition, policy_maker, prompt_rng, shift_specs, training_tasks,
)
from dtla.stages.rollout_figure import ENV, draw_frames, replay  # noqa: E402
from dtla.training import outputs as out  # noqa: E402
from dtla.training.shift import NO_DOOR, destination  # noqa: E402

CONDITIONS, CANDIDATES, MIN_STEPS, MAX_FRAMES = ("other_wall", "cue_conflict"), 20, 4, 14
FIGURE = Paths.figures / "rollout_shift.png"


def went(door: int, target: int, colour_door: int, position_door: int) -> str:
    """Where an episode went, in the words of the shift table's destination shares."""
    if door == NO_DOOR:
        return "no door"
    if door == target:
        return "the target"
    return ("the door of the prompt's target colour" if door == colour_door else
            "the prompt's target position" if door == position_door else "another door")


def prompt_caption(condition: str, demo, episode_task: Task) -> str:
    colour, wall = demo.door_colours[demo.target_door], DOOR_NAMES[demo.target_door]
    name = Task.from_indices(demo.door_colours, demo.target_door).target_colour
    if condition == "other_wall":
        return f"(c) prompt: another room, its pink target door on the {wall} wall"
    door = DOOR_NAMES[list(episode_task.colour_indices()).index(colour)]
    return (f"(e) prompt: a GoToDoorRandom room, its {name} target door on the {wall} wall "
            f"(the episode's {name} door: {door})")


@run_stage
def main() -> None:
    params = load_params()
    seed = params.seeds[0]
    specs = shift_specs(params, ENV, seed)[:CANDIDATES]
    torch.set_num_threads(1)
    recipes = [(stage, out.shift_n_unlabelled(params, stage)[0]) for stage in out.SHIFT_STAGES]
    policies = {stage: policy_maker(params, stage, n, seed) for stage, n in recipes}
    rows, shown_at = [], {}
    for condition in CONDITIONS:
        store = condition_store(params, ENV, condition, seed)
        for r, (stage, n) in enumerate(recipes):
            # The same draw as the stage's first CANDIDATES episodes: one draw per episode, in order.
            played = play_condition(policies[stage], specs, store, condition, prompt_rng(params, ENV, condition, seed),
                                    training_tasks(params), params.env.max_steps)
            if not played.episodes:  # a pool with no prompt of the condition (a tiny pipeline)
                rows.append((f"{condition}: no prompt of seed {seed}'s pool fits", [], []))
                break
            if r == 0:
                long = [i for i, e in enumerate(played.episodes) if e.optimal_return <= 1 - 0.9 * MIN_STEPS / 30]
                shown = shown_at[condition] = long[0] if long else 0
                demo = store.trajectory(int(played.pool_index[shown]))
                rows.append((prompt_caption(condition, demo, played.specs[shown].task),
                             replay(demo.door_colours, demo.target_door, demo.reset_seed, demo.actions), demo.actions))
            episode = played.episodes[shown]
            where = went(destination(episode.observations), episode.target_door,
                         int(played.prompt_colour_door[shown]), int(played.prompt_target_door[shown]))
            rows.append((f"{recipe_name(stage)} (N = {n}, seed {seed}): target on the "
                         f"{DOOR_NAMES[episode.target_door]} wall; return {episode.episode_return:.2f} (optimal "
                         f"{episode.optimal_return:.2f}); went to {where}",
                         replay(episode.door_colours, episode.target_door, episode.reset_seed, episode.actions),
                         episode.actions))
    width = min(MAX_FRAMES, max(1, *(len(frames) for _, frames, _ in rows)))
    fig, axes = plt.subplots(len(rows), width, figsize=(1.3 * width, 1.9 * len(rows)), squeeze=False)
    for r, (title, frames, actions) in enumerate(rows):
        draw_frames(axes[r], frames, actions, fontsize=6)
        axes[r][0].text(0.0, 1.45, title, transform=axes[r][0].transAxes, fontsize=8, ha="left")
    fig.subplots_adjust(left=0.01, right=0.99, top=0.97, bottom=0.01, hspace=0.9, wspace=0.05)
    with atomic_path(FIGURE) as tmp:
        fig.savefig(tmp, format="png", dpi=80, metadata={"Software": None})
    episodes = ", ".join(f"episode {i} of {c}" for c, i in shown_at.items())
    print(f"shift_figure: wrote {FIGURE} ({episodes} on {ENV}, {len(recipes)} recipes)")


if __name__ == "__main__":
    main()
