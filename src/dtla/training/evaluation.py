"""The evaluation protocol of every policy (paper A.2), the same for every method.

- Each env's evaluation tasks (held-out GoToDoorRandom tasks, GoToDoorNew's tasks) are split,
  seeded, into *validation tasks* (:func:`validation_tasks`: the checkpoint episodes, so the
  choice of the best checkpoint, and every recipe choice and pilot) and *test tasks*
  (:func:`test_tasks`: the final and best-checkpoint test episodes, the prompt controls, the
  shift study: every score a claim reads). No selection sees a test task.
- ``eval_checkpoints`` checkpoints spread evenly over training; at each, ``eval_episodes``
  rollouts on the validation tasks of each env, from the *same* start states at every
  checkpoint of every method of a replicate (:func:`evaluation_plan`), all episodes of an env
  stepped together (one policy call per step).
- Replicate s draws every start state from seed streams of its own (:func:`episode_seed`), so
  the intervals over seeds cover the draw of episodes too; every method of replicate s plays
  the same episodes with the same prompts, so methods stay paired within a replicate.
- The best checkpoint's mean return (the paper's protocol, biased upwards: the best of 20
  noisy estimates, measured +0.036 median over the final checkpoint) and the final
  checkpoint's, which is also scored on ``final_eval_episodes`` fresh episodes per env.
- The best checkpoint, chosen per env on the checkpoint episodes (the validation set), is
  kept and scored again on ``final_eval_episodes`` test episodes of its own (another seed
  stream, no reset seed shared with the checkpoint or final episodes): an unbiased score of
  the paper's choice (``best_test_*``).
- Every return also as a fraction of the oracle's optimal return from the same starts.
- Prompt-DTLA's prompt for an episode is a demonstration of its task that never starts at the
  episode's start pose (:func:`away_from_start`: the one rule of every prompt, here, in the
  wrong-prompt control and in every distribution-shift condition).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence, TypeVar

import numpy as np

from dtla.config import Params, replicate_seed, validation_count
from dtla.data.trajectories import TrajectoryStore
from dtla.envs import ENV_NAMES, Task, all_tasks, new_eval_tasks, split_tasks
from dtla.envs.batched import start_state
from dtla.envs.oracle import agent_state
from dtla.training.rollout import BatchPolicy, EpisodeSpec, cycled_specs, run_episodes, score_episodes

# The final checkpoint's returns with the controls' prompts (Prompt-DTLA), as results.csv names them.
CONTROL_METRICS = {"wrong": "final_return_wrong_prompt", "none": "final_return_no_prompt"}
# Seed streams: checkpoint episodes, final episodes, prompt choice, the best checkpoint's test episodes.
CHECKPOINT_STREAM, FINAL_STREAM, PROMPT_STREAM, BEST_TEST_STREAM = 0, 1, 2, 3
# The seed stream of the validation / test split of an env's evaluation tasks.
VALIDATION_STREAM = 7
T = TypeVar("T")


def heldout_tasks(params: Params, env_name: str) -> tuple[Task, ...]:
    """The evaluation tasks of an env: held-out GoToDoorRandom tasks, or GoToDoorNew's prompt tasks."""
    if env_name == "GoToDoorRandom":
        return split_tasks(params.env.heldout_tasks, params.env.split_seed).heldout
    return new_eval_tasks(params.dataset.new_tasks, params.env.split_seed)


def _is_validation(params: Params, env_name: str) -> np.ndarray:
    """(T,) which of :func:`heldout_tasks` are validation tasks: a seeded draw of
    ``validation_count`` of them (``env.validation_fraction``, ``env.validation_seed``)."""
    tasks = heldout_tasks(params, env_name)
    rng = np.random.default_rng([VALIDATION_STREAM, params.env.validation_seed, ENV_NAMES.index(env_name)])
    chosen = np.zeros(len(tasks), dtype=bool)
    chosen[rng.permutation(len(tasks))[:validation_count(len(tasks), params.env.validation_fraction)]] = True
    return chosen


