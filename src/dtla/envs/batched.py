"""A batched NumPy twin of :class:`~dtla.envs.gotodoor.GoToDoorEnv`, for fast rollouts.

Evaluation steps thousands of episodes per checkpoint; minigrid's per-step ``grid.encode()``
made that most of a policy stage's time. The twin keeps each episode's state as arrays (agent
cell and heading, the ball's cell or whether it is carried, the step count) and steps all of
them with one vectorised update per step. Episodes start from the reference env's own
``reset`` (same seeds, same start states), and ``tests/test_envs.py`` steps both with the same
actions and demands identical observations, rewards and terminations. The minigrid env stays
the reference.
"""

from __future__ import annotations

import functools
from typing import Sequence

import numpy as np
from minigrid.core.constants import DIR_TO_VEC, OBJECT_TO_IDX

from dtla.envs.gotodoor import (
    AGENT_TILE, CENTRE, FORWARD, GRID_SIZE, PICK_UP, PUT_DOWN, TURN_CLOCKWISE, TURN_COUNTER_CLOCKWISE,
    GoToDoorEnv, door_approach_cell,
)
from dtla.envs.tasks import Task

_EMPTY, _BALL = OBJECT_TO_IDX["empty"], OBJECT_TO_IDX["ball"]
_STEP = np.array(DIR_TO_VEC)  # (4, 2) the cell ahead, per heading
_APPROACH = np.array([door_approach_cell(d) for d in range(4)])  # (4, 2)


@functools.cache
def _reference(variant: str) -> GoToDoorEnv:
    return GoToDoorEnv(variant=variant)


@functools.lru_cache(maxsize=1 << 16)
def start_state(variant: str, task: Task, seed: int) -> tuple[np.ndarray, tuple[int, int], int]:
    """The reference env's start from (task, seed): the room without its agent, the agent's cell
    and heading. Kept: evaluation starts the same episodes at every checkpoint."""
    env = _reference(variant)
    obs, _ = env.reset(seed=seed, options={"task": task})
    return _state(env, obs)


def _state(env: GoToDoorEnv, obs: np.ndarray) -> tuple[np.ndarray, tuple[int, int], int]:
    """A just-reset env's room without its agent (from its observation), agent cell and heading."""
    x, y = env.agent_pos
    room = obs.copy()
    room[x, y] = (_EMPTY, 0, 0)
    room.flags.writeable = False
    return room, (int(x), int(y)), int(env.agent_dir)


