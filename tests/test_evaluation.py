"""The evaluation protocol: the validation / test split of the evaluation tasks, the best checkpoint
chosen on the checkpoint episodes (validation tasks only) and scored, unbiased, on test episodes of
its own, each replicate's own episodes; the small pieces the stages rely on."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from dtla.config import Params
from dtla.envs import ENV_NAMES, Task
from dtla.stages.policy_stage import SeedResult, result_rows
from dtla.training import evaluation
from dtla.training.evaluation import (
    Evaluator, evaluation_plan, heldout_tasks, prompt_seed, test_tasks, unused_seeds, validation_tasks,
)
from dtla.training.outputs import DEFAULT
from dtla.training.rollout import EpisodeSpec

PARAMS = Params()  # 50 checkpoint episodes, 500 final ones, eval seed 0


def seeds_of(specs: list[EpisodeSpec]) -> set[int]:
    return {s.reset_seed for s in specs}


def test_validation_and_test_tasks_split_the_evaluation_tasks():
    """Disjoint, together every evaluation task; a quarter validation (190 x 0.25 -> 48, 480 x 0.25 ->
    120, rounded half up); another validation seed, another split."""
    for env, n_validation in (("GoToDoorRandom", 48), ("GoToDoorNew", 120)):
        validation, test = validation_tasks(PARAMS, env), test_tasks(PARAMS, env)
        assert len(validation) == n_validation and len(set(validation)) == n_validation
        assert not set(validation) & set(test)
        assert set(validation) | set(test) == set(heldout_tasks(PARAMS, env))
        assert len(validation) + len(test) == len(heldout_tasks(PARAMS, env))
        other = PARAMS.model_copy(update={"env": PARAMS.env.model_copy(update={"validation_seed": 1})})
        assert set(validation_tasks(other, env)) != set(validation)


def test_selection_reads_validation_episodes_and_every_score_test_ones():
    plan = evaluation_plan(PARAMS, 6000, seed=0)
    for env in ENV_NAMES:
        validation, test = set(validation_tasks(PARAMS, env)), set(test_tasks(PARAMS, env))
        assert {s.task for s in plan.checkpoint_specs[env]} <= validation
        assert {s.task for s in plan.final_specs[env]} == test  # 500 episodes cycle every test task
        assert {s.task for s in plan.best_test_specs[env]} == test


def test_the_test_episodes_are_new_starts_of_the_test_tasks():
    plan = evaluation_plan(PARAMS, 6000, seed=0)
    for env in ENV_NAMES:
        test = plan.best_test_specs[env]
        assert len(test) == len(seeds_of(test)) == PARAMS.policies.final_eval_episodes
        assert not seeds_of(test) & seeds_of(plan.checkpoint_specs[env])
        assert not seeds_of(test) & seeds_of(plan.final_specs[env])
    # Another eval seed, other test episodes.
    other = evaluation_plan(PARAMS.model_copy(update={"policies": PARAMS.policies.model_copy(
        update={"eval_seed": 1})}), 6000, seed=0)
    assert not seeds_of(other.best_test_specs["GoToDoorNew"]) & seeds_of(plan.best_test_specs["GoToDoorNew"])


def test_each_replicate_has_episodes_of_its_own_that_its_methods_share():
    """Replicates 0 and 1 meet other start states in every stream; two methods of replicate 1
    (their budgets differ: only the checkpoint steps do) play the same episodes and prompts."""
    zero, one = evaluation_plan(PARAMS, 6000, seed=0), evaluation_plan(PARAMS, 6000, seed=1)
    for env in ENV_NAMES:
        for specs in ("checkpoint_specs", "final_specs", "best_test_specs"):
            assert not seeds_of(getattr(zero, specs)[env]) & seeds_of(getattr(one, specs)[env]), (env, specs)
    bc, prompt_dtla = evaluation_plan(PARAMS, 1500, seed=1), evaluation_plan(PARAMS, 4500, seed=1)
    assert (bc.checkpoint_specs, bc.final_specs, bc.best_test_specs) == (
        prompt_dtla.checkpoint_specs, prompt_dtla.final_specs, prompt_dtla.best_test_specs)
    assert bc.checkpoint_steps != prompt_dtla.checkpoint_steps
    assert prompt_seed(PARAMS, 0) != prompt_seed(PARAMS, 1)
    # The shift study's episodes and prompt draws too: each replicate's own, every model's the same.
    from dtla.stages.prompt_shift import prompt_rng, shift_specs

    for env in ENV_NAMES:
        assert not seeds_of(shift_specs(PARAMS, env, 0)) & seeds_of(shift_specs(PARAMS, env, 1))
        assert shift_specs(PARAMS, env, 1) == shift_specs(PARAMS, env, 1)
        draws = [prompt_rng(PARAMS, env, "same_wall", seed).integers(2**31) for seed in (0, 1, 1)]
        assert draws[0] != draws[1] == draws[2]


def test_the_stages_evaluate_each_seed_on_its_own_episodes(monkeypatch):
    """The policy stages ask for replicate s's plan for seed s: the MLP stages through
    ``MLPStage.plan``, and its checkpoints are those of the stage's budget."""
    from dtla.stages.policy_stage import MLPStage

    stage = MLPStage(PARAMS, 100, None, DEFAULT, {}, "cpu", 600)
    assert stage.plan(2) == evaluation_plan(PARAMS, 600, seed=2)
    assert stage.plan(2).final_specs != stage.plan(0).final_specs