def validation_tasks(params: Params, env_name: str) -> tuple[Task, ...]:
    """The env's validation tasks (in :func:`heldout_tasks`' order): the checkpoint episodes', so
    the best checkpoint's choice, and every recipe choice and pilot; no test task."""
    return tuple(t for t, v in zip(heldout_tasks(params, env_name), _is_validation(params, env_name)) if v)


def test_tasks(params: Params, env_name: str) -> tuple[Task, ...]:
    """The env's test tasks, the rest of :func:`heldout_tasks`: the final and best-checkpoint test
    episodes, the prompt controls and the shift study, whose prompts are these tasks' own."""
    return tuple(t for t, v in zip(heldout_tasks(params, env_name), _is_validation(params, env_name)) if not v)


test_tasks.__test__ = False  # type: ignore[attr-defined]  # a function of the protocol, not a pytest test


def demonstrations_of(env_name: str, store: TrajectoryStore, tasks: Sequence[Task]) -> np.ndarray:
    """The indices of the trajectories of ``store`` (demonstrations of ``env_name``'s tasks,
    ``task_index`` of :func:`all_tasks`) whose task is one of ``tasks``, in their order."""
    index = {task: i for i, task in enumerate(all_tasks(env_name))}
    wanted = np.array([index[task] for task in tasks if task in index], dtype=np.int64)
    return np.flatnonzero(np.isin(store.task_index, wanted))


def test_demonstrations(params: Params, env_name: str, store: TrajectoryStore) -> TrajectoryStore:
    """The trajectories of ``store`` whose task is a test task (:func:`demonstrations_of`)."""
    return store.select(demonstrations_of(env_name, store, test_tasks(params, env_name)))


def episode_seed(params: Params, replicate: int, stream: int) -> int:
    """The seed of one stream of replicate ``replicate``'s evaluation episodes (or prompt choice):
    :func:`~dtla.config.replicate_seed` of ``policies.eval_seed`` and the stream, so each replicate
    meets episodes of its own and every method of a replicate the same ones."""
    return replicate_seed(params.policies.eval_seed * 100 + stream, replicate)


@dataclass(frozen=True)
class EvaluationPlan:
    """Which episodes each env is scored on, at every checkpoint and at the end."""

    checkpoint_specs: dict[str, list[EpisodeSpec]]
    final_specs: dict[str, list[EpisodeSpec]]
    max_steps: int
    checkpoint_steps: list[int]
    # The best checkpoint's test episodes: no reset seed of the checkpoint or final episodes.
    best_test_specs: dict[str, list[EpisodeSpec]]


def start_poses(specs: Sequence[EpisodeSpec]) -> np.ndarray:
    """(E, 3) each episode's start pose, the agent's cell and heading (x, y, heading), as the env's
    reset makes it from the spec's task and seed."""
    starts = [start_state("random" if s.task.env_name == "GoToDoorRandom" else "new", s.task, s.reset_seed)
              for s in specs]
    return np.array([[*cell, heading] for _, cell, heading in starts], dtype=np.int64).reshape(len(specs), 3)


def first_poses(store: TrajectoryStore) -> np.ndarray:
    """(N, 3) where each trajectory of ``store`` starts: its first observation's agent cell and heading."""
    poses = [agent_state(store.observations[store.obs_offsets[n]]) for n in range(len(store))]
    return np.array(poses, dtype=np.int64).reshape(len(store), 3)


def away_from_start(prompt_poses: np.ndarray, episode_pose: np.ndarray) -> np.ndarray:
    """The one pose rule of every prompt (Table 5's evaluation, the wrong-prompt control, every shift
    condition): a prompt never starts at its episode's start pose (agent cell and heading), else it
    is the expert's answer from the episode's own start. (N, 3) poses of the prompts as shown, one
    (3,) episode pose -> (N,) which ones may prompt it."""
    return ~(np.asarray(prompt_poses) == np.asarray(episode_pose)).all(axis=-1)


