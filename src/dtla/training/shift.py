"""Prompts under distribution shift: which demonstration prompts an episode, and where it went.

The paper's future work asks whether Prompt-DTLA generalises under distribution shift between
training and test. In GoToDoor a prompt of the episode's own room ends next to the target door,
so "go where the prompt ended" and "read the target's colour from the prompt" cannot be told
apart. Four conditions can (every prompt an expert demonstration of a held-out task):

- ``same_room`` (a): a demonstration of the episode's own task: the reference;
- ``same_wall`` (b): another task whose target door has the episode's target colour on the
  same wall (colour and position agree);
- ``other_wall`` (c): another task whose target door has that colour on another wall (colour
  and position disagree);
- ``turned`` (d): a demonstration of the episode's own task turned by 1, 2 or 3 quarter turns
  with everything in it: an expert trajectory of the turned room (actions are egocentric), the
  same colours in the same cyclic order, the target door on another wall.

A prompt never shares its episode's start state (the agent's cell and heading). Pure NumPy:
the stage labels the chosen demonstrations and rolls the episodes out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dtla.data.trajectories import TrajectoryStore
from dtla.envs import Task, all_tasks
from dtla.envs.gotodoor import AGENT_TILE, door_approach_cell
from dtla.training.augmentation import rotate

CONDITIONS = ("same_room", "same_wall", "other_wall", "turned")
# Where an episode went: the first door whose approach cell it entered (see first_door_reached).
DESTINATIONS = ("target", "prompt_position", "other_door", "no_door")
NO_DOOR = -1
_APPROACH = tuple(door_approach_cell(d) for d in range(4))


def turn_task(task: Task, quarter_turns: int) -> Task:
    """The task's room turned ``quarter_turns`` clockwise: door i (top, right, bottom, left is
    clockwise order) moves to door i + k."""
    k = quarter_turns % 4
    colours = tuple(task.door_colours[(i - k) % 4] for i in range(4))
    return Task(colours, (task.target_door + k) % 4)  # type: ignore[arg-type]


def turn_store(store: TrajectoryStore, quarter_turns: np.ndarray) -> TrajectoryStore:
    """Each trajectory of ``store`` turned by its own number of clockwise quarter turns (N,):
    observations rotated with the agent's heading, doors and target moved with them; actions,
    rewards and the optimal return unchanged (the room maps onto itself). ``task_index`` is the
    turned task's index in :func:`all_tasks` of its env."""
    turns = np.asarray(quarter_turns, dtype=np.int64) % 4
    if len(turns) != len(store):
        raise ValueError(f"quarter_turns has {len(turns)} entries for {len(store)} trajectories")
    per_observation = np.repeat(turns, store.lengths.astype(np.int64) + 1)
    tasks = [turn_task(Task.from_indices(store.door_colours[n], int(store.target_door[n])), int(turns[n]))
             for n in range(len(store))]
    index = {task: i for i, task in enumerate(all_tasks(tasks[0].env_name))} if tasks else {}
    return TrajectoryStore(
        observations=rotate(store.observations, per_observation), actions=store.actions.copy(),
        rewards=store.rewards.copy(), lengths=store.lengths.copy(),
        door_colours=np.stack([t.colour_indices() for t in tasks]).astype(np.int8),
        target_door=np.array([t.target_door for t in tasks], dtype=np.int8),
        task_index=np.array([index[t] for t in tasks], dtype=np.int32),
        optimal_return=store.optimal_return.copy(), reset_seed=store.reset_seed.copy())


def start_pose(observation: np.ndarray) -> tuple[int, int, int]:
    """(x, y, heading) of the agent in a (9, 9, 3) observation."""
    cells = np.argwhere(observation[..., 0] == AGENT_TILE)
    if len(cells) != 1:
        raise ValueError(f"an observation holds {len(cells)} agents, not one")
    x, y = cells[0]
    return int(x), int(y), int(observation[x, y, 2])