def test_a_reset_seed_already_used_moves_to_the_next_free_one():
    task = Task(("red", "green", "blue", "yellow"), 0)
    specs = [EpisodeSpec(task, s) for s in (5, 6, 5, 9)]
    assert [s.reset_seed for s in unused_seeds(specs, {6, 7})] == [5, 8, 9, 10]  # by hand


@dataclass
class Model:
    """A stand-in for a network that training updates in place: its quality is its checkpoint."""

    step: int = 0


# The checkpoint episodes' return at each checkpoint (steps 1-5): a tie at the maximum (0.6 at
# steps 2 and 4) on GoToDoorRandom, the best at the end on GoToDoorNew.
CURVE = {"GoToDoorRandom": [0.2, 0.6, 0.5, 0.6, 0.4], "GoToDoorNew": [0.1, 0.2, 0.3, 0.4, 0.5]}
OPTIMAL = 0.8


def test_the_best_checkpoint_is_kept_and_scored_on_the_test_episodes(monkeypatch):
    plan = evaluation_plan(PARAMS, 5, seed=0)
    assert plan.checkpoint_steps == [1, 2, 3, 4, 5]
    scored = []

    def episode_returns(policy, specs, max_steps):
        model, env, prompt = policy
        episodes = ("checkpoint" if specs is plan.checkpoint_specs[env] else "final" if specs is plan.final_specs[env]
                    else "test" if specs is plan.best_test_specs[env] else "other")
        scored.append((env, episodes, model.step, prompt))
        # The checkpoint episodes give the curve; the test episodes 0.05 less at every checkpoint
        # (the selection bias the test episodes take away); the final episodes 0.01 less.
        value = CURVE[env][model.step - 1] - {"checkpoint": 0.0, "test": 0.05, "final": 0.01}[episodes]
        return {"return": value, "return_stderr": 0.01, "optimal_return": OPTIMAL, "success_rate": 1.0}

    monkeypatch.setattr(evaluation, "episode_returns", episode_returns)
    evaluator = Evaluator(plan, lambda model, env, specs, prompt: (model, env, prompt))
    model = Model()
    for step in plan.checkpoint_steps:
        model.step = step  # "training" moves the one model on
        evaluator(step, model)
    # Everything the choice of the best checkpoint read: checkpoint episodes, of validation tasks only.
    assert {episodes for _, episodes, _, _ in scored} == {"checkpoint"}
    for env in ENV_NAMES:
        assert {s.task for s in plan.checkpoint_specs[env]} <= set(validation_tasks(PARAMS, env))
    summary = evaluator.summary()["envs"]
    random, new = summary["GoToDoorRandom"], summary["GoToDoorNew"]
    # GoToDoorRandom: the first of the equal maxima (step 2), kept as it was then (the model moved on to step 5).
    assert random["best_step"] == 2 and random["best_return"] == 0.6
    assert random["best_test_return"] == pytest.approx(0.55)
    assert random["best_test_fraction_of_optimal"] == pytest.approx(0.55 / 0.8)
    assert random["final_return"] == pytest.approx(0.39)  # the final checkpoint, 0.4 - 0.01
    # GoToDoorNew: the best is the final checkpoint, still scored on the test episodes (not the final ones).
    assert new["best_step"] == 5 and new["best_test_return"] == pytest.approx(0.45)
    assert new["final_return"] == pytest.approx(0.49)
    tests = [(env, step, prompt) for env, episodes, step, prompt in scored if episodes == "test"]
    assert sorted(tests) == [("GoToDoorNew", 5, "right"), ("GoToDoorRandom", 2, "right")]
    assert "other" not in {episodes for _, episodes, _, _ in scored}
    # Both new metrics become results.csv rows, beside the paper's best_return.
    result = SeedResult(0, "bc", {}, {}, {}, {None: evaluator.summary()})
    rows = {(r["env"], r["metric"]): r["value"] for r in result_rows("bc", 100, result, DEFAULT)}
    assert rows[("GoToDoorRandom", "best_test_return")] == pytest.approx(0.55)
    assert rows[("GoToDoorNew", "best_test_fraction_of_optimal")] == pytest.approx(0.45 / 0.8)
    assert rows[("GoToDoorRandom", "best_return")] == 0.6