def assign_prompts(env: str, specs: Sequence[EpisodeSpec], pool: Sequence[T], store: TrajectoryStore,
                   seed: int) -> list[T]:
    """For each episode, one of the pool's demonstrations made for its task (``store.task_index``;
    ``pool[n]`` is trajectory n of ``store`` in any form) that does not start where the episode
    starts (:func:`away_from_start`), chosen at random (seeded by ``seed``, the replicate's prompt
    stream :func:`prompt_seed`, and the number of episodes: the same choice in the stage, the figure
    and ``play``), so a test episode's prompt is a demonstration of its own test task. An episode whose task has no
    such demonstration raises ``ValueError``: the prompt files hold ``dataset.prompts_per_task``
    demonstrations per task from random starts, so only a file that lacks the task can."""
    index = {task: i for i, task in enumerate(all_tasks(env))}
    poses, rng = first_poses(store), np.random.default_rng([PROMPT_STREAM, seed, len(specs)])
    chosen = []
    for spec, pose in zip(specs, start_poses(specs)):
        of_task = store.task_index == index[spec.task]
        if not of_task.any():
            raise ValueError(f"no prompt for task {spec.task} of {env}")
        candidates = np.flatnonzero(of_task & away_from_start(poses, pose))
        if len(candidates) == 0:
            raise ValueError(f"every prompt for task {spec.task} of {env} starts at the episode's start "
                             f"{tuple(pose.tolist())}: a prompt never does")
        chosen.append(pool[int(rng.choice(candidates))])
    return chosen


def checkpoint_steps(train_steps: int, n_checkpoints: int) -> list[int]:
    """``n_checkpoints`` update counts spread evenly over training, the last one at the end."""
    n = min(n_checkpoints, train_steps)
    return sorted({round(train_steps * (k + 1) / n) for k in range(n)})


def unused_seeds(specs: Sequence[EpisodeSpec], used: set[int]) -> list[EpisodeSpec]:
    """``specs`` with each reset seed already in ``used`` (or earlier in ``specs``) moved to the
    next free one: independently drawn streams share a seed with probability ~1e-4, never here."""
    taken, out = set(used), []
    for spec in specs:
        seed = spec.reset_seed
        while seed in taken:
            seed = (seed + 1) % (2**31 - 1)
        taken.add(seed)
        out.append(EpisodeSpec(spec.task, seed))
    return out


def prompt_seed(params: Params, replicate: int) -> int:
    """The seed of replicate ``replicate``'s prompt choice (:func:`assign_prompts`), shared by its methods."""
    return episode_seed(params, replicate, PROMPT_STREAM)


def evaluation_plan(params: Params, train_steps: int, seed: int) -> EvaluationPlan:
    """Replicate ``seed``'s episodes: the checkpoint episodes on the validation tasks, the final and
    the best checkpoint's test episodes on the test tasks, each from a stream of the replicate's."""
    pol = params.policies
    checkpoint = {env: cycled_specs(validation_tasks(params, env), pol.eval_episodes,
                                    episode_seed(params, seed, CHECKPOINT_STREAM))
                  for env in ENV_NAMES}
    final = {env: cycled_specs(test_tasks(params, env), pol.final_eval_episodes, episode_seed(params, seed, FINAL_STREAM))
             for env in ENV_NAMES}
    best_test = {env: unused_seeds(cycled_specs(test_tasks(params, env), pol.final_eval_episodes,
                                                episode_seed(params, seed, BEST_TEST_STREAM)),
                                   {s.reset_seed for s in checkpoint[env] + final[env]})
                 for env in ENV_NAMES}
    return EvaluationPlan(checkpoint_specs=checkpoint, final_specs=final, max_steps=params.env.max_steps,
                          checkpoint_steps=checkpoint_steps(train_steps, pol.eval_checkpoints),
                          best_test_specs=best_test)


