"""Stage ``shift_figure``: ``reports/figures/rollout_shift.png``, one GoToDoorNew episode of
condition (c) (a prompt from another room whose pink target door stands on another wall) per
Prompt-DTLA recipe, its prompt above it, as ``rollout_new.png`` shows the same-room prompt.

The same episode and prompt for every recipe (the first seed's models, each stage at the first N
the shift conditions score it at): the first of the shift episodes
(:func:`dtla.stages.prompt_shift.shift_specs`) whose optimal path takes at least ``MIN_STEPS`` steps. Each row shows at most ``MAX_FRAMES`` frames.
"""

from __future__ import annotations

import matplotlib
import numpy as np
import torch

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dtla.atomic import atomic_path  # noqa: E402
from dtla.config import Paths, load_params  # noqa: E402
from dtla.envs.tasks import DOOR_NAMES  # noqa: E402
from dtla.report.shift import RECIPE_NAMES  # noqa: E402
from dtla.stages import run_stage  # noqa: E402
from dtla.stages.prompt_shift import (  # noqa: E402
    play_condition, policy_maker, prompt_rng, shift_specs, training_tasks,
)
from dtla.stages.rollout_figure import ENV, draw_frames, replay  # noqa: E402
from dtla.training import outputs as out  # noqa: E402
from dtla.training.shift import first_door_reached  # noqa: E402

CONDITION, CANDIDATES, MIN_STEPS, MAX_FRAMES = "other_wall", 20, 4, 14
FIGURE = Paths.figures / "rollout_shift.png"


@run_stage
def main() -> None:
    params = load_params()
    seed = params.seeds[0]
    specs = shift_specs(params, ENV)[:CANDIDATES]
    store = out.prompt_store(ENV, seed)
    torch.set_num_threads(1)
    rows, shown = [], None
    for stage in out.SHIFT_STAGES:
        n = out.shift_n_unlabelled(params, stage)[0]
        # The same draw as the stage's first CANDIDATES episodes: one draw per episode, in order.
        played = play_condition(policy_maker(params, stage, n, seed), specs, store, CONDITION,
                                prompt_rng(params, ENV, CONDITION), training_tasks(params), params.env.max_steps)
        if shown is None:
            long = [i for i, e in enumerate(played.episodes) if e.optimal_return <= 1 - 0.9 * MIN_STEPS / 30]
            shown = long[0] if long else 0
        episode = played.episodes[shown]
        demo = store.trajectory(int(played.pool_index[shown]))
        door = first_door_reached(episode.observations)
        went = ("no door" if door < 0 else "the target" if door == episode.target_door else
                "the prompt's target position" if door == played.prompt_target_door[shown] else "another door")
        rows += [(f"prompt: another room, its pink target door on the {DOOR_NAMES[demo.target_door]} wall",
                  replay(demo.door_colours, demo.target_door, demo.reset_seed, demo.actions), demo.actions),
                 (f"{RECIPE_NAMES[stage]} (N = {n}, seed {seed}): target on the {DOOR_NAMES[episode.target_door]} "
                  f"wall; return {episode.episode_return:.2f} (optimal {episode.optimal_return:.2f}); first door "
                  f"reached: {went}", replay(episode.door_colours, episode.target_door, episode.reset_seed,
                                             episode.actions), episode.actions)]
    width = min(MAX_FRAMES, max(len(frames) for _, frames, _ in rows))
    fig, axes = plt.subplots(len(rows), width, figsize=(1.3 * width, 1.9 * len(rows)), squeeze=False)
    for r, (title, frames, actions) in enumerate(rows):
        draw_frames(axes[r], frames, actions, fontsize=6)
        axes[r][0].text(0.0, 1.45, title, transform=axes[r][0].transAxes, fontsize=8, ha="left")
    fig.subplots_adjust(left=0.01, right=0.99, top=0.95, bottom=0.02, hspace=0.9, wspace=0.05)
    with atomic_path(FIGURE) as tmp:
        fig.savefig(tmp, format="png", dpi=80, metadata={"Software": None})
    print(f"shift_figure: wrote {FIGURE} (episode {shown} of condition (c) on {ENV}, {len(out.SHIFT_STAGES)} recipes)")


if __name__ == "__main__":
    main()
