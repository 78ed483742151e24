"""Batched rollouts: many episodes stepped side by side, one policy call per step.

Used to collect the expert dataset and to evaluate every policy (paper A.2: 50 rollouts
per evaluation, on held-out tasks). Each episode is given by an :class:`EpisodeSpec` (task
and reset seed), so the same specs give the same start states for every method, and the
oracle's optimal return from each start state is recorded beside the achieved return.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from dtla.data.trajectories import Trajectory
from dtla.envs import N_ACTIONS, Task, all_tasks
from dtla.envs.batched import BatchedGoToDoor
from dtla.envs.oracle import optimal_return


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode to run: which task, reset with which seed."""

    task: Task
    reset_seed: int


class BatchPolicy(Protocol):
    """A learned policy acting on a batch of episodes at once. It never sees the task.

    ``reset`` gets the batch's positions in the list of episode specs (so a prompted policy
    can look up the prompt assigned to each episode beforehand), never the specs themselves.
    """

    def reset(self, episode_ids: np.ndarray) -> None:
        """Called at the start of each batch of episodes (stateful policies clear history)."""

    def act(self, observations: np.ndarray) -> np.ndarray:
        """(B, 9, 9, 3) uint8 observations -> (B,) actions."""


class GoalConditionedPolicy:
    """The oracle-conditioned policies (the BFS oracle, the PPO expert): the only ones that
    :func:`run_episodes` hands each episode's target door. A learned policy is not one of these,
    so it has no way to receive the answer."""

    def reset(self, episode_ids: np.ndarray) -> None:
        pass

    def act(self, observations: np.ndarray, target_doors: np.ndarray) -> np.ndarray:
        raise NotImplementedError


def episode_specs(tasks: Sequence[Task], episodes_per_task: int, seed: int) -> list[EpisodeSpec]:
    """``episodes_per_task`` episodes of each task, in task order, with distinct seeded resets."""
    rng = np.random.default_rng(seed)
    seeds = rng.choice(2**31 - 1, size=len(tasks) * episodes_per_task, replace=False)
    return [
        EpisodeSpec(task, int(seeds[i * episodes_per_task + k]))
        for i, task in enumerate(tasks)
        for k in range(episodes_per_task)
    ]


def cycled_specs(tasks: Sequence[Task], n_episodes: int, seed: int) -> list[EpisodeSpec]:
    """``n_episodes`` episodes cycling through ``tasks`` (each task used evenly), seeded resets."""
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    rng = np.random.default_rng(seed)
    seeds = rng.choice(2**31 - 1, size=n_episodes, replace=False)
    order = rng.permutation(len(tasks))
    return [EpisodeSpec(tasks[order[i % len(tasks)]], int(seeds[i])) for i in range(n_episodes)]


def run_episodes(
    policy: BatchPolicy | GoalConditionedPolicy,
    specs: Sequence[EpisodeSpec],
    batch_size: int = 256,
    max_steps: int = 30,
    progress: bool = False,
) -> list[Trajectory]:
    """Run every spec to its end with ``policy``, ``batch_size`` episodes at a time."""
    if not specs:
        raise ValueError("run_episodes needs at least one episode spec")
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    env_name = specs[0].task.env_name
    if any(spec.task.env_name != env_name for spec in specs):
        raise ValueError("all specs of one run_episodes call must belong to one environment")
    task_index = {task: i for i, task in enumerate(all_tasks(env_name))}
    envs = BatchedGoToDoor("random" if env_name == "GoToDoorRandom" else "new", max_steps)
    batches = range(0, len(specs), batch_size)
    if progress:
        from tqdm import tqdm

        batches = tqdm(batches, desc=f"rollouts {env_name}", unit="batch")
    trajectories: list[Trajectory] = []
    for start in batches:
        batch = specs[start : start + batch_size]
        trajectories.extend(_run_batch(policy, batch, np.arange(start, start + len(batch)), envs,
                                       task_index, max_steps))
    return trajectories


