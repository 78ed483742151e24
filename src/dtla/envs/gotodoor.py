"""The GoToDoorRandom and GoToDoorNew environments (paper section 4 and A.3) on minigrid.

## Description
A 9x9 room with walls. Four **locked** doors sit at the middle of the walls: top (4, 0),
right (8, 4), bottom (4, 8), left (0, 4), in minigrid (x, y). A ball at the centre (4, 4)
has the target door's colour. The agent starts on a uniformly random free interior cell
with a random heading, and must walk to the door whose colour matches the ball.
No action opens a door, so the agent never leaves the room.

- ``GoToDoorRandom``: four distinct colours from {red, green, blue, yellow, orange, purple};
  the target is any of the four doors.
- ``GoToDoorNew``: one random door is pink and always the target; the other three take
  distinct training colours.

## Actions (``Discrete(6)``, XLand-MiniGrid's order)
| id | action | minigrid |
|---|---|---|
| 0 | forward | forward |
| 1 | turn clockwise (heading + 1) | right |
| 2 | turn counter-clockwise (heading - 1) | left |
| 3 | pick up | pickup |
| 4 | put down | drop |
| 5 | toggle (unlock) | toggle: a locked door needs a key, and there is none |

Headings as in minigrid: 0 east (+x), 1 south (+y), 2 west, 3 north.

## Observation
The full grid, a (9, 9, 3) uint8 array in ``grid.encode()`` layout indexed ``[x, y]``:
channel 0 the tile (the agent's cell holds the agent id 10), channel 1 the colour index
(orange 6 and pink 7 added to minigrid's six), channel 2 the state (the agent's heading at
its cell, 2 = locked at doors).

## Rewards and termination
XLand-MiniGrid's ``AgentNearGoal``: when the action is *forward* and, after it, the agent
stands on a cell 4-adjacent to the target door, the episode terminates with reward
``1 - 0.9 * t / max_steps`` (t counts the steps taken, this one included). Otherwise the
reward is 0, and the episode is truncated after ``max_steps`` (30) steps.

## Registered ids
``dtla/GoToDoorRandom-v0`` and ``dtla/GoToDoorNew-v0``. ``reset(seed=..., options={"task": Task})``
starts a chosen task; ``options={"tasks": [...]}`` samples from a list (for example the
training tasks). ``info`` carries ``target_door`` (0-3) and ``door_colours`` (4 indices).
"""

from __future__ import annotations

from typing import Any, Literal, Sequence

import numpy as np
from gymnasium import spaces
from minigrid.core.actions import Actions
from minigrid.core.grid import Grid
from minigrid.core.mission import MissionSpace
from minigrid.core.world_object import Ball, Door
from minigrid.minigrid_env import MiniGridEnv

from dtla.envs.colours import constants
from dtla.envs.tasks import DOOR_POSITIONS, NEW_COLOUR, TRAINING_COLOURS, Task

GRID_SIZE = 9
CENTRE = (4, 4)
AGENT_TILE = constants.OBJECT_TO_IDX["agent"]
FORWARD, TURN_CLOCKWISE, TURN_COUNTER_CLOCKWISE, PICK_UP, PUT_DOWN, TOGGLE = range(6)
N_ACTIONS = 6
ACTION_NAMES = ("forward", "turn_cw", "turn_ccw", "pick_up", "put_down", "toggle")
# Our action id -> minigrid's Actions value.
_TO_MINIGRID = (
    Actions.forward,
    Actions.right,
    Actions.left,
    Actions.pickup,
    Actions.drop,
    Actions.toggle,
)


def door_approach_cell(door: int) -> tuple[int, int]:
    """The one interior cell 4-adjacent to a door: where success is reached."""
    x, y = DOOR_POSITIONS[door]
    return (min(max(x, 1), GRID_SIZE - 2), min(max(y, 1), GRID_SIZE - 2))


def free_interior_cells() -> list[tuple[int, int]]:
    """Interior cells an agent may start on: all but the ball's centre cell (48 cells)."""
    return [
        (x, y)
        for y in range(1, GRID_SIZE - 1)
        for x in range(1, GRID_SIZE - 1)
        if (x, y) != CENTRE
    ]


