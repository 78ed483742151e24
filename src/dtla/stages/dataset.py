"""Stage ``dataset``: roll out each seed's expert to make that seed's offline data (paper section 4).

For every seed s of ``seeds``, by ``data/expert/seed_<s>/model.pt`` and with the rollout seed
:func:`dtla.config.replicate_seed` (``dataset.seed``, s), in ``data/dataset/seed_<s>/``:

- ``train.npz``: ``n_trajectories`` greedy expert trajectories on training tasks
  of GoToDoorRandom, ``trajectories_per_task`` per task from different start states, stored
  task by task (Prompt-DTLA stitches K trajectories of one task).
- ``prompts_GoToDoorRandom.npz`` and ``prompts_GoToDoorNew.npz``:
  ``prompts_per_task`` expert demonstrations of every held-out task, for one-shot prompts
  and as held-out labelled transitions.

The held-out tasks are the same for every seed (``env.split_seed``). The format is documented
in :mod:`dtla.data.trajectories`; a summary per seed goes to ``reports/metrics/dataset.json``.
``--replicates all`` (the DAG's ``dataset``): the seeds of ``claims.seeds`` too, by their experts
(``data/claims/expert``), into ``data/claims/dataset`` and ``reports/metrics/claims/dataset.json``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from dtla.atomic import atomic_dir, write_json
from dtla.config import DatasetConfig, EnvConfig, load_params, replicate_seed
from dtla.data.trajectories import TrajectoryStore
from dtla.envs import new_eval_tasks, split_tasks
from dtla.stages import run_stage
from dtla.training import outputs as out
from dtla.training.ppo import ExpertPolicy, load_expert_policy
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


def write_replicate(seed: int, expert: ExpertPolicy, config: DatasetConfig, env: EnvConfig,
                    folder: Path, replicates: out.Replicates = out.BASE) -> dict[str, dict[str, float | int]]:
    """Seed's three files into ``folder`` (the stage's output folder); their summaries."""
    rollout_seed = replicate_seed(config.seed, seed)
    split = split_tasks(env.heldout_tasks, env.split_seed)
    n_tasks = config.n_trajectories // config.trajectories_per_task
    # The training tasks are already a seeded permutation; the dataset seed picks which ones.
    chosen = np.random.default_rng(rollout_seed).choice(len(split.train), size=n_tasks, replace=False)
    train_tasks = [split.train[i] for i in sorted(chosen)]
    plans = {
        out.train_trajectories(seed, replicates): (train_tasks, config.trajectories_per_task, TRAIN_STREAM),
        out.prompt_trajectories("GoToDoorRandom", seed, replicates): (
            split.heldout, config.prompts_per_task, RANDOM_PROMPT_STREAM),
        out.prompt_trajectories("GoToDoorNew", seed, replicates): (
            new_eval_tasks(config.new_tasks, env.split_seed), config.prompts_per_task, NEW_PROMPT_STREAM),
    }
    summary: dict[str, dict[str, float | int]] = {}
    for path, (tasks, per_task, stream) in plans.items():
        specs = episode_specs(tasks, per_task, seed=rollout_seed * 1000 + stream)
        store = TrajectoryStore.from_trajectories(
            run_episodes(expert, specs, batch_size=config.rollout_batch, max_steps=env.max_steps, progress=True)
        )
        store.save(folder / path.relative_to(out.datasets_dir(replicates)))
        summary[path.stem] = summarise(store)
    return summary


@run_stage
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    out.add_replicates_argument(parser)
    lists = out.replicates_from(parser.parse_args())
    params = out.replicate_params(load_params(), lists)
    layouts = lists.layouts(params)
    config, env = params.dataset, params.env
    # Fails clearly, before any work, if one seed's expert is absent.
    experts = {seed: load_expert_policy(out.expert_model(seed, layouts[seed])) for seed in params.seeds}
    torch.set_num_threads(1)
    started = time.perf_counter()
    summaries: dict[int, dict[str, dict[str, float | int]]] = {}
    # Every seed's files of a list appear in its data/[claims/]dataset together, or not at all (an
    # interrupted run leaves none).
    for replicates, seeds in out.by_list(lists, layouts, params.seeds, int):
        with atomic_dir(out.datasets_dir(replicates)) as folder:
            for seed in seeds:
                (folder / out.dataset_dir(seed, replicates).relative_to(out.datasets_dir(replicates))).mkdir(parents=True)
                summaries[seed] = write_replicate(seed, experts[seed], config, env, folder, replicates)
        write_json(out.dataset_metrics(replicates), {f"seed_{seed}": summaries[seed] for seed in seeds})
    for seed in params.seeds:
        train = summaries[seed]["train"]
        print(
            f"dataset seed {seed}: {train['trajectories']} trajectories on {train['tasks']} tasks, "
            f"mean length {train['mean_length']:.2f}, mean return {train['mean_return']:.3f} "
            f"({train['mean_fraction_of_optimal']:.3f} of optimal); prompts for "
            f"{env.heldout_tasks} + {config.new_tasks} held-out tasks"
        )
    print(f"dataset: {time.perf_counter() - started:.0f} s, {len(params.seeds)} seeds")


if __name__ == "__main__":
    main()
