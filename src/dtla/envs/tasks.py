"""Tasks of the GoToDoor environments and the training / held-out split (paper A.2, A.3).

A task is the colour of each door, in the order (top, right, bottom, left), and which door
is the target. GoToDoorRandom draws four distinct training colours (360 colourings x 4
targets = 1,440 tasks); GoToDoorNew makes one door pink and always the target, the other
three taking distinct training colours (4 x 120 = 480 tasks).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import cache

import numpy as np

from dtla.envs.colours import constants

TRAINING_COLOURS = ("red", "green", "blue", "yellow", "orange", "purple")
NEW_COLOUR = "pink"
DOOR_NAMES = ("top", "right", "bottom", "left")
# Door cells as minigrid (x, y) on the 9x9 grid, in DOOR_NAMES order.
DOOR_POSITIONS = ((4, 0), (8, 4), (4, 8), (0, 4))
ENV_NAMES = ("GoToDoorRandom", "GoToDoorNew")


@dataclass(frozen=True)
class Task:
    """Door colours (top, right, bottom, left) and the index of the target door."""

    door_colours: tuple[str, str, str, str]
    target_door: int

    def __post_init__(self) -> None:
        if len(self.door_colours) != 4 or len(set(self.door_colours)) != 4:
            raise ValueError(f"a task needs 4 distinct door colours, got {self.door_colours}")
        if not 0 <= self.target_door < 4:
            raise ValueError(f"target_door must be in 0..3, got {self.target_door}")

    @property
    def target_colour(self) -> str:
        return self.door_colours[self.target_door]

    @property
    def env_name(self) -> str:
        return "GoToDoorNew" if NEW_COLOUR in self.door_colours else "GoToDoorRandom"

    def colour_indices(self) -> np.ndarray:
        """The four door colours as minigrid colour indices, shape (4,)."""
        return np.array([constants.COLOR_TO_IDX[c] for c in self.door_colours], dtype=np.int8)

    @staticmethod
    def from_indices(colour_indices: np.ndarray, target_door: int) -> Task:
        colours = tuple(constants.IDX_TO_COLOR[int(i)] for i in colour_indices)
        return Task(colours, int(target_door))  # type: ignore[arg-type]


@cache
def all_tasks(env_name: str) -> tuple[Task, ...]:
    """Every task of an environment, in a fixed order."""
    if env_name == "GoToDoorRandom":
        return tuple(
            Task(colours, target)
            for colours in itertools.permutations(TRAINING_COLOURS, 4)
            for target in range(4)
        )
    if env_name == "GoToDoorNew":
        tasks = []
        for pink_door in range(4):
            for others in itertools.permutations(TRAINING_COLOURS, 3):
                colours = list(others)
                colours.insert(pink_door, NEW_COLOUR)
                tasks.append(Task(tuple(colours), pink_door))  # type: ignore[arg-type]
        return tuple(tasks)
    raise ValueError(f"unknown env {env_name!r}; allowed: {', '.join(ENV_NAMES)}")


@dataclass(frozen=True)
class TaskSplit:
    """GoToDoorRandom's tasks split into training and held-out evaluation tasks."""

    train: tuple[Task, ...]
    heldout: tuple[Task, ...]


def split_tasks(heldout_tasks: int, split_seed: int) -> TaskSplit:
    """A seeded permutation of GoToDoorRandom's tasks: the first ``heldout_tasks`` are held out."""
    tasks = all_tasks("GoToDoorRandom")
    if not 1 <= heldout_tasks < len(tasks):
        raise ValueError(f"heldout_tasks must be in 1..{len(tasks) - 1}, got {heldout_tasks}")
    order = np.random.default_rng(split_seed).permutation(len(tasks))
    return TaskSplit(
        train=tuple(tasks[i] for i in order[heldout_tasks:]),
        heldout=tuple(tasks[i] for i in order[:heldout_tasks]),
    )


def new_eval_tasks(n_tasks: int, split_seed: int) -> tuple[Task, ...]:
    """A seeded subset of GoToDoorNew's tasks (all of them are unseen by construction)."""
    tasks = all_tasks("GoToDoorNew")
    order = np.random.default_rng(split_seed + 1).permutation(len(tasks))
    return tuple(tasks[i] for i in order[:n_tasks])
