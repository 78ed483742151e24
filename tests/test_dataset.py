"""The experts and datasets: one replicate per seed, schema, the unlabelled view, no held-out task
among training data, determinism, the expert's bar.

The first test runs the real ``expert`` and ``dataset`` stages end to end under ``dvc repro``
in a throwaway repository with tiny params and three seeds (their experts side by side); the
rest read what it made.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from dtla.config import parse_params, replicate_seed
from dtla.stages import expert as expert_stage
from dtla.data.trajectories import FORMAT_VERSION, DataError, ObservationTrajectories, TrajectoryStore
from dtla.envs import Task, all_tasks, new_eval_tasks, split_tasks
from dtla.envs.oracle import optimal_return

from conftest import make_dvc_repo, run, tiny_params
from stage_runner import run_module

SEEDS = (0, 1, 2)  # tiny_params' seeds

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def built_repo(tmp_path_factory) -> Path:
    repo = make_dvc_repo(tmp_path_factory.mktemp("dataset") / "repo", tiny_params())
    run(["dvc", "repro", "dataset", "tasks_figure"], repo)
    return repo


def md5(path: Path) -> str:
    return hashlib.md5(path.read_bytes()).hexdigest()


def test_repro_makes_every_declared_output(built_repo):
    for seed in SEEDS:
        for path in (f"data/expert/seed_{seed}/model.pt", f"data/dataset/seed_{seed}/train.npz",
                     f"data/dataset/seed_{seed}/prompts_GoToDoorRandom.npz",
                     f"data/dataset/seed_{seed}/prompts_GoToDoorNew.npz",
                     f"reports/expert/seed_{seed}/plots/metrics/charts/episode_return.tsv"):
            assert (built_repo / path).is_file(), path
    for path in ("reports/metrics/expert.json", "reports/metrics/dataset.json", "reports/figures/tasks.png"):
        assert (built_repo / path).is_file(), path
    lock = yaml.safe_load((built_repo / "dvc.lock").read_text())
    assert {"expert", "dataset", "tasks_figure"} <= set(lock["stages"])
    expert = json.loads((built_repo / "reports/metrics/expert.json").read_text())
    assert set(expert) == {f"seed_{seed}" for seed in SEEDS}
    for seed in SEEDS:
        entry = expert[f"seed_{seed}"]
        assert entry["ppo_seed"] == REPLICATE_SEEDS[0][seed]  # tiny_params' expert.seed is 0
        assert entry["attempts"] == 1 and entry["missed_attempts"] == []  # the tiny params set no bar
        for env_name in ("GoToDoorRandom", "GoToDoorNew"):
            assert set(entry[env_name]) >= {"episodes", "success_rate", "return_mean", "optimal_return_mean",
                                            "fraction_of_optimal"}
            assert entry[env_name]["episodes"] == 8
    assert set(json.loads((built_repo / "reports/metrics/dataset.json").read_text())) == set(expert)
    # A second repro with nothing changed runs nothing.
    assert "Running stage" not in run(["dvc", "repro", "dataset"], built_repo).stdout


def test_every_seed_has_its_own_expert_and_data_on_the_same_heldout_tasks(built_repo):
    experts = {md5(built_repo / f"data/expert/seed_{seed}/model.pt") for seed in SEEDS}
    assert len(experts) == len(SEEDS)
    stores = {seed: TrajectoryStore.load(built_repo / f"data/dataset/seed_{seed}/train.npz") for seed in SEEDS}
    assert len({tuple(store.reset_seed.tolist()) for store in stores.values()}) == len(SEEDS)
    for env_name in ("GoToDoorRandom", "GoToDoorNew"):
        prompts = [TrajectoryStore.load(built_repo / f"data/dataset/seed_{seed}/prompts_{env_name}.npz")
                   for seed in SEEDS]
        # One fixed split (env.split_seed): every seed's prompts are of the same tasks.
        assert all(np.array_equal(p.task_index, prompts[0].task_index) for p in prompts)
        assert len({tuple(p.reset_seed.tolist()) for p in prompts}) == len(SEEDS)


# replicate_seed(base, seed) for base, seed in 0..2, written out: SeedSequence([base, seed])'s first
# 32-bit word, halved to 31 bits (numpy pins SeedSequence's output across releases). [0, 0]'s word is
# 2968811710 > 2**31 - 1, so without the halving it would not be a valid expert.seed.
REPLICATE_SEEDS = {
    0: (1484405855, 1982462498, 1570558271),
    1: (917752063, 594516694, 798405205),
    2: (1417063493, 153813223, 670013422),
}


def test_replicate_seeds_are_the_written_values_distinct_and_do_not_shift_with_the_base():
    seeds = {(base, seed): replicate_seed(base, seed) for base in range(3) for seed in range(3)}
    assert seeds == {(base, seed): value for base, values in REPLICATE_SEEDS.items() for seed, value in enumerate(values)}
    assert len(set(seeds.values())) == 9  # base + seed would give (0, 1) and (1, 0) one seed
    assert all(0 <= value <= 2**31 - 1 for value in seeds.values())  # a valid expert.seed / dataset.seed
    assert replicate_seed(1234, 7) == 1068762652  # a base far from the grid's


def test_an_expert_below_the_bar_stops_the_stage_and_writes_nothing(tmp_path):
    """The tiny expert (8 PPO updates) is far below success 0.99: the stage refuses it, naming
    the seed, the env and the numbers, and writes no model and no metrics."""
    params = tiny_params({"seeds": [0, 1], "expert": {"min_success_rate": 0.99, "min_fraction_of_optimal": 0.97,
                                                      "max_attempts": 2}})
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    result = run_module(["dtla.stages.expert"], tmp_path)
    assert result.returncode == 2, result.stderr
    message = result.stderr.strip().splitlines()[-1]
    assert message.startswith("error: expert below the bar on 8 held-out episodes per env after "
                              "expert.max_attempts = 2 PPO runs per seed: ")
    for seed in (0, 1):
        assert f"seed {seed}'s expert on GoToDoorRandom: success_rate 0." in message
    assert "< expert.min_success_rate 0.99" in message
    assert not (tmp_path / "data").exists()
    assert not (tmp_path / "reports/metrics/expert.json").exists()


def test_schema_and_grouping(built_repo):
    params = parse_params(tiny_params())
    store = TrajectoryStore.load(built_repo / "data/dataset/seed_0/train.npz")
    per_task = params.dataset.trajectories_per_task
    assert len(store) == params.dataset.n_trajectories == 48
    assert store.observations.shape == (store.lengths.sum() + len(store), 9, 9, 3)
    assert store.observations.dtype == np.uint8 and store.actions.dtype == np.int8
    assert len(store.actions) == len(store.rewards) == store.lengths.sum()
    # Grouped by task: trajectories_per_task in a row share a task, from different starts.
    tasks = store.task_index.reshape(-1, per_task)
    assert (tasks == tasks[:, :1]).all() and len(np.unique(tasks[:, 0])) == len(tasks)
    for n in range(len(store)):
        trajectory = store.trajectory(n)
        task = all_tasks("GoToDoorRandom")[trajectory.task_index]
        assert task == Task.from_indices(trajectory.door_colours, trajectory.target_door)
        assert trajectory.optimal_return == pytest.approx(optimal_return(trajectory.observations[0], task.target_door))
        # A reward only on the last step, when the episode succeeded.
        assert (trajectory.rewards[:-1] == 0).all()


def test_no_heldout_task_among_training_trajectories(built_repo):
    params = parse_params(tiny_params())
    split = split_tasks(params.env.heldout_tasks, params.env.split_seed)
    heldout = {all_tasks("GoToDoorRandom").index(task) for task in split.heldout}
    store = TrajectoryStore.load(built_repo / "data/dataset/seed_0/train.npz")
    assert not heldout & set(store.task_index.tolist())
    prompts = TrajectoryStore.load(built_repo / "data/dataset/seed_0/prompts_GoToDoorRandom.npz")
    assert set(prompts.task_index.tolist()) == heldout
    new = TrajectoryStore.load(built_repo / "data/dataset/seed_0/prompts_GoToDoorNew.npz")
    new_tasks = {all_tasks("GoToDoorNew").index(t) for t in new_eval_tasks(params.dataset.new_tasks, 0)}
    assert set(new.task_index.tolist()) == new_tasks
    assert (new.door_colours[np.arange(len(new)), new.target_door] == 7).all()  # pink target
    assert not (store.door_colours == 7).any() and not (store.observations[..., 1] == 7).any()


def test_unlabelled_view_holds_no_actions(built_repo):
    view = TrajectoryStore.load(built_repo / "data/dataset/seed_0/train.npz").observations_only()
    assert isinstance(view, ObservationTrajectories)
    for forbidden in ("actions", "rewards", "optimal_return"):
        assert not hasattr(view, forbidden)
    first, second = view.transition_indices()
    assert len(first) == view.lengths.sum() and (second == first + 1).all()
    assert view.trajectory_observations(0).shape == (view.lengths[0] + 1, 9, 9, 3)


def test_rerun_gives_identical_bytes(built_repo):
    files = [*(f"data/expert/seed_{s}/model.pt" for s in SEEDS), *(f"data/dataset/seed_{s}/train.npz" for s in SEEDS),
             "reports/metrics/dataset.json"]
    before = {name: md5(built_repo / name) for name in files}
    run(["dvc", "repro", "--force", "dataset"], built_repo)
    assert {name: md5(built_repo / name) for name in files} == before


def test_loader_refuses_bad_files(tmp_path, built_repo):
    with pytest.raises(DataError, match="missing"):
        TrajectoryStore.load(tmp_path / "absent.npz")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes((built_repo / "data/dataset/seed_0/train.npz").read_bytes()[:5000])
    with pytest.raises(DataError, match="truncated or corrupt"):
        TrajectoryStore.load(truncated)
    store = TrajectoryStore.load(built_repo / "data/dataset/seed_0/train.npz")
    stale = tmp_path / "stale.npz"
    np.savez(stale, **{**store._arrays(), "format_version": np.int64(FORMAT_VERSION + 1)})
    with pytest.raises(DataError, match="format version"):
        TrajectoryStore.load(stale)


def test_ten_thousand_trajectories_load_fast(tmp_path):
    # The default size (10k trajectories, ~71k transitions) built from one repeated trajectory.
    rng = np.random.default_rng(0)
    lengths = np.full(10_000, 7, dtype=np.int32)
    store = TrajectoryStore(
        observations=rng.integers(0, 11, size=(80_000, 9, 9, 3), dtype=np.uint8),
        actions=np.zeros(70_000, np.int8), rewards=np.zeros(70_000, np.float32), lengths=lengths,
        door_colours=np.zeros((10_000, 4), np.int8), target_door=np.zeros(10_000, np.int8),
        task_index=np.zeros(10_000, np.int32), optimal_return=np.zeros(10_000, np.float32),
        reset_seed=np.arange(10_000, dtype=np.int64),
    )
    store.save(tmp_path / "big.npz")
    started = time.perf_counter()
    loaded = TrajectoryStore.load(tmp_path / "big.npz")
    assert time.perf_counter() - started < 2.0
    assert np.array_equal(loaded.observations, store.observations)


def test_an_expert_retries_from_its_own_seed_until_it_clears_the_bar():
    # A seed's first PPO seed is its replicate seed (an expert that clears the bar at once is the
    # one it always had: 1484405855 is seed 0's at expert.seed 0); a retry draws another, distinct
    # per seed and attempt.
    assert expert_stage.attempt_seed(0, 0, 0) == replicate_seed(0, 0) == 1484405855
    retries = {expert_stage.attempt_seed(0, seed, attempt) for seed in range(8) for attempt in range(1, 6)}
    assert len(retries) == 40 and not retries & {replicate_seed(0, seed) for seed in range(8)}

    def trained(returns):
        def train(attempt):
            return expert_stage.SeedExpert(3, 100 + attempt, {}, {"GoToDoorNew": {"fraction_of_optimal": returns[attempt]}}, 1.0)
        return train

    def misses(expert):
        return ["short"] if expert.metrics["GoToDoorNew"]["fraction_of_optimal"] < 0.97 else []

    kept = expert_stage.first_at_bar(trained([0.54, 0.96, 0.98, 0.99]), misses, max_attempts=6)
    assert kept.ppo_seed == 102 and [miss["ppo_seed"] for miss in kept.missed_attempts] == [100, 101]
    assert kept.missed_attempts[1]["GoToDoorNew"] == {"fraction_of_optimal": 0.96}
    entry = expert_stage.record(kept)
    assert entry["ppo_seed"] == 102 and entry["attempts"] == 3 and entry["GoToDoorNew"] == {"fraction_of_optimal": 0.98}
    assert [miss["ppo_seed"] for miss in entry["missed_attempts"]] == [100, 101]
    first = expert_stage.first_at_bar(trained([0.98]), misses, max_attempts=6)
    assert first.ppo_seed == 100 and first.missed_attempts == [] and expert_stage.record(first)["attempts"] == 1
    # Every attempt short: the last one comes back, with its misses for the stage to name.
    last = expert_stage.first_at_bar(trained([0.50, 0.60, 0.70]), misses, max_attempts=3)
    assert last.ppo_seed == 102 and len(last.missed_attempts) == 2 and misses(last) == ["short"]
