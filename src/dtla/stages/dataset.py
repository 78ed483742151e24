"""Stage ``dataset``: roll out the expert to make the offline data (paper section 4).

- ``data/dataset/train.npz``: ``n_trajectories`` greedy expert trajectories on training tasks
  of GoToDoorRandom, ``trajectories_per_task`` per task from different start states, stored
  task by task (Prompt-DTLA stitches K trajectories of one task).
- ``data/dataset/prompts_GoToDoorRandom.npz`` and ``prompts_GoToDoorNew.npz``:
  ``prompts_per_task`` expert demonstrations of every held-out task, for one-shot prompts
  and as held-out labelled transitions.

The format is documented in :mod:`dtla.data.trajectories`; a summary goes to
``reports/metrics/dataset.json``.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from dtla.atomic import atomic_dir, write_json
from dtla.config import Paths, load_params
from dtla.data.trajectories import TrajectoryStore
from dtla.envs import new_eval_tasks, split_tasks
from dtla.stages import run_stage
from dtla.training.ppo import load_expert_policy
from dtla.training.rollout import episode_specs, run_episodes

# Distinct seed streams for the three files, so no two episodes share a reset.
TRAIN_STREAM, RANDOM_PROMPT_STREAM, NEW_PROMPT_STREAM = 0, 1, 2


def summarise(store: TrajectoryStore) -> dict[str, float | int]:
    returns = store.returns()
    return {
        "trajectories": len(store),
        "tasks": int(len(np.unique(store.task_index))),
        "transitions": int(store.lengths.sum()),
        "mean_length": float(store.lengths.mean()),
        "mean_return": float(returns.mean()),
        "mean_optimal_return": float(store.optimal_return.mean()),
        "mean_fraction_of_optimal": float(returns.mean() / store.optimal_return.mean()),
        "success_rate": float((returns > 0).mean()),
    }


@run_stage
def main() -> None:
    params = load_params()
    config, env = params.dataset, params.env
    expert = load_expert_policy(Paths.expert_model)  # fails clearly, before any work, if absent
    torch.set_num_threads(1)
    started = time.perf_counter()

    split = split_tasks(env.heldout_tasks, env.split_seed)
    n_tasks = config.n_trajectories // config.trajectories_per_task
    # The training tasks are already a seeded permutation; the dataset seed picks which ones.
    chosen = np.random.default_rng(config.seed).choice(len(split.train), size=n_tasks, replace=False)
    train_tasks = [split.train[i] for i in sorted(chosen)]
    plans = {
        Paths.train_trajectories: (train_tasks, config.trajectories_per_task, TRAIN_STREAM),
        Paths.prompt_trajectories("GoToDoorRandom"): (split.heldout, config.prompts_per_task, RANDOM_PROMPT_STREAM),
        Paths.prompt_trajectories("GoToDoorNew"): (
            new_eval_tasks(config.new_tasks, env.split_seed), config.prompts_per_task, NEW_PROMPT_STREAM),
    }
    summary: dict[str, dict[str, float | int]] = {}
    # The three files appear in data/dataset together, or not at all (an interrupted stage leaves none).
    with atomic_dir(Paths.dataset_dir) as folder:
        for path, (tasks, per_task, stream) in plans.items():
            specs = episode_specs(tasks, per_task, seed=config.seed * 1000 + stream)
            store = TrajectoryStore.from_trajectories(
                run_episodes(expert, specs, batch_size=config.rollout_batch, max_steps=env.max_steps, progress=True)
            )
            store.save(folder / path.relative_to(Paths.dataset_dir))
            summary[path.stem] = summarise(store)
    write_json(Paths.metrics / "dataset.json", summary)
    train = summary["train"]
    print(
        f"dataset: {time.perf_counter() - started:.0f} s, {train['trajectories']} trajectories on {train['tasks']} tasks, "
        f"mean length {train['mean_length']:.2f}, mean return {train['mean_return']:.3f} "
        f"({train['mean_fraction_of_optimal']:.3f} of optimal); prompts for "
        f"{len(split.heldout)} + {config.new_tasks} held-out tasks"
    )


if __name__ == "__main__":
    main()
