"""The optimal oracle: breadth-first search over (position, heading) for each target door.

It scores the expert and every policy (returns are also reported as a fraction of the
optimum from the same start state). The room's layout is the same in every task (only the
colours change), so one table of shortest distances per target door covers all tasks.
The search assumes the ball is at the centre, as it is at every start state.
"""

from __future__ import annotations

from collections import deque
from functools import cache

import numpy as np

from dtla.envs.gotodoor import (
    CENTRE,
    FORWARD,
    GRID_SIZE,
    TURN_CLOCKWISE,
    TURN_COUNTER_CLOCKWISE,
    door_approach_cell,
    free_interior_cells,
)
from dtla.envs.tasks import DOOR_POSITIONS

HEADING_TO_VECTOR = ((1, 0), (0, 1), (-1, 0), (0, -1))  # east, south, west, north
UNREACHABLE = -1
# Actions the search expands, in the order ties are broken.
_SEARCH_ACTIONS = (FORWARD, TURN_CLOCKWISE, TURN_COUNTER_CLOCKWISE)


def _walkable(x: int, y: int) -> bool:
    return 1 <= x <= GRID_SIZE - 2 and 1 <= y <= GRID_SIZE - 2 and (x, y) != CENTRE


def transition(x: int, y: int, heading: int, action: int) -> tuple[int, int, int]:
    """The state after one navigation action; walls, doors and the ball block a forward move."""
    if action == TURN_CLOCKWISE:
        return x, y, (heading + 1) % 4
    if action == TURN_COUNTER_CLOCKWISE:
        return x, y, (heading - 1) % 4
    if action == FORWARD:
        dx, dy = HEADING_TO_VECTOR[heading]
        return (x + dx, y + dy, heading) if _walkable(x + dx, y + dy) else (x, y, heading)
    return x, y, heading  # pick up, put down and toggle never move the agent


@cache
def _tables(target_door: int) -> tuple[np.ndarray, np.ndarray]:
    """Shortest steps to success and the first optimal action, both indexed [x, y, heading]."""
    goal_cell = door_approach_cell(target_door)
    steps = np.full((GRID_SIZE, GRID_SIZE, 4), UNREACHABLE, dtype=np.int16)
    first_action = np.full((GRID_SIZE, GRID_SIZE, 4), UNREACHABLE, dtype=np.int8)
    for x, y in free_interior_cells():
        for heading in range(4):
            steps[x, y, heading], first_action[x, y, heading] = _search(x, y, heading, goal_cell)
    return steps, first_action


def _search(x: int, y: int, heading: int, goal_cell: tuple[int, int]) -> tuple[int, int]:
    start = (x, y, heading)
    frontier = deque([(start, 0, UNREACHABLE)])
    seen = {start}
    while frontier:
        state, depth, first = frontier.popleft()
        for action in _SEARCH_ACTIONS:
            nxt = transition(*state, action)
            first_here = action if first == UNREACHABLE else first
            if action == FORWARD and nxt[:2] == goal_cell:
                return depth + 1, first_here
            if nxt not in seen:
                seen.add(nxt)
                frontier.append((nxt, depth + 1, first_here))
    return UNREACHABLE, UNREACHABLE


def optimal_steps(target_door: int, x: int, y: int, heading: int) -> int:
    """Fewest steps from (x, y, heading) to success at ``target_door``."""
    if not 0 <= target_door < len(DOOR_POSITIONS):
        raise ValueError(f"target_door must be in 0..3, got {target_door}")
    return int(_tables(target_door)[0][x, y, heading])


def optimal_action(target_door: int, x: int, y: int, heading: int) -> int:
    """The first action of a shortest path (ties: forward, then clockwise, then counter-clockwise)."""
    return int(_tables(target_door)[1][x, y, heading])


def return_for_steps(steps: int, max_steps: int = 30) -> float:
    """The episode return of success after ``steps`` steps (0 if not within ``max_steps``)."""
    if steps == UNREACHABLE or steps > max_steps:
        return 0.0
    return 1.0 - 0.9 * steps / max_steps


def agent_state(observation: np.ndarray) -> tuple[int, int, int]:
    """(x, y, heading) read from a (9, 9, 3) observation."""
    xs, ys = np.nonzero(observation[:, :, 0] == 10)
    if len(xs) != 1:
        raise ValueError("observation must hold exactly one agent")
    x, y = int(xs[0]), int(ys[0])
    return x, y, int(observation[x, y, 2])


def optimal_return(observation: np.ndarray, target_door: int, max_steps: int = 30) -> float:
    """The best achievable return from the state an observation shows."""
    return return_for_steps(optimal_steps(target_door, *agent_state(observation)), max_steps)