class GoToDoorEnv(MiniGridEnv):
    """GoToDoorRandom (``variant="random"``) or GoToDoorNew (``variant="new"``); see the module docstring."""

    def __init__(
        self,
        variant: Literal["random", "new"] = "random",
        max_steps: int = 30,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        if variant not in ("random", "new"):
            raise ValueError(f"variant must be 'random' or 'new', got {variant!r}")
        self.variant = variant
        self.task: Task | None = None
        self._requested_task: Task | None = None
        self._task_pool: Sequence[Task] | None = None
        self._start_cells = free_interior_cells()
        super().__init__(
            mission_space=MissionSpace(mission_func=lambda: "go to the door with the ball's colour"),
            grid_size=GRID_SIZE,
            max_steps=max_steps,
            see_through_walls=True,
            render_mode=render_mode,
            highlight=False,
            **kwargs,
        )
        self.action_space = spaces.Discrete(N_ACTIONS)
        self.observation_space = spaces.Box(0, 255, (GRID_SIZE, GRID_SIZE, 3), dtype=np.uint8)

    # --- episode set-up ---------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        options = options or {}
        self._requested_task = options.get("task")
        self._task_pool = options.get("tasks")
        if self._requested_task is not None:
            self._check_task(self._requested_task)
        obs, _ = super().reset(seed=seed)
        return obs, self._info()

    def _check_task(self, task: Task) -> None:
        if task.env_name != {"random": "GoToDoorRandom", "new": "GoToDoorNew"}[self.variant]:
            raise ValueError(f"task {task} does not belong to variant {self.variant!r}")

    def _sample_task(self) -> Task:
        rng = self.np_random
        if self._task_pool is not None:
            return self._task_pool[int(rng.integers(len(self._task_pool)))]
        if self.variant == "random":
            colours = tuple(rng.choice(TRAINING_COLOURS, size=4, replace=False).tolist())
            return Task(colours, int(rng.integers(4)))  # type: ignore[arg-type]
        pink_door = int(rng.integers(4))
        colours = rng.choice(TRAINING_COLOURS, size=3, replace=False).tolist()
        colours.insert(pink_door, NEW_COLOUR)
        return Task(tuple(colours), pink_door)  # type: ignore[arg-type]

    def _gen_grid(self, width: int, height: int) -> None:
        self.task = self._requested_task or self._sample_task()
        self.grid = Grid(width, height)
        self.grid.wall_rect(0, 0, width, height)
        for (x, y), colour in zip(DOOR_POSITIONS, self.task.door_colours):
            self.grid.set(x, y, Door(colour, is_open=False, is_locked=True))
        self.grid.set(*CENTRE, Ball(self.task.target_colour))
        cell = self._start_cells[int(self.np_random.integers(len(self._start_cells)))]
        self.agent_pos = cell
        self.agent_dir = int(self.np_random.integers(4))
        self.mission = f"go to the {self.task.target_colour} door"

    # --- dynamics -------------------------------------------------------------------
    def step(self, action: int):
        action = int(action)
        if not 0 <= action < N_ACTIONS:
            raise ValueError(f"action must be in 0..{N_ACTIONS - 1}, got {action}")
        obs, _, _, _, _ = super().step(_TO_MINIGRID[action])
        assert self.task is not None
        # XLand-MiniGrid's AgentNearGoal: a forward step that ends next to the target door.
        terminated = action == FORWARD and tuple(self.agent_pos) == door_approach_cell(self.task.target_door)
        reward = self._reward() if terminated else 0.0
        truncated = not terminated and self.step_count >= self.max_steps
        return obs, float(reward), terminated, truncated, self._info()

    def gen_obs(self) -> np.ndarray:
        """The full 9x9x3 grid encoding with the agent in it (paper A.3: no partial view)."""
        grid = self.grid.encode()
        x, y = self.agent_pos
        grid[x, y] = (AGENT_TILE, constants.COLOR_TO_IDX["red"], self.agent_dir)
        return grid

    def _info(self) -> dict[str, Any]:
        assert self.task is not None
        return {"target_door": self.task.target_door, "door_colours": self.task.colour_indices()}