@dataclass(frozen=True)
class PromptPool:
    """The demonstrations prompts are drawn from: each one's room, target door and start pose."""

    door_colours: np.ndarray  # (N, 4) colour ids, top, right, bottom, left
    target_door: np.ndarray  # (N,)
    start_poses: np.ndarray  # (N, 3) x, y, heading of the first observation

    @staticmethod
    def of(store: TrajectoryStore) -> PromptPool:
        poses = np.array([start_pose(store.observations[store.obs_offsets[n]]) for n in range(len(store))])
        return PromptPool(store.door_colours.astype(np.int64), store.target_door.astype(np.int64),
                          poses.reshape(len(store), 3))

    def target_colour(self) -> np.ndarray:
        return self.door_colours[np.arange(len(self.target_door)), self.target_door]


@dataclass(frozen=True)
class PromptChoice:
    """For each episode: the pool demonstration that prompts it, the quarter turns it is shown
    turned by (0 but in ``turned``) and the door where the shown prompt's target stands."""

    index: np.ndarray  # (E,) -1 where no demonstration fits (a small pool: the tiny pipeline)
    quarter_turns: np.ndarray  # (E,)
    prompt_target_door: np.ndarray  # (E,)


def choose_prompts(condition: str, tasks: list[Task], poses: np.ndarray, pool: PromptPool,
                   rng: np.random.Generator, training_tasks: frozenset[Task] = frozenset()) -> PromptChoice:
    """One prompt per episode (its task and start pose (E, 3)) under ``condition``, uniformly among
    the pool's demonstrations that fit it, are of no task in ``training_tasks`` and do not start
    where the episode starts; -1 where none does."""
    if condition not in CONDITIONS:
        raise ValueError(f"condition {condition!r}; allowed: {', '.join(CONDITIONS)}")
    colour = pool.target_colour()
    heldout = np.array([Task.from_indices(c, t) not in training_tasks
                        for c, t in zip(pool.door_colours, pool.target_door)], dtype=bool)
    chosen, turns = np.zeros(len(tasks), dtype=np.int64), np.zeros(len(tasks), dtype=np.int64)
    for e, task in enumerate(tasks):
        doors = task.colour_indices().astype(np.int64)
        same_room = (pool.door_colours == doors).all(axis=1)
        same_colour = colour == doors[task.target_door]
        same_wall = pool.target_door == task.target_door
        fits = {"same_room": same_room & same_wall, "turned": same_room & same_wall,
                "same_wall": ~same_room & same_colour & same_wall,
                "other_wall": ~same_room & same_colour & ~same_wall}[condition]
        candidates = np.flatnonzero(fits & heldout & ~(pool.start_poses == poses[e]).all(axis=1))
        chosen[e] = rng.choice(candidates) if len(candidates) else -1
        if condition == "turned":
            turns[e] = rng.integers(1, 4)
    return PromptChoice(chosen, turns, np.where(chosen >= 0, (pool.target_door[chosen] + turns) % 4, -1))


def first_door_reached(observations: np.ndarray) -> int:
    """The first door (0-3) whose approach cell the agent walks into in (T + 1, 9, 9, 3)
    observations (standing there at the start does not count), or ``NO_DOOR``."""
    previous = start_pose(observations[0])[:2]
    for observation in observations[1:]:
        cell = start_pose(observation)[:2]
        if cell != previous and cell in _APPROACH:
            return _APPROACH.index(cell)
        previous = cell
    return NO_DOOR


def destination_shares(first_doors: np.ndarray, target_doors: np.ndarray,
                       prompt_target_doors: np.ndarray) -> dict[str, float]:
    """The share of episodes whose first door reached is the target, the door at the prompt's
    target position (where it differs from the target), another door, or none."""
    first = np.asarray(first_doors)
    kinds = np.where(first == NO_DOOR, 3, np.where(first == target_doors, 0,
                     np.where(first == prompt_target_doors, 1, 2)))
    return {name: float((kinds == i).mean()) for i, name in enumerate(DESTINATIONS)}
