"""Stage ``minari_export``: the dataset as Minari datasets, for offline-RL code outside this repository.

Three datasets per seed s of ``seeds`` (each seed's replicate: its own expert's data) under
``data/minari/`` (``MINARI_DATASETS_PATH`` for ``minari.load_dataset``), named in
:func:`dtla.training.outputs.minari_datasets`:

- ``dtla/gotodoor-random-expert-seed<s>-v0``: the training trajectories of GoToDoorRandom
  (``data/dataset/seed_<s>/train.npz``);
- ``dtla/gotodoor-random-prompts-seed<s>-v0``, ``dtla/gotodoor-new-prompts-seed<s>-v0``: the
  prompt demonstrations of every held-out task of each env (``prompts_<env>.npz``).

Each episode holds its T + 1 observations (the 9x9x3 grid, stored raw: Minari's default
JPEG encoding of image-like spaces would be lossy), T actions, rewards, terminations and
truncations; its Minari ``seed`` is the reset seed, and its episode metadata
(``dataset.storage.get_episode_metadata``) the task, as :mod:`dtla.data.trajectories` stores
it: ``door_colours``, ``target_door``, ``task_index`` and the oracle's ``optimal_return``.
``env.reset(seed=seed, options={"task": Task.from_indices(door_colours, target_door)})`` on
``dataset.recover_environment()`` (our registered ``dtla/GoToDoor*-v0``, with
``env.max_steps``) restarts an episode. Minari's default storage, HDF5 (one file per dataset).
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings

import gymnasium as gym
import numpy as np
from tqdm import tqdm

from dtla.atomic import atomic_dir
from dtla.config import load_params
from dtla.data.trajectories import DataError, Trajectory, TrajectoryStore
from dtla.envs import ENV_IDS
from dtla.training import outputs as out
from dtla.stages import run_stage

# Episodes written per Minari call (one progress-bar tick each).
CHUNK = 1000
DESCRIPTIONS = {
    "random-expert": "Greedy PPO-expert trajectories on GoToDoorRandom's training tasks",
    "random-prompts": "Expert demonstrations of GoToDoorRandom's held-out tasks, the one-shot prompts of the evaluation",
    "new-prompts": "Expert demonstrations of GoToDoorNew's evaluation tasks (the unseen pink door), the one-shot "
                   "prompts of the evaluation",
}


def description(kind: str, seed: int) -> str:
    """What a dataset holds, and from which replicate and file."""
    path = out.MINARI_KINDS[kind][1](seed)
    return f"{DESCRIPTIONS[kind]}, by seed {seed}'s expert (Prompt-DTLA reproduction, {path.as_posix()})."


def env_spec(env_name: str, max_steps: int) -> gym.envs.registration.EnvSpec:
    """Our registered env at the data's ``max_steps``: what ``recover_environment()`` makes."""
    spec = gym.spec(ENV_IDS[env_name])
    return dataclasses.replace(spec, kwargs={**spec.kwargs, "max_steps": max_steps})


def episode_buffer(n: int, trajectory: Trajectory, max_steps: int):
    """One trajectory as a Minari episode; an episode ends by success (reward > 0) or at ``max_steps``."""
    from minari.data_collector import EpisodeBuffer

    terminations = np.zeros(trajectory.length, dtype=bool)
    truncations = np.zeros(trajectory.length, dtype=bool)
    if trajectory.rewards[-1] > 0:
        terminations[-1] = True
    elif trajectory.length == max_steps:
        truncations[-1] = True
    else:
        raise DataError(f"trajectory {n} ends after {trajectory.length} < {max_steps} steps without success: "
                        "the dataset was made with another env.max_steps; rerun `dvc repro dataset`")
    return EpisodeBuffer(id=n, seed=trajectory.reset_seed, observations=trajectory.observations,
                         actions=trajectory.actions.astype(np.int64),  # Discrete(6) samples are int64
                         rewards=trajectory.rewards, terminations=terminations, truncations=truncations)


def episode_metadata(trajectory: Trajectory) -> dict:
    """The task and the oracle's optimum, per episode (the reset seed is Minari's own ``seed``)."""
    return {"door_colours": trajectory.door_colours, "target_door": trajectory.target_door,
            "task_index": trajectory.task_index, "optimal_return": trajectory.optimal_return}


def export(dataset_id: str, store: TrajectoryStore, env_name: str, max_steps: int, about: str) -> None:
    """Write one Minari dataset under ``$MINARI_DATASETS_PATH``, ``CHUNK`` episodes at a time."""
    import minari

    dataset = None
    progress = tqdm(total=len(store), desc=dataset_id, unit="episode")
    for start in range(0, len(store), CHUNK):
        indices = range(start, min(start + CHUNK, len(store)))
        buffers = [episode_buffer(n, store.trajectory(n), max_steps) for n in indices]
        if dataset is None:
            with warnings.catch_warnings():
                # No code permalink or e-mail to give: the data is made by this repository's `dvc repro`.
                warnings.filterwarnings("ignore", message=".*(code_permalink|author_email).*")
                spec = env_spec(env_name, max_steps)
                dataset = minari.create_dataset_from_buffers(
                    dataset_id, buffers, env=spec, eval_env=spec, author="dtla (Prompt-DTLA reproduction)",
                    algorithm_name="greedy goal-conditioned PPO expert (stage expert)",
                    description=about, requirements=["dtla"], jpeg_encoding=False)
        else:
            dataset.update_dataset_from_buffer(buffers)
        dataset.storage.update_episode_metadata([episode_metadata(store.trajectory(n)) for n in indices], indices)
        progress.update(len(indices))
    progress.close()


@run_stage
def main() -> None:
    params = load_params()
    max_steps = params.env.max_steps
    sources = {(kind, seed): (out.minari_id(kind, seed), env_name, path(seed))
               for seed in params.seeds for kind, (env_name, path) in out.MINARI_KINDS.items()}
    stores = {dataset_id: TrajectoryStore.load(path) for dataset_id, _, path in sources.values()}  # fail before work
    started = time.perf_counter()
    # Every seed's datasets appear in data/minari together, or not at all.
    with atomic_dir(out.MINARI_DIR) as folder:
        os.environ["MINARI_DATASETS_PATH"] = str(folder.resolve())
        for (kind, seed), (dataset_id, env_name, _) in sources.items():
            export(dataset_id, stores[dataset_id], env_name, max_steps, description(kind, seed))
    counts = ", ".join(f"{dataset_id} {len(store)}" for dataset_id, store in stores.items())
    print(f"minari_export: {time.perf_counter() - started:.0f} s, wrote {out.MINARI_DIR}: {counts} episodes")


if __name__ == "__main__":
    main()
