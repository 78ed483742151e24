"""The evaluation protocol of every policy (paper A.2), the same for every method.

- ``eval_checkpoints`` checkpoints spread evenly over training; at each, ``eval_episodes``
  rollouts on held-out GoToDoorRandom tasks and on GoToDoorNew, from the *same* start states
  at every checkpoint of every method (:func:`evaluation_plan`), all episodes of an env
  stepped together (one policy call per step).
- The best checkpoint's mean return (the paper's protocol, biased upwards: the best of 20
  noisy estimates) and the final checkpoint's, which is also scored on
  ``final_eval_episodes`` fresh episodes per env: the unbiased number.
- Every return also as a fraction of the oracle's optimal return from the same starts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence, TypeVar

import numpy as np

from dtla.config import Params
from dtla.envs import ENV_NAMES, Task, all_tasks, new_eval_tasks, split_tasks
from dtla.training.rollout import BatchPolicy, EpisodeSpec, cycled_specs, run_episodes, score_episodes

# The final checkpoint's returns with the controls' prompts (Prompt-DTLA), as results.csv names them.
CONTROL_METRICS = {"wrong": "final_return_wrong_prompt", "none": "final_return_no_prompt"}
# Seed streams: checkpoint episodes, final episodes, prompt choice.
CHECKPOINT_STREAM, FINAL_STREAM, PROMPT_STREAM = 0, 1, 2
T = TypeVar("T")


def heldout_tasks(params: Params, env_name: str) -> tuple[Task, ...]:
    """The evaluation tasks of an env: held-out GoToDoorRandom tasks, or GoToDoorNew's prompt tasks."""
    if env_name == "GoToDoorRandom":
        return split_tasks(params.env.heldout_tasks, params.env.split_seed).heldout
    return new_eval_tasks(params.dataset.new_tasks, params.env.split_seed)


@dataclass(frozen=True)
class EvaluationPlan:
    """Which episodes each env is scored on, at every checkpoint and at the end."""

    checkpoint_specs: dict[str, list[EpisodeSpec]]
    final_specs: dict[str, list[EpisodeSpec]]
    max_steps: int
    checkpoint_steps: list[int]


def assign_prompts(env: str, specs: Sequence[EpisodeSpec], pool: Sequence[T], pool_tasks: np.ndarray, seed: int) -> list[T]:
    """For each episode, one of the pool's demonstrations made for its task, chosen at random
    (seeded by ``seed`` and the number of episodes: the same choice in the stage, the figure and ``play``)."""
    index = {task: i for i, task in enumerate(all_tasks(env))}
    rng = np.random.default_rng([PROMPT_STREAM, seed, len(specs)])
    chosen = []
    for spec in specs:
        candidates = np.flatnonzero(pool_tasks == index[spec.task])
        if len(candidates) == 0:
            raise ValueError(f"no prompt for task {spec.task} of {env}")
        chosen.append(pool[int(rng.choice(candidates))])
    return chosen


def checkpoint_steps(train_steps: int, n_checkpoints: int) -> list[int]:
    """``n_checkpoints`` update counts spread evenly over training, the last one at the end."""
    n = min(n_checkpoints, train_steps)
    return sorted({round(train_steps * (k + 1) / n) for k in range(n)})


def evaluation_plan(params: Params, train_steps: int) -> EvaluationPlan:
    pol = params.policies
    seed = pol.eval_seed * 100
    return EvaluationPlan(
        checkpoint_specs={env: cycled_specs(heldout_tasks(params, env), pol.eval_episodes, seed + CHECKPOINT_STREAM)
                          for env in ENV_NAMES},
        final_specs={env: cycled_specs(heldout_tasks(params, env), pol.final_eval_episodes, seed + FINAL_STREAM)
                     for env in ENV_NAMES},
        max_steps=params.env.max_steps,
        checkpoint_steps=checkpoint_steps(train_steps, pol.eval_checkpoints),
    )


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
    model scored is the final checkpoint.
    """

    plan: EvaluationPlan
    make_policy: Callable[[Any, str, list[EpisodeSpec], str], BatchPolicy]
    curve: dict[str, list] = field(default_factory=lambda: {"step": [], **{env: [] for env in ENV_NAMES}})
    optimal: dict[str, float] = field(default_factory=dict)
    last_model: Any = None

    def __call__(self, step: int, model: Any) -> None:
        self.curve["step"].append(step)
        self.last_model = model
        for env, specs in self.plan.checkpoint_specs.items():
            scores = episode_returns(self.make_policy(model, env, specs, "right"), specs, self.plan.max_steps)
            self.curve[env].append(scores["return"])
            self.optimal[env] = scores["optimal_return"]

    def summary(self, prompts: tuple[str, ...] = ("right",)) -> dict:
        """Best and final checkpoint per env; the final one on ``final_specs`` with each prompt kind."""
        out: dict = {"curve": self.curve, "envs": {}}
        for env, specs in self.plan.final_specs.items():
            returns = np.array(self.curve[env])
            best = int(returns.argmax())  # the first of equal maxima
            final = {kind: episode_returns(self.make_policy(self.last_model, env, specs, kind), specs,
                                           self.plan.max_steps)
                     for kind in prompts}
            out["envs"][env] = {
                "best_return": float(returns[best]),
                "best_step": int(self.curve["step"][best]),
                "best_fraction_of_optimal": float(returns[best] / self.optimal[env]),
                "final_return": final["right"]["return"],
                "final_return_stderr": final["right"]["return_stderr"],
                "final_success_rate": final["right"]["success_rate"],
                "final_fraction_of_optimal": final["right"]["return"] / final["right"]["optimal_return"],
                **{CONTROL_METRICS[kind]: final[kind]["return"] for kind in prompts if kind != "right"},
            }
        return out
