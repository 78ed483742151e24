"""Symmetries of GoToDoor that make a new task from an old one (docs/deviations.md).

- Colour permutation: the six training colours shuffled consistently over the doors and the
  ball; walls (grey), the agent's cell (always red) and the unseen pink are left alone, so the
  target door stays the target.
- Rotation: the room turned by k quarter turns with the agent's heading (the doors sit at the
  middle of the walls, so the room maps onto itself; actions are egocentric, so a transition's
  true action is unchanged, and the LAM's latent too: its IDM sees the agent's frame).

One draw per *sample*, applied to all of its observations: a stitched Prompt-DTLA sequence
stays two trajectories of one (new) task.

The colour symmetry also makes one task of two: a trajectory recoloured door by door into
another room with the same target door (:func:`recolour_room`) is an expert trajectory of that
room's task (docs/deviations.md, Prompt-DTLA: stitching across tasks).

Held out stays held out: a recoloured or turned room is a task too, and one draw in ~8 of
GoToDoorRandom would make it a held-out one (190 of 1,440 tasks). No draw may map a sample's
room onto a held-out task (:class:`HeldoutRooms`): the offending draws alone are drawn again
until none is left (:func:`draw_augmentations`), which leaves every allowed draw equally likely.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from minigrid.core.constants import OBJECT_TO_IDX

from dtla.config import AugmentationConfig, EnvConfig
from dtla.envs.colours import constants
from dtla.envs.gotodoor import AGENT_TILE, CENTRE
from dtla.envs.tasks import DOOR_POSITIONS, TRAINING_COLOURS, Task, split_tasks

TRAINING_COLOUR_IDS = np.array([constants.COLOR_TO_IDX[c] for c in TRAINING_COLOURS])
_BALL_TILE = OBJECT_TO_IDX["ball"]
# How the env encodes a cell with nothing on it (minigrid's Grid.encode of None): a room without its ball.
EMPTY_CELL = np.array([OBJECT_TO_IDX["empty"], 0, 0], dtype=np.uint8)
_COLOURED_TILES = np.array([OBJECT_TO_IDX["door"], _BALL_TILE])
_N_COLOURS = 8
_DOOR_X, _DOOR_Y = np.array(DOOR_POSITIONS).T
# Rounds of redrawing before a room is declared to have no allowed draw (an allowed draw has
# probability >= ~0.8 per round for a training room; a room that has none would loop forever).
_MAX_REDRAWS = 1000


def colour_tables(n_samples: int, rng: np.random.Generator) -> np.ndarray:
    """(n_samples, 8) maps of colour id -> colour id, each a permutation of the training colours."""
    tables = np.tile(np.arange(_N_COLOURS), (n_samples, 1))
    shuffled = np.argsort(rng.random((n_samples, len(TRAINING_COLOUR_IDS))), axis=1)
    tables[:, TRAINING_COLOUR_IDS] = TRAINING_COLOUR_IDS[shuffled]
    return tables


def permute_colours(observations: np.ndarray, tables: np.ndarray, cells: np.ndarray | None = None) -> np.ndarray:
    """(N, 9, 9, 3) observations, (N, 8) per-observation colour tables -> a recoloured copy.

    ``cells``: the flat cell indices (of 81) that can hold a coloured tile (see
    :func:`coloured_cells`); the others are copied as they are, which is 16x less work in a
    GoToDoor room (four doors and a ball)."""
    out = observations.copy()
    flat = out.reshape(len(out), -1, 3)
    if cells is not None:
        flat = flat[:, cells]
    tile, colour = flat[..., 0], flat[..., 1]
    recoloured = np.take_along_axis(tables, colour.astype(np.int64), axis=1)
    colour = np.where(np.isin(tile, _COLOURED_TILES), recoloured, colour)
    if cells is None:
        out.reshape(len(out), -1, 3)[..., 1] = colour
    else:
        out.reshape(len(out), -1, 3)[:, cells, 1] = colour
    return out


def coloured_cells(observations: np.ndarray) -> np.ndarray:
    """The flat indices (of 81) of the cells where any of the (N, 9, 9, 3) observations holds a
    coloured tile (a door or the ball): the only cells a colour table changes."""
    tiles = observations[..., 0].reshape(len(observations), -1)
    return np.flatnonzero(np.isin(tiles, _COLOURED_TILES).any(axis=0))


def door_colours(observation: np.ndarray) -> np.ndarray:
    """The colour ids of the four doors (top, right, bottom, left) of a (9, 9, 3) observation."""
    return np.array([observation[x, y, 1] for x, y in DOOR_POSITIONS])


def target_door(observation: np.ndarray) -> int:
    """The door whose colour the ball has: the task's target, read from the observation."""
    matches = np.flatnonzero(door_colours(observation) == observation[CENTRE][1])
    if len(matches) != 1:
        raise ValueError(f"an observation's ball matches {len(matches)} doors, not one")
    return int(matches[0])


