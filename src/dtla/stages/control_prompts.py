"""Stage ``control_prompts``: wrong prompts for the Prompt-DTLA controls.

For every test task of both envs (:func:`dtla.training.evaluation.test_tasks`: the controls score
the final checkpoint on the test episodes only), ``PER_TASK`` expert demonstrations in the *same room* (the
same door colours) that go to one *different* door (the ball then has that door's colour): a
model that reads its prompt goes to the wrong door with it, one that ignores the prompt does
not care. (A prompt from another task would be a weaker control: a model reading the ball's
colour would still succeed.) Each trajectory's ``task_index`` names the evaluation task it is
the wrong prompt *for*; ``door_colours`` / ``target_door`` are its own. The demonstrations of a
task start from distinct poses (agent cell and heading), so that every episode has one that does
not start where it starts (:func:`dtla.training.evaluation.away_from_start`, the rule of every prompt).

One file per env and seed (``data/control_prompts/seed_<s>/<env>.npz``), each played by that
seed's own expert, the wrong tasks and start states drawn from the replicate's own stream
(:func:`dtla.training.evaluation.episode_seed`, like its evaluation episodes). ``--replicates all`` (the DAG's ``control_prompts``):
the seeds of ``claims.seeds`` too, by their experts, into ``data/claims/control_prompts``.
"""

from __future__ import annotations

import argparse

import numpy as np

from dtla.atomic import atomic_dir
from dtla.config import Params, load_params
from dtla.data.trajectories import TrajectoryStore
from dtla.envs import ENV_NAMES, Task, all_tasks
from dtla.training import outputs as out
from dtla.stages import run_stage
from dtla.training.evaluation import episode_seed, start_poses, test_tasks
from dtla.training.ppo import ExpertPolicy, load_expert_policy
from dtla.training.rollout import EpisodeSpec, run_episodes

# Its own stream (the evaluation's are 0-3: dtla.training.evaluation).
CONTROL_STREAM = 4
# Demonstrations per task: two from distinct start poses always leave one that an episode's start
# pose does not exclude.
PER_TASK = 2


def wrong_target_tasks(tasks: tuple[Task, ...], seed: int) -> list[Task]:
    """Each task's room with a random other door as the target."""
    shifts = np.random.default_rng([CONTROL_STREAM, seed]).integers(1, 4, size=len(tasks))
    return [Task(task.door_colours, (task.target_door + int(s)) % 4) for task, s in zip(tasks, shifts)]


def distinct_start_resets(task: Task, n: int, rng: np.random.Generator) -> list[int]:
    """``n`` reset seeds of ``task`` whose start poses (agent cell and heading) all differ: drawn
    in turn, a seed whose pose an earlier one has is skipped."""
    seeds: list[int] = []
    poses: set[tuple[int, ...]] = set()
    while len(seeds) < n:
        seed = int(rng.integers(2**31 - 1))
        pose = tuple(start_poses([EpisodeSpec(task, seed)])[0].tolist())
        if pose not in poses:
            seeds.append(seed)
            poses.add(pose)
    return seeds


@run_stage
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    out.add_replicates_argument(parser)
    lists = out.replicates_from(parser.parse_args())
    params = out.replicate_params(load_params(), lists)
    layouts = lists.layouts(params)
    # Every seed's expert, read before any work (a missing one stops the stage first).
    experts = {seed: load_expert_policy(out.expert_model(seed, layouts[seed])) for seed in params.seeds}
    for replicates, seeds in out.by_list(lists, layouts, params.seeds, int):
        write_controls(params, {seed: experts[seed] for seed in seeds}, replicates)


def write_controls(params: Params, experts: dict[int, ExpertPolicy], replicates: out.Replicates) -> None:
    """Each expert's same-room wrong-target demonstrations, into its seed list's folder (atomically)."""
    with atomic_dir(out.control_prompts_dir(replicates)) as folder:
        for env in ENV_NAMES:
            tasks = test_tasks(params, env)
            index = {task: i for i, task in enumerate(all_tasks(env))}
            for seed, expert in experts.items():
                stream = episode_seed(params, seed, CONTROL_STREAM)
                wrong = wrong_target_tasks(tasks, stream)
                rng = np.random.default_rng([CONTROL_STREAM, stream, len(env)])
                specs = [EpisodeSpec(task, reset) for task in wrong
                         for reset in distinct_start_resets(task, PER_TASK, rng)]
                store = TrajectoryStore.from_trajectories(
                    run_episodes(expert, specs, batch_size=params.dataset.rollout_batch, max_steps=params.env.max_steps))
                store.task_index = np.repeat([index[task] for task in tasks], PER_TASK).astype(np.int32)
                path = folder / out.control_prompts(env, seed, replicates).relative_to(out.control_prompts_dir(replicates))
                path.parent.mkdir(exist_ok=True)
                store.save(path)
                print(f"control_prompts: {env}, seed {seed}: {len(store)} same-room wrong-target demonstrations, "
                      f"mean return {store.returns().mean():.3f}")


if __name__ == "__main__":
    main()