def test_the_test_episodes_give_a_real_rollout_score():
    """The plan's test episodes run end to end: a policy that never moves scores 0 on them."""

    class Spin:
        def reset(self, episode_ids: np.ndarray) -> None:
            pass

        def act(self, observations: np.ndarray) -> np.ndarray:
            return np.ones(len(observations), dtype=np.int64)  # turn clockwise, forever

    plan = evaluation_plan(PARAMS.model_copy(update={"policies": PARAMS.policies.model_copy(
        update={"eval_episodes": 4, "final_eval_episodes": 6})}), 2, seed=0)
    evaluator = Evaluator(plan, lambda model, env, specs, prompt: Spin())
    for step in plan.checkpoint_steps:
        evaluator(step, Model(step))
    for env, scores in evaluator.summary()["envs"].items():
        assert scores["best_test_return"] == 0.0 and scores["best_step"] == 1, env


def test_the_expert_is_scored_on_the_new_tasks_the_params_name(monkeypatch):
    """``dataset.new_tasks`` GoToDoorNew tasks, as the policies' evaluation (not a fixed 480)."""
    from dtla.stages import expert
    from dtla.training.rollout import OraclePolicy

    seen = {}

    def cycled_specs(tasks, n_episodes, seed):
        seen[tasks[0].env_name] = tuple(tasks)
        return [EpisodeSpec(task, seed + i) for i, task in enumerate(tasks[:2])]

    monkeypatch.setattr(expert, "cycled_specs", cycled_specs)
    params = PARAMS.model_copy(update={"dataset": PARAMS.dataset.model_copy(update={"new_tasks": 7})})
    metrics = expert.evaluate(OraclePolicy(), params)
    assert seen["GoToDoorNew"] == heldout_tasks(params, "GoToDoorNew") and len(seen["GoToDoorNew"]) == 7
    assert seen["GoToDoorRandom"] == heldout_tasks(params, "GoToDoorRandom")
    assert metrics["GoToDoorNew"]["success_rate"] == 1.0  # the oracle


def test_test_episodes_are_prompted_by_test_tasks_demonstrations_only():
    """A prompt pool of every evaluation task (as the prompt files hold them): the final episodes'
    prompts, and the pool the shift study draws from, are the test tasks' demonstrations; the
    shift episodes are of test tasks too."""
    from dtla.data.trajectories import TrajectoryStore
    from dtla.envs import all_tasks
    from dtla.stages.prompt_shift import shift_specs
    from dtla.training.evaluation import assign_prompts, test_demonstrations
    from dtla.training.rollout import OraclePolicy, episode_specs, run_episodes

    params = PARAMS.model_copy(update={
        "env": PARAMS.env.model_copy(update={"heldout_tasks": 12}),
        "dataset": PARAMS.dataset.model_copy(update={"new_tasks": 8}),
        "policies": PARAMS.policies.model_copy(update={"final_eval_episodes": 40}),
        "prompt_shift": PARAMS.prompt_shift.model_copy(update={"episodes": 30})})
    plan = evaluation_plan(params, 1, seed=3)
    for env in ENV_NAMES:
        store = TrajectoryStore.from_trajectories(run_episodes(OraclePolicy(), episode_specs(
            heldout_tasks(params, env), 3, seed=5)))
        index = {task: i for i, task in enumerate(all_tasks(env))}
        test = {index[task] for task in test_tasks(params, env)}
        assert 0 < len(test) < len(set(store.task_index.tolist()))  # validation tasks' demonstrations are there too
        chosen = assign_prompts(env, plan.final_specs[env], list(range(len(store))), store, prompt_seed(params, 3))
        assert {int(store.task_index[k]) for k in chosen} <= test
        shown = test_demonstrations(params, env, store)
        assert set(shown.task_index.tolist()) == test and len(shown) == 3 * len(test)
        assert {s.task for s in shift_specs(params, env, 3)} <= set(test_tasks(params, env))