def recolour_room(observations: np.ndarray, doors_to: np.ndarray) -> np.ndarray:
    """(T, 9, 9, 3) observations of one room, its doors recoloured to ``doors_to`` (top, right,
    bottom, left) and the ball to its target door's new colour: the same trajectory in that room."""
    out = observations.copy()
    x, y = np.array(DOOR_POSITIONS).T
    out[:, x, y, 1] = doors_to
    out[..., 1][out[..., 0] == _BALL_TILE] = doors_to[target_door(observations[0])]
    return out


def hide_ball(observations: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
    """(N, 9, 9, 3) observations with the ball removed from the centre of ``rows`` (a bool (N,)
    mask; None: every row), as the env encodes an empty cell: the room without its in-room cue.
    The ball is static and the agent never enters its cell, so o_t+1 - o_t is unchanged, and with
    it the LAM's latent (its IDM sees only that difference: tests/test_reading.py)."""
    out = observations.copy()
    centre = out[:, CENTRE[0], CENTRE[1]]  # (N, 3) a copy
    ball = centre[:, 0] == _BALL_TILE
    if rows is not None:
        ball &= np.asarray(rows, dtype=bool)
    centre[ball] = EMPTY_CELL
    out[:, CENTRE[0], CENTRE[1]] = centre
    return out


def rooms(observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rooms of (N, 9, 9, 3) observations: door colour ids (N, 4) (top, right, bottom, left)
    and target door (N,), -1 where the ball's colour names no single door (not a GoToDoor room)."""
    doors = observations[:, _DOOR_X, _DOOR_Y, 1].astype(np.int64)
    matches = doors == observations[:, CENTRE[0], CENTRE[1], 1, None]
    return doors, np.where(matches.sum(axis=1) == 1, matches.argmax(axis=1), -1)


def mapped_rooms(doors: np.ndarray, target: np.ndarray, tables: np.ndarray | None = None,
                 quarter_turns: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rooms (..., 4) door colours and (...,) target doors recoloured by (..., 8) ``tables``, then
    turned ``quarter_turns`` (...) clockwise: door i moves to door i + k, as :func:`rotate` moves it."""
    if tables is not None:
        doors = np.take_along_axis(tables, doors, axis=-1)
    if quarter_turns is not None:
        k = np.asarray(quarter_turns)[..., None]
        doors = np.take_along_axis(doors, (np.arange(4) - k) % 4, axis=-1)
        target = np.where(target >= 0, (target + k[..., 0]) % 4, target)
    return doors, target


class HeldoutRooms:
    """The held-out GoToDoorRandom tasks as rooms (door colours and target door), for a
    vectorised membership test: one flag per (4 door colour ids, target door) code."""

    def __init__(self, tasks: tuple[Task, ...] | list[Task]) -> None:
        self.flags = np.zeros(_N_COLOURS**4 * 4, dtype=bool)
        for task in tasks:
            self.flags[_room_codes(task.colour_indices().astype(np.int64), np.int64(task.target_door))] = True

    @staticmethod
    def of(env: EnvConfig) -> HeldoutRooms:
        """The held-out tasks of the params' split (``env.heldout_tasks``, ``env.split_seed``)."""
        return HeldoutRooms(split_tasks(env.heldout_tasks, env.split_seed).heldout)

    def __len__(self) -> int:
        return int(self.flags.sum())

    def contains(self, doors: np.ndarray, target: np.ndarray) -> np.ndarray:
        """(...) bool: whether each room (..., 4) door colours, (...) target door is held out."""
        return (target >= 0) & self.flags[_room_codes(doors, np.maximum(target, 0))]


def _room_codes(doors: np.ndarray, target: np.ndarray) -> np.ndarray:
    codes = doors[..., 0]
    for i in range(1, 4):
        codes = codes * _N_COLOURS + doors[..., i]
    return codes * 4 + target


def redraw_until_allowed(offending: Callable[[np.ndarray], np.ndarray], redraw: Callable[[np.ndarray], None],
                         n_samples: int, what: str) -> None:
    """Rejection sampling of the offending draws only: ``offending(rows)`` flags which of the
    sample indices ``rows`` map onto a held-out task, ``redraw(rows)`` draws those again."""
    rows = np.flatnonzero(offending(np.arange(n_samples)))
    for _ in range(_MAX_REDRAWS):
        if len(rows) == 0:
            return
        redraw(rows)
        rows = rows[offending(rows)]
    raise ValueError(f"{len(rows)} {what} found no draw off the held-out tasks in {_MAX_REDRAWS} rounds "
                     "(is a sample itself of a held-out task, with no augmentation that can leave it?)")


def draw_augmentations(
    doors: np.ndarray, target: np.ndarray, config: AugmentationConfig, heldout: HeldoutRooms,
    rng: np.random.Generator,
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """One draw per sample of rooms (n, 4), (n,): its (n, 8) colour table (or None) and its
    quarter turns (n,) (or None), none of which maps the sample's room onto a held-out task."""
    n = len(doors)
    tables = colour_tables(n, rng) if config.colour_permutation else None
    turns = rng.integers(4, size=n) if config.rotation else None
    if tables is None and turns is None:
        return None, None  # the sample is left as it is: a training task

    def offending(rows: np.ndarray) -> np.ndarray:
        return heldout.contains(*mapped_rooms(doors[rows], target[rows], None if tables is None else tables[rows],
                                              None if turns is None else turns[rows]))

    def redraw(rows: np.ndarray) -> None:
        if tables is not None:
            tables[rows] = colour_tables(len(rows), rng)
        if turns is not None:
            turns[rows] = rng.integers(4, size=len(rows))

    redraw_until_allowed(offending, redraw, n, "samples")
    return tables, turns


def rotate(observations: np.ndarray, quarter_turns: np.ndarray) -> np.ndarray:
    """Turn each (9, 9, 3) observation k quarter turns clockwise (``observation.rotate_clockwise``)."""
    out = observations.copy()
    for k in range(1, 4):
        rows = quarter_turns == k
        if rows.any():
            turned = np.rot90(observations[rows], k=k, axes=(1, 2)).copy()
            agent = turned[..., 0] == AGENT_TILE
            turned[..., 2] = np.where(agent, (turned[..., 2] + k) % 4, turned[..., 2])
            out[rows] = turned
    return out


def augment(
    observations: np.ndarray, sample_of_row: np.ndarray, n_samples: int, config: AugmentationConfig,
    heldout: HeldoutRooms, rng: np.random.Generator,
) -> np.ndarray:
    """Apply one random draw per sample to its rows of ``observations`` (N, 9, 9, 3); no draw
    maps a sample's room (read from its first row) onto a held-out task."""
    doors = np.zeros((n_samples, 4), dtype=np.int64)
    target = np.full(n_samples, -1)  # a sample without rows: nothing to check
    samples, first_rows = np.unique(sample_of_row, return_index=True)
    doors[samples], target[samples] = rooms(observations[first_rows])
    tables, turns = draw_augmentations(doors, target, config, heldout, rng)
    if tables is not None:
        observations = permute_colours(observations, tables[sample_of_row])
    if turns is not None:
        observations = rotate(observations, turns[sample_of_row])
    return observations
