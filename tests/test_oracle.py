"""The BFS oracle's path lengths on hand-worked states."""

from __future__ import annotations

import pytest

from dtla.envs.oracle import optimal_action, optimal_steps, return_for_steps
from dtla.envs.gotodoor import FORWARD, TURN_COUNTER_CLOCKWISE

NORTH, EAST, SOUTH, WEST = 3, 0, 1, 2
TOP, RIGHT, BOTTOM, LEFT = range(4)


@pytest.mark.parametrize(
    "target, x, y, heading, steps",
    [
        (TOP, 4, 1, NORTH, 1),  # forward into the locked target door
        (TOP, 4, 2, NORTH, 1),  # one step onto the door's cell
        (TOP, 4, 1, EAST, 2),  # turn ccw, forward
        (TOP, 4, 1, SOUTH, 3),  # two turns, forward
        (TOP, 2, 3, NORTH, 5),  # f, f, cw, f, f
        (TOP, 4, 5, NORTH, 9),  # around the ball: cw, f, ccw, f, f, f, f, ccw, f
        (RIGHT, 1, 4, EAST, 11),  # ccw, f, cw, six f to (7, 3), cw, f: the ball blocks row 4
        (LEFT, 1, 4, WEST, 1),
        (BOTTOM, 7, 7, WEST, 3),  # f, f, f into (4, 7)
    ],
)
def test_optimal_steps(target, x, y, heading, steps):
    assert optimal_steps(target, x, y, heading) == steps


def test_optimal_actions_follow_a_shortest_path():
    assert optimal_action(TOP, 4, 2, NORTH) == FORWARD
    assert optimal_action(TOP, 4, 1, EAST) == TURN_COUNTER_CLOCKWISE


def test_return_for_steps():
    assert return_for_steps(5) == pytest.approx(0.85)
    assert return_for_steps(30) == pytest.approx(0.1)
    assert return_for_steps(31) == 0.0