def _run_batch(policy, batch, episode_ids, envs: BatchedGoToDoor, task_index, max_steps) -> list[Trajectory]:
    policy.reset(episode_ids)
    current = envs.reset([spec.task for spec in batch], [spec.reset_seed for spec in batch])  # (B, 9, 9, 3)
    first = current.copy()
    observations = [[obs] for obs in first]
    actions: list[list[int]] = [[] for _ in batch]
    rewards: list[list[float]] = [[] for _ in batch]
    goal_conditioned = isinstance(policy, GoalConditionedPolicy)
    targets = np.array([spec.task.target_door for spec in batch]) if goal_conditioned else None
    active = np.ones(len(batch), dtype=bool)
    for _ in range(max_steps):
        # A copy: ``current`` changes in place below, and a policy may keep what it was given.
        given = current.copy()
        chosen = np.asarray(policy.act(given, targets) if goal_conditioned else policy.act(given))
        stepped, reward, terminated, truncated = envs.step(chosen)
        for i in np.flatnonzero(active):
            observations[i].append(stepped[i])
            actions[i].append(int(chosen[i]))
            rewards[i].append(float(reward[i]))
            current[i] = stepped[i]  # finished episodes keep their last observation
        active &= ~(terminated | truncated)
        if not active.any():
            break
    return [
        Trajectory(
            observations=np.stack(observations[i]),
            actions=np.array(actions[i], dtype=np.int8),
            rewards=np.array(rewards[i], dtype=np.float32),
            door_colours=spec.task.colour_indices(),
            target_door=spec.task.target_door,
            task_index=task_index.get(spec.task, -1),  # -1: not a task of the env's list (controls)
            optimal_return=optimal_return(first[i], spec.task.target_door, max_steps),
            reset_seed=spec.reset_seed,
        )
        for i, spec in enumerate(batch)
    ]


@dataclass(frozen=True)
class EpisodeScores:
    """Summary of a set of episodes against the oracle."""

    episodes: int
    success_rate: float
    return_mean: float
    return_stderr: float
    optimal_return_mean: float
    fraction_of_optimal: float

    def as_dict(self) -> dict[str, float | int]:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


def score_episodes(trajectories: Sequence[Trajectory]) -> EpisodeScores:
    """Success rate, mean return (with standard error) and the ratio to the oracle's optimum."""
    returns = np.array([t.episode_return for t in trajectories], dtype=np.float64)
    optimal = np.array([t.optimal_return for t in trajectories], dtype=np.float64)
    stderr = float(returns.std(ddof=1) / np.sqrt(len(returns))) if len(returns) > 1 else 0.0
    return EpisodeScores(
        episodes=len(trajectories),
        success_rate=float((returns > 0).mean()),
        return_mean=float(returns.mean()),
        return_stderr=stderr,
        optimal_return_mean=float(optimal.mean()),
        fraction_of_optimal=float(returns.mean() / optimal.mean()),
    )


class OraclePolicy(GoalConditionedPolicy):
    """The BFS oracle: optimal actions for the target door (tests, benchmarks)."""

    def act(self, observations: np.ndarray, target_doors: np.ndarray) -> np.ndarray:
        from dtla.envs.oracle import agent_state, optimal_action

        return np.array(
            [optimal_action(int(t), *agent_state(obs)) for obs, t in zip(observations, target_doors)]
        )


class NoisyOraclePolicy(OraclePolicy):
    """The BFS oracle that, with probability ``epsilon`` per step, takes a uniformly random action
    instead (seeded): an agent that heads for its target but strays, as a learned policy does
    (the calibration of :func:`dtla.training.shift.destination`)."""

    def __init__(self, epsilon: float, seed: int) -> None:
        self.epsilon, self.rng = epsilon, np.random.default_rng(seed)

    def act(self, observations: np.ndarray, target_doors: np.ndarray) -> np.ndarray:
        actions = super().act(observations, target_doors)
        stray = self.rng.random(len(actions)) < self.epsilon
        return np.where(stray, self.rng.integers(N_ACTIONS, size=len(actions)), actions)
