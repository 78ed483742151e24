"""Stage ``minari_export``: the dataset as Minari datasets, read back with Minari itself.

One tiny `dvc repro minari_export` with two seeds (each seed's expert and dataset, the export);
every exported dataset of every seed loads with ``minari.load_dataset`` and holds exactly the
arrays and tasks of its seed's ``data/dataset/seed_<s>/*.npz``; ``recover_environment()`` makes our registered env, in which an
episode's reset seed and task replay its observations and rewards.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from conftest import make_dvc_repo, run, tiny_params

pytestmark = pytest.mark.slow

minari = pytest.importorskip("minari")

from dtla.data.trajectories import TrajectoryStore  # noqa: E402
from dtla.envs import ENV_IDS, Task  # noqa: E402
from dtla.envs.gotodoor import GoToDoorEnv  # noqa: E402
from dtla.training import outputs as out  # noqa: E402

SEEDS = [0, 1]
DATASETS = out.minari_datasets(SEEDS)


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    repo = make_dvc_repo(tmp_path_factory.mktemp("minari") / "repo", tiny_params({"seeds": SEEDS}))
    run(["dvc", "repro", "minari_export"], repo)
    return repo


@pytest.fixture
def datasets_path(built, monkeypatch) -> Path:
    path = built / out.MINARI_DIR
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(path))
    return path


def load(built: Path, dataset_id: str):
    path, env_name = DATASETS[dataset_id]
    return minari.load_dataset(dataset_id), TrajectoryStore.load(built / path), env_name


def test_the_stage_writes_three_datasets_per_seed(built, datasets_path):
    assert set(minari.list_local_datasets()) == set(DATASETS) == {
        f"dtla/gotodoor-{kind}-seed{seed}-v0" for kind in ("random-expert", "random-prompts", "new-prompts")
        for seed in SEEDS}
    assert DATASETS["dtla/gotodoor-new-prompts-seed1-v0"] == (Path("data/dataset/seed_1/prompts_GoToDoorNew.npz"),
                                                               "GoToDoorNew")
    assert "seed 1's expert" in minari.load_dataset("dtla/gotodoor-random-expert-seed1-v0").storage.metadata["description"]
    assert not list((built / "data").glob(".minari*"))  # the temporary folder was renamed away


@pytest.mark.parametrize("dataset_id", list(DATASETS))
def test_every_array_and_task_round_trips(built, datasets_path, dataset_id):
    dataset, store, _ = load(built, dataset_id)
    assert len(dataset) == len(store) and dataset.total_steps == int(store.lengths.sum())
    metadata = list(dataset.storage.get_episode_metadata(range(len(store))))
    for n, episode in enumerate(dataset.iterate_episodes()):
        expected = store.trajectory(n)
        np.testing.assert_array_equal(episode.observations, expected.observations)  # (T + 1, 9, 9, 3), lossless
        assert episode.observations.dtype == np.uint8
        np.testing.assert_array_equal(episode.actions, expected.actions)
        np.testing.assert_array_equal(episode.rewards, expected.rewards)
        # One terminal step: success (a positive reward) terminates, the step limit truncates.
        success = expected.rewards[-1] > 0
        assert episode.terminations.tolist() == [False] * (expected.length - 1) + [success]
        assert episode.truncations.tolist() == [False] * (expected.length - 1) + [not success]
        meta = metadata[n]
        assert meta["seed"] == expected.reset_seed
        np.testing.assert_array_equal(meta["door_colours"], expected.door_colours)
        assert (meta["target_door"], meta["task_index"]) == (expected.target_door, expected.task_index)
        assert meta["optimal_return"] == pytest.approx(expected.optimal_return)


@pytest.mark.parametrize("dataset_id", list(DATASETS))
def test_recover_environment_makes_our_env_and_replays_an_episode(built, datasets_path, dataset_id):
    dataset, store, env_name = load(built, dataset_id)
    env = dataset.recover_environment()
    assert env.spec.id == ENV_IDS[env_name]
    assert isinstance(env.unwrapped, GoToDoorEnv) and env.unwrapped.max_steps == 30
    metadata = list(dataset.storage.get_episode_metadata(range(3)))
    for n, meta in enumerate(metadata):
        episode = dataset[n]
        task = Task.from_indices(meta["door_colours"], meta["target_door"])
        assert task.env_name == env_name
        obs, _ = env.reset(seed=int(meta["seed"]), options={"task": task})
        np.testing.assert_array_equal(obs, episode.observations[0])
        for t, action in enumerate(episode.actions):
            obs, reward, terminated, truncated, _ = env.step(int(action))
            np.testing.assert_array_equal(obs, episode.observations[t + 1])
            assert (reward, terminated, truncated) == pytest.approx(
                (episode.rewards[t], episode.terminations[t], episode.truncations[t]))
    env.close()
