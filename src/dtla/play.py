"""Watch and score a trained policy: ``python -m dtla.play --method prompt_dtla --n-unlabelled 1000 --env GoToDoorNew``.

Runs ``--episodes`` episodes of one env with any trained policy of the grid (:func:`dtla.load_policy`)
and prints each episode's return, success and the oracle's optimum from the same start, then
their means (as the evaluation reports them: ``fraction_of_optimal`` is mean return over mean
optimum). By default the episodes are the first of the final evaluation's (its test tasks
and the seed's reset seeds: with ``--episodes`` = ``policies.final_eval_episodes`` the mean return is the
``final_return`` of ``reports/metrics/policies/<name>.json``), and Prompt-DTLA's prompt for each
is drawn from its own seed's ``data/dataset/seed_<s>/prompts_<env>.npz`` (the demonstrations of
the expert of the replicate it was trained in) as the evaluation draws it. ``--gif PATH``
writes the episodes, one after the other, as an animated GIF.

Run from the repository root after ``dvc repro`` (the models are read from ``data/``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from dtla.api import PromptError, evaluation_prompts, load_policy, play_episodes
from dtla.atomic import atomic_path
from dtla.config import ParamsError, load_params
from dtla.data.trajectories import DataError
from dtla.envs import ACTION_NAMES, ENV_NAMES, Task, all_tasks
from dtla.training.evaluation import evaluation_plan, test_tasks
from dtla.training.rollout import EpisodeSpec, cycled_specs, score_episodes

# Milliseconds per GIF frame, and for the last frame of an episode.
FRAME_MS, LAST_FRAME_MS = 250, 1000


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m dtla.play", description=__doc__.splitlines()[0])
    parser.add_argument("--method", required=True,
                        help="bc, vpt_bc, la_policy, prompt_dtla or prompt_dtla_paper")
    parser.add_argument("--n-unlabelled", type=int, required=True, help="N, the policy's training trajectories")
    parser.add_argument("--n-labelled", type=int, default=None,
                        help="L: vpt_bc's IDM, the decoder of la_policy / prompt_dtla (default policies.table5_n_labelled)")
    parser.add_argument("--seed", type=int, default=0,
                        help="the policy's training seed: also whose expert's demonstrations prompt it")
    parser.add_argument("--env", required=True, choices=ENV_NAMES)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--tasks", type=int, nargs="+", default=None, metavar="INDEX",
                        help="task indices in the env's task list (the task_index of the dataset), used in turn; "
                             "default the env's test tasks (of its held-out evaluation tasks)")
    parser.add_argument("--reset-seed", type=int, default=None,
                        help="seed of the episodes' reset seeds; default the final evaluation's episodes")
    parser.add_argument("--prompt", type=Path, default=None, metavar="NPY",
                        help="Prompt-DTLA: a .npy of one demonstration's (T + 1, 9, 9, 3) observations, "
                             "the prompt of every episode (default: drawn from the prompt file per task)")
    parser.add_argument("--no-prompt", action="store_true", help="Prompt-DTLA without a prompt (the control)")
    parser.add_argument("--gif", type=Path, default=None, metavar="PATH", help="write the episodes as an animated GIF")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    return args


def episode_specs(args: argparse.Namespace, params) -> list[EpisodeSpec]:
    """The chosen tasks and reset seeds; by default the final evaluation's first episodes."""
    if args.tasks is None and args.reset_seed is None:
        policies = params.policies.model_copy(update={"final_eval_episodes": args.episodes})
        return evaluation_plan(params.model_copy(update={"policies": policies}), 1, args.seed).final_specs[args.env]
    tasks = test_tasks(params, args.env)
    if args.tasks is not None:
        every = all_tasks(args.env)
        bad = [i for i in args.tasks if not 0 <= i < len(every)]
        if bad:
            raise PromptError(f"--tasks {bad}: {args.env} has tasks 0..{len(every) - 1}")
        tasks = tuple(every[i] for i in args.tasks)
    return cycled_specs(tasks, args.episodes, args.reset_seed if args.reset_seed is not None else 0)


def episode_prompts(args: argparse.Namespace, params, specs: list[EpisodeSpec]) -> list[np.ndarray | None] | None:
    """One prompt per episode: the given file, none, or a demonstration of its task drawn from the prompt file."""
    if args.no_prompt:
        return None
    if args.prompt is not None:
        try:
            prompt = np.load(args.prompt, allow_pickle=False)
        except (OSError, ValueError) as error:
            raise PromptError(f"cannot read the prompt {args.prompt} ({error}): give a .npy of observations") from None
        return [prompt] * len(specs)
    if args.method not in ("prompt_dtla", "prompt_dtla_paper"):
        return None
    try:
        return evaluation_prompts(args.seed, args.env, specs, params)
    except PromptError as error:
        raise PromptError(f"{error} (--prompt)") from None


def task_words(task: Task) -> str:
    return f"doors {'/'.join(task.door_colours)}, target {task.target_door} ({task.target_colour})"


def write_gif(path: Path, frames: list[list[np.ndarray]], episodes) -> None:
    """Every episode's frames in turn, each captioned with its episode, step and action."""
    from PIL import Image, ImageDraw

    images, durations = [], []
    for k, (episode_frames, episode) in enumerate(zip(frames, episodes)):
        for t, frame in enumerate(episode_frames):
            image = Image.fromarray(frame).convert("RGB")
            action = ACTION_NAMES[episode.actions[t]] if t < episode.length else f"end, return {episode.episode_return:.2f}"
            ImageDraw.Draw(image).text((4, 2), f"episode {k} t={t}: {action}", fill=(255, 255, 255))
            images.append(image)
            durations.append(FRAME_MS if t < episode.length else LAST_FRAME_MS)
    with atomic_path(path) as tmp:
        images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=durations, loop=0)


def play(args: argparse.Namespace) -> None:
    params = load_params()
    policy = load_policy(args.method, args.n_unlabelled, args.n_labelled, args.seed, params=params)
    specs = episode_specs(args, params)
    prompts = episode_prompts(args, params, specs)
    episodes, frames = play_episodes(policy, specs, prompts, params.env.max_steps, render=args.gif is not None)
    for k, episode in enumerate(episodes):
        outcome = "success" if episode.episode_return > 0 else "failure"
        print(f"episode {k}: {task_words(specs[k].task)}, reset seed {specs[k].reset_seed}: return "
              f"{episode.episode_return:.3f}, {outcome} in {episode.length} steps (oracle's optimum "
              f"{episode.optimal_return:.3f})")
    scores = score_episodes(episodes)
    labelled = "" if policy.n_labelled is None else f" L={policy.n_labelled}"
    print(f"{policy.method} N={policy.n_unlabelled}{labelled} seed {policy.seed} on {args.env}, {scores.episodes} "
          f"episodes: mean return {scores.return_mean:.3f} (stderr {scores.return_stderr:.3f}), success rate "
          f"{scores.success_rate:.3f}, oracle's optimum {scores.optimal_return_mean:.3f}, fraction of optimal "
          f"{scores.fraction_of_optimal:.3f}")
    if args.gif is not None:
        write_gif(args.gif, frames, episodes)
        print(f"wrote {args.gif} ({sum(len(f) for f in frames)} frames)")


def main(argv: list[str] | None = None) -> None:
    """Bad input (an untrained policy, a missing or truncated model, a bad prompt): one line, exit code 2."""
    args = parse_args(argv)
    try:
        play(args)
    except (ParamsError, DataError, PromptError) as error:
        print(f"error: {error}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