class BatchedGoToDoor:
    """B episodes of one variant stepped together. ``reset`` takes (task, seed) per episode."""

    def __init__(self, variant: str = "random", max_steps: int = 30) -> None:
        self.variant = variant
        self.max_steps = max_steps

    def reset(self, tasks: Sequence[Task], seeds: Sequence[int]) -> np.ndarray:
        """Start every episode as the reference env would; (B, 9, 9, 3) observations."""
        starts = [start_state(self.variant, task, int(seed)) for task, seed in zip(tasks, seeds)]
        self._start(starts, [task.target_door for task in tasks])
        return self.observations()

    def _start(self, starts: Sequence[tuple[np.ndarray, tuple[int, int], int]], targets: Sequence[int],
               rows: np.ndarray | None = None) -> None:
        """Episodes from (room, agent cell, heading) and target doors: all of them, or ``rows`` anew."""
        rooms, positions, headings = zip(*starts)
        if rows is None:
            self.rooms = np.stack(rooms)  # (B, 9, 9, 3), the ball in place
            self.ball = self.rooms[:, CENTRE[0], CENTRE[1]].copy()  # (B, 3) the ball's encoding
            self.position = np.array(positions, dtype=np.int64)  # (B, 2)
            self.heading = np.array(headings, dtype=np.int64)  # (B,)
            self.target = np.array(targets)
            self.carrying = np.zeros(len(starts), dtype=bool)
            self.steps = np.zeros(len(starts), dtype=np.int64)
            return
        self.rooms[rows] = np.stack(rooms)
        self.ball[rows] = self.rooms[rows, CENTRE[0], CENTRE[1]]
        self.position[rows] = positions
        self.heading[rows] = headings
        self.target[rows] = targets
        self.carrying[rows] = False
        self.steps[rows] = 0

    def observations(self) -> np.ndarray:
        obs = self.rooms.copy()
        rows = np.arange(len(obs))
        obs[rows, self.position[:, 0], self.position[:, 1]] = np.stack(
            [np.full(len(obs), AGENT_TILE), np.zeros(len(obs), dtype=np.int64), self.heading], axis=1)
        return obs

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every episode takes its action (finished ones too: the caller ignores them)."""
        actions = np.asarray(actions)
        rows = np.arange(len(actions))
        self.steps += 1
        ahead = self.position + _STEP[self.heading]  # (B, 2), always inside the grid
        ahead_tile = self.rooms[rows, ahead[:, 0], ahead[:, 1], 0]
        ahead_empty = ahead_tile == _EMPTY
        move = (actions == FORWARD) & ahead_empty
        self.position[move] = ahead[move]
        self.heading = np.where(actions == TURN_CLOCKWISE, (self.heading + 1) % 4, self.heading)
        self.heading = np.where(actions == TURN_COUNTER_CLOCKWISE, (self.heading - 1) % 4, self.heading)
        pick = (actions == PICK_UP) & (ahead_tile == _BALL) & ~self.carrying
        self.rooms[rows[pick], ahead[pick, 0], ahead[pick, 1]] = (_EMPTY, 0, 0)
        drop = (actions == PUT_DOWN) & ahead_empty & self.carrying
        self.rooms[rows[drop], ahead[drop, 0], ahead[drop, 1]] = self.ball[drop]
        self.carrying = (self.carrying | pick) & ~drop
        terminated = (actions == FORWARD) & (self.position == _APPROACH[self.target]).all(axis=1)
        rewards = np.where(terminated, 1.0 - 0.9 * (self.steps / self.max_steps), 0.0)  # minigrid's _reward
        truncated = ~terminated & (self.steps >= self.max_steps)
        return self.observations(), rewards, terminated, truncated


class TwinVectorEnv:
    """Gymnasium's ``SyncVectorEnv`` of GoToDoor envs with same-step autoreset, stepped by the
    twin: PPO's 1.5 million env steps took two thirds of stage ``expert``'s time in minigrid's
    ``grid.encode()`` (docs/performance.md).

    Every reset is still the minigrid env's own (env i seeded ``seed + i`` at the first
    ``reset``, then its own generator at each autoreset, as ``SyncVectorEnv`` does), so the
    episodes, observations, rewards, terminations and infos are ``SyncVectorEnv``'s
    (``tests/test_envs.py`` steps both with the same actions).
    """

    def __init__(self, variant: str, num_envs: int, max_steps: int) -> None:
        self.envs = [GoToDoorEnv(variant=variant, max_steps=max_steps) for _ in range(num_envs)]
        self.twin = BatchedGoToDoor(variant, max_steps)

    def reset(self, seed: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(N, 9, 9, 3) observations and ``{"target_door": (N,)}``."""
        starts = [_state(env, env.reset(seed=seed + i)[0]) for i, env in enumerate(self.envs)]
        self.twin._start(starts, [env.task.target_door for env in self.envs])
        return self.twin.observations(), {"target_door": self.twin.target.copy()}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Observations (a finished episode's replaced by its successor's first), rewards,
        terminations, truncations and infos: ``target_door`` (N,) of the episodes now running, and
        for finished ones ``final_obs`` (N, 9, 9, 3) and ``final_info["target_door"]`` (rows of
        the others unspecified)."""
        obs, rewards, terminated, truncated = self.twin.step(actions)
        finished = np.flatnonzero(terminated | truncated)
        info = {"final_obs": obs, "final_info": {"target_door": self.twin.target.copy()}}
        if len(finished):
            starts = []
            for i in finished:
                env = self.envs[i]
                starts.append(_state(env, env.reset()[0]))
            self.twin._start(starts, [self.envs[i].task.target_door for i in finished], rows=finished)
            obs = self.twin.observations()
        info["target_door"] = self.twin.target.copy()
        return obs, rewards, terminated, truncated, info

    def close(self) -> None:
        for env in self.envs:
            env.close()