def episode_returns(policy: BatchPolicy, specs: list[EpisodeSpec], max_steps: int) -> dict[str, float]:
    """Roll out every spec at once; the mean return, its standard error and the oracle's optimum."""
    scores = score_episodes(run_episodes(policy, specs, batch_size=len(specs), max_steps=max_steps))
    return {"return": scores.return_mean, "return_stderr": scores.return_stderr,
            "optimal_return": scores.optimal_return_mean, "success_rate": scores.success_rate}


@dataclass
class Evaluator:
    """Scores checkpoints as training goes and summarises a run.

    ``make_policy(model, env, specs, prompt)`` builds the policy for one set of episodes
    (``prompt``: ``"right"``, ``"wrong"`` or ``"none"``; only Prompt-DTLA reads it). The last
    model scored is the final checkpoint. Each env's best checkpoint so far is kept as a copy
    (training updates the model in place after a checkpoint), to be scored on the test episodes.
    With ``selection_bonus(model, env)``, a checkpoint's selection score is its return plus that
    (the reading recipe's cue-conflict share, :mod:`dtla.training.reading`); without, its return.
    """

    plan: EvaluationPlan
    make_policy: Callable[[Any, str, list[EpisodeSpec], str], BatchPolicy]
    curve: dict[str, list] = field(default_factory=lambda: {"step": [], **{env: [] for env in ENV_NAMES}})
    optimal: dict[str, float] = field(default_factory=dict)
    last_model: Any = None
    best_models: dict[str, Any] = field(default_factory=dict)
    selection_bonus: Callable[[Any, str], float] | None = None
    selection: dict[str, list] = field(default_factory=lambda: {env: [] for env in ENV_NAMES})

    def __call__(self, step: int, model: Any) -> None:
        self.curve["step"].append(step)
        self.last_model = model
        for env, specs in self.plan.checkpoint_specs.items():
            scores = episode_returns(self.make_policy(model, env, specs, "right"), specs, self.plan.max_steps)
            score = scores["return"] + (self.selection_bonus(model, env) if self.selection_bonus else 0.0)
            if not self.selection[env] or score > max(self.selection[env]):  # the first of equal maxima
                self.best_models[env] = copy.deepcopy(model)
            self.selection[env].append(score)
            self.curve[env].append(scores["return"])
            self.optimal[env] = scores["optimal_return"]

    def summary(self, prompts: tuple[str, ...] = ("right",)) -> dict:
        """Best and final checkpoint per env; the final one on ``final_specs`` with each prompt
        kind, the best one on ``best_test_specs`` with the right prompt."""
        out: dict = {"curve": self.curve, "envs": {}}
        for env, specs in self.plan.final_specs.items():
            returns = np.array(self.curve[env])
            best = int(np.argmax(self.selection[env]))  # the first of equal maxima: the model kept in best_models
            final = {kind: episode_returns(self.make_policy(self.last_model, env, specs, kind), specs,
                                           self.plan.max_steps)
                     for kind in prompts}
            test_specs = self.plan.best_test_specs[env]
            test = episode_returns(self.make_policy(self.best_models[env], env, test_specs, "right"), test_specs,
                                   self.plan.max_steps)
            out["envs"][env] = {
                "best_return": float(returns[best]),
                "best_step": int(self.curve["step"][best]),
                "best_fraction_of_optimal": float(returns[best] / self.optimal[env]),
                "best_test_return": test["return"],
                "best_test_return_stderr": test["return_stderr"],
                "best_test_fraction_of_optimal": test["return"] / test["optimal_return"],
                "final_return": final["right"]["return"],
                "final_return_stderr": final["right"]["return_stderr"],
                "final_success_rate": final["right"]["success_rate"],
                "final_fraction_of_optimal": final["right"]["return"] / final["right"]["optimal_return"],
                **{CONTROL_METRICS[kind]: final[kind]["return"] for kind in prompts if kind != "right"},
            }
        return out
