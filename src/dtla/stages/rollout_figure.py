"""Stage ``rollout_figure``: ``reports/figures/rollout_new.png``, Prompt-DTLA solving GoToDoorNew.

The Prompt-DTLA of the first of ``seeds`` (at N = ``policies.figure_n_unlabelled``) on the
first of GoToDoorNew's final-evaluation episodes that it solves in at least ``MIN_STEPS`` steps
(a start next to the door shows little; the caption says how many of the first ``CANDIDATES``
it solves): the top row replays its prompt (an expert demonstration of the same task from
another start, which the policy sees as observations and LAM latents only), the bottom row the
policy's own episode, frame by frame. The prompt is a demonstration by that seed's own expert
(``data/dataset/seed_<s>/prompts_GoToDoorNew.npz``), chosen as the evaluation chooses it, and
the episode is run by the evaluation's own batched rollout."""

from __future__ import annotations

import gymnasium as gym
import matplotlib
import numpy as np
import torch

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dtla.atomic import atomic_path  # noqa: E402
from dtla.config import Paths, load_params  # noqa: E402
from dtla.envs import ACTION_NAMES, ENV_IDS, Task  # noqa: E402
from dtla.stages import run_stage  # noqa: E402
from dtla.stages.prompt_dtla import label_store, segments  # noqa: E402
from dtla.training.evaluation import assign_prompts, evaluation_plan, prompt_seed  # noqa: E402
from dtla.training.loading import load_decoder, load_lam, load_policy_network  # noqa: E402
from dtla.training.outputs import prompt_store  # noqa: E402
from dtla.training.prompt_dtla import PromptDTLAPolicy  # noqa: E402
from dtla.training.rollout import run_episodes  # noqa: E402

ENV, CANDIDATES, MIN_STEPS = "GoToDoorNew", 50, 4
FIGURE = Paths.figures / "rollout_new.png"


def replay(door_colours: np.ndarray, target_door: int, reset_seed: int, actions: np.ndarray) -> list[np.ndarray]:
    """The RGB frames of an episode, replayed in the minigrid env of its task."""
    task = Task.from_indices(door_colours, target_door)
    env = gym.make(ENV_IDS[task.env_name], render_mode="rgb_array", disable_env_checker=True)
    env.reset(seed=int(reset_seed), options={"task": task})
    frames = [env.render()]
    for action in actions:
        env.step(int(action))
        frames.append(env.render())
    env.close()
    return frames


def draw_frames(axes, frames: list, actions, fontsize: float) -> None:
    """One row of a figure: frame t in ``axes[t]`` titled with t and the action taken there."""
    for c, ax in enumerate(axes):
        ax.axis("off")
        if c < len(frames):
            ax.imshow(frames[c])
            ax.set_title(f"t={c}" + (f"\n{ACTION_NAMES[actions[c]]}" if c < len(actions) else "\nend"), fontsize=fontsize)


@run_stage
def main() -> None:
    params = load_params()
    n, seed = params.policies.figure_n_unlabelled, params.seeds[0]
    model = load_policy_network("prompt_dtla", n, None, seed)
    decoder = load_decoder(seed, params.policies.table5_n_labelled)
    prompts = prompt_store(ENV, seed)
    pool = segments(prompts, label_store(load_lam(seed), prompts, params.decoder.latent))
    specs = evaluation_plan(params, 1, seed).final_specs[ENV][:CANDIDATES]
    # The evaluation's choice of prompt per episode (its pool indexed by trajectory).
    assigned = assign_prompts(ENV, specs, list(range(len(prompts))), prompts, prompt_seed(params, seed))
    torch.set_num_threads(1)
    episodes = run_episodes(PromptDTLAPolicy(model, decoder, [pool[k] for k in assigned]), specs,
                            max_steps=params.env.max_steps)
    solved = [i for i, e in enumerate(episodes) if e.episode_return > 0]
    shown = next((i for i in solved if episodes[i].length >= MIN_STEPS), solved[0] if solved else 0)
    episode, demo = episodes[shown], prompts.trajectory(assigned[shown])
    rows = [("prompt (expert demonstration, same task, another start)", replay(demo.door_colours, demo.target_door,
                                                                              demo.reset_seed, demo.actions), demo.actions),
            (f"Prompt-DTLA (N = {n}, seed {seed}), evaluation episode {shown}: return {episode.episode_return:.2f} "
             f"(optimal {episode.optimal_return:.2f}); it solves {len(solved)} of the first {len(specs)}",
             replay(episode.door_colours, episode.target_door, episode.reset_seed, episode.actions), episode.actions)]
    width = max(len(frames) for _, frames, _ in rows)
    fig, axes = plt.subplots(2, width, figsize=(1.5 * width, 3.8), squeeze=False)
    for r, (title, frames, actions) in enumerate(rows):
        draw_frames(axes[r], frames, actions, fontsize=7)
        fig.text(0.01, 0.51 - 0.5 * r, title, fontsize=9, ha="left")
    fig.subplots_adjust(left=0.01, right=0.99, top=0.9, bottom=0.08, hspace=0.6, wspace=0.05)
    with atomic_path(FIGURE) as tmp:
        fig.savefig(tmp, format="png", dpi=90, metadata={"Software": None})
    print(f"rollout_figure: wrote {FIGURE} (episode {shown}: return {episode.episode_return:.3f}, "
          f"{episode.length} steps; {len(solved)} of {len(specs)} solved)")


if __name__ == "__main__":
    main()
