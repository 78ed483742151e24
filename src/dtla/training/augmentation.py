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
"""

from __future__ import annotations

import numpy as np
from minigrid.core.constants import OBJECT_TO_IDX

from dtla.config import AugmentationConfig
from dtla.envs.colours import constants
from dtla.envs.gotodoor import AGENT_TILE, CENTRE
from dtla.envs.tasks import DOOR_POSITIONS, TRAINING_COLOURS

TRAINING_COLOUR_IDS = np.array([constants.COLOR_TO_IDX[c] for c in TRAINING_COLOURS])
_BALL_TILE = OBJECT_TO_IDX["ball"]
_COLOURED_TILES = np.array([OBJECT_TO_IDX["door"], _BALL_TILE])
_N_COLOURS = 8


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
    rng: np.random.Generator,
) -> np.ndarray:
    """Apply one random draw per sample to its rows of ``observations`` (N, 9, 9, 3)."""
    if config.colour_permutation:
        observations = permute_colours(observations, colour_tables(n_samples, rng)[sample_of_row])
    if config.rotation:
        observations = rotate(observations, rng.integers(4, size=n_samples)[sample_of_row])
    return observations
