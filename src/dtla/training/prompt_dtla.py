"""Prompt-DTLA: training on stitched, latent-labelled trajectories (Algorithm 1, lines 15-22)
and few-shot inference with a prompt (Algorithm 2).

A *segment* is one trajectory's observations o_0..o_T with the latent actions between them,
z_0..z_{T-1} (labelled by the LAM in training and for prompts; predicted, during a rollout,
for the current trajectory). :func:`pack` lays segments out as tokens: token j of a segment
carries o_j, z_{j-1} (a start flag at j = 0), timestep j and the segment's index; its target
is z_j where it exists (the final observation has none, but stays: it shows where the
trajectory ended). Sequences are right-padded: with a causal mask no real token sees padding.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn
from torch.profiler import record_function

from dtla.config import AugmentationConfig, PromptDTLAConfig, resolve_bf16_autocast
from dtla.models.observation import SparseObservations, reference_room, varying_entries
from dtla.models.transformer import PromptTransformer
from dtla.training.augmentation import (
    HeldoutRooms, coloured_cells, colour_tables, door_colours, hide_ball, mapped_rooms, permute_colours,
    recolour_room, redraw_until_allowed, rotate, target_door,
)
from dtla.envs.gotodoor import CENTRE
from minigrid.core.constants import OBJECT_TO_IDX
from dtla.training.optimisers import adamw
from dtla.training.policies import train_with_checkpoints

_PAD_OBSERVATION = reference_room()
BALL_TILE = OBJECT_TO_IDX["ball"]
# Tokens per packed training row: about two stitched sequences of ~16 tokens (K = 2 expert
# trajectories of ~8 observations). Shorter rows make the masked attention cheaper; first-fit
# decreasing keeps them ~96% full (measured at N = 1,000: docs/performance.md).
PACKED_ROW_LENGTH = 32


@dataclass
class Segment:
    observations: np.ndarray  # (T + 1, 9, 9, 3) uint8 (or (t + 1, ...) for a rollout so far)
    latents: np.ndarray  # (T, D) float32: z_j between o_j and o_j+1


@dataclass
class Tokens:
    """A padded batch of token rows (R rows of T tokens), each row one or more sequences."""

    observations: np.ndarray  # (R, T, 9, 9, 3) uint8
    previous_latents: torch.Tensor  # (R, T, D)
    is_start: torch.Tensor  # (R, T) bool
    timesteps: torch.Tensor  # (R, T) int64
    trajectory: torch.Tensor  # (R, T) int64
    targets: torch.Tensor  # (R, T, D)
    has_target: torch.Tensor  # (R, T) bool
    sequence_ids: torch.Tensor | None  # (R, T) which sequence a token belongs to (packed rows); -1 padding
    ends: np.ndarray  # (number of sequences, 2): (row, index) of each sequence's last token
    sparse: SparseObservations | None = None  # ``observations`` as the embedding reads them, if made already
    doors: torch.Tensor | None = None  # (R, T) int64: the target door of each token's room (BatchAssembler)
    target_colours: torch.Tensor | None = None  # (R, T) int64: the colour id of each token's target door (BatchAssembler)


def _placements(lengths: np.ndarray, row_length: int | None) -> list[tuple[int, int]]:
    """(row, offset) of each sequence: one per row, or packed first-fit decreasing (longest
    first, each into the first row with room) into rows of ``row_length``."""
    if row_length is None:
        return [(i, 0) for i in range(len(lengths))]
    free: list[int] = []  # tokens still free in each row
    capacity: list[int] = []
    placements: list[tuple[int, int]] = [(0, 0)] * len(lengths)
    for i in np.argsort(-np.asarray(lengths), kind="stable"):
        n = int(lengths[i])
        row = next((r for r, room in enumerate(free) if room >= n), None)
        if row is None:
            capacity.append(max(row_length, n))
            free.append(capacity[-1])
            row = len(free) - 1
        placements[i] = (row, capacity[row] - free[row])
        free[row] -= n
    return placements


def pack(sequences: Sequence[Sequence[Segment]], latent_dim: int, row_length: int | None = None) -> Tokens:
    """Lay out each sequence of segments as tokens (see the module docstring).

    With ``row_length``, several sequences share a row (sequence packing: a third of a padded
    batch's tokens were padding) and attend only within themselves (``sequence_ids``).
    """
    lengths = np.array([sum(len(s.observations) for s in seq) for seq in sequences])
    placements = _placements(lengths, row_length)
    r = max(row for row, _ in placements) + 1
    t = int(max(offset + n for (_, offset), n in zip(placements, lengths)))
    observations = np.broadcast_to(_PAD_OBSERVATION, (r, t, 9, 9, 3)).copy()
    previous = np.zeros((r, t, latent_dim), dtype=np.float32)
    targets = np.zeros((r, t, latent_dim), dtype=np.float32)
    is_start = np.zeros((r, t), dtype=bool)
    has_target = np.zeros((r, t), dtype=bool)
    timesteps = np.zeros((r, t), dtype=np.int64)
    trajectory = np.zeros((r, t), dtype=np.int64)
    sequence_ids = np.full((r, t), -1, dtype=np.int64)
    ends = np.zeros((len(sequences), 2), dtype=np.int64)
    for i, (seq, (row, at)) in enumerate(zip(sequences, placements)):
        sequence_ids[row, at : at + lengths[i]] = i
        ends[i] = (row, at + lengths[i] - 1)
        for k, segment in enumerate(seq):
            n, m = len(segment.observations), len(segment.latents)
            observations[row, at : at + n] = segment.observations
            is_start[row, at] = True
            previous[row, at + 1 : at + 1 + m] = segment.latents
            targets[row, at : at + m] = segment.latents
            has_target[row, at : at + m] = True
            timesteps[row, at : at + n] = np.arange(n)
            trajectory[row, at : at + n] = k
            at += n
    return Tokens(observations, torch.from_numpy(previous), torch.from_numpy(is_start), torch.from_numpy(timesteps),
                  torch.from_numpy(trajectory), torch.from_numpy(targets), torch.from_numpy(has_target),
                  torch.from_numpy(sequence_ids) if row_length is not None else None, ends)


def model_inputs(tokens: Tokens, device: torch.device | str, observations: np.ndarray | None = None) -> tuple:
    """The transformer's inputs for ``tokens`` on ``device``: observations (``observations``
    replaces ``tokens.observations``, e.g. augmented), previous latents, start flags, timesteps
    and trajectory indices."""
    with record_function("sparse observations"):
        if observations is None and tokens.sparse is not None:
            sparse = tokens.sparse  # made with the batch (BatchAssembler)
        else:
            sparse = SparseObservations.from_numpy(tokens.observations if observations is None else observations)
        sparse = sparse.to(device)
    return (sparse,
            *(x.to(device) for x in (tokens.previous_latents, tokens.is_start, tokens.timesteps, tokens.trajectory)))


def predict(model: PromptTransformer, tokens: Tokens, observations: np.ndarray | None = None,
            standardised: bool = False) -> torch.Tensor:
    """(B, T, D) predicted latents (``standardised``: as the model's standardiser maps them);
    ``observations`` replaces ``tokens.observations`` (augmented)."""
    device = model.start.device
    ids = tokens.sequence_ids.to(device) if tokens.sequence_ids is not None else None
    return model(*model_inputs(tokens, device, observations), ids, standardised=standardised)


@dataclass
class LabelledTrajectories:
    """The unlabelled subset, labelled with the LAM's latents, grouped by task."""

    segments: list[Segment]
    task_groups: list[np.ndarray]  # trajectory indices of each task (>= K each)

    def target_door_groups(self) -> list[np.ndarray]:
        """Trajectory indices by target door (read from each first observation), any task."""
        doors = np.array([target_door(s.observations[0]) for s in self.segments])
        return [np.flatnonzero(doors == door) for door in range(4) if (doors == door).any()]


def stitched_batch(
    segments: Sequence[Segment], groups: Sequence[np.ndarray], batch_size: int, k: int, rng: np.random.Generator,
    across_tasks: bool = False,
) -> list[list[Segment]]:
    """``batch_size`` sequences of K distinct trajectories of one random group (Algorithm 1, 16-19).

    ``groups`` are tasks; or, ``across_tasks``, trajectories of any task with the same target
    door, the first K - 1 recoloured into the last one's room, which makes them K trajectories
    of the last one's task (the colour symmetry; docs/deviations.md, Prompt-DTLA).
    """
    groups = [g for g in groups if len(g) >= k]
    tasks = rng.integers(len(groups), size=batch_size)
    batch = [[segments[i] for i in rng.choice(groups[task], size=k, replace=False)] for task in tasks]
    if across_tasks:
        batch = [[_into_room(s, seq[-1]) for s in seq[:-1]] + [seq[-1]] for seq in batch]
    return batch


def _into_room(segment: Segment, of: Segment) -> Segment:
    """``segment`` recoloured into the room of ``of`` (whose target door must be the same)."""
    doors_to = door_colours(of.observations[0])
    if (door_colours(segment.observations[0]) == doors_to).all():
        return segment
    return Segment(recolour_room(segment.observations, doors_to), segment.latents)


class BatchAssembler:
    """Training batches of stitched sequences laid out as packed tokens, by array arithmetic.

    The same tokens as :func:`stitched_batch` + :func:`pack` + :func:`augment` (tests), without
    a Python loop over sequences or segments: every trajectory's observations and latents are
    flattened once, and a batch is one gather of its tokens' rows. Recolouring a trajectory into
    another room is a map of colours (the four doors of a room have four different colours, and
    the ball shares its target door's), so it and the colour permutation become one colour
    table per segment, applied to the gathered tokens in one pass; padding is not augmented
    (no real token sees it). No draw maps a stitched trajectory's room, after its recolouring
    and its turn, onto one of the ``heldout`` tasks (:mod:`dtla.training.augmentation`).

    With ``colour_pairs`` (the reading recipe, lever (ii)) a sequence is a trajectory of any room
    (the last, the prompted one) after K - 1 trajectories of rooms whose target door is another
    door, each recoloured by swapping its target's colour with the last one's: the trajectories
    share only the target's colour, so neither where the prompt ended nor its room names the
    last one's target; its colour does. ``hidden_ball`` (lever (i)) removes the ball from the last
    trajectory of the sequences it flags (:meth:`tokens`).
    """

    def __init__(self, data: LabelledTrajectories, k: int, across_tasks: bool, heldout: HeldoutRooms,
                 row_length: int = PACKED_ROW_LENGTH, final_token: bool = True, colour_pairs: bool = False):
        segments = data.segments
        self.k, self.across_tasks, self.heldout, self.row_length = k, across_tasks, heldout, row_length
        self.colour_pairs = colour_pairs
        # Without ``final_token``, a sequence's last token (its last trajectory's final
        # observation) is left out: it has no target and no token after it attends to it, so
        # the latent loss and its gradients are the same without it: 6% fewer tokens, 11% fewer
        # packed slots at N = 1,000 (docs/performance.md).
        self.final_token = final_token
        groups = data.target_door_groups() if across_tasks else data.task_groups
        self.groups = [g for g in groups if len(g) >= k]
        if not self.groups:
            raise ValueError(f"no group holds the {k} trajectories a training sequence stitches")
        self.lengths = np.array([len(s.observations) for s in segments])  # T + 1 each
        self.first = np.concatenate([[0], np.cumsum(self.lengths)[:-1]])
        self.observations = np.concatenate([s.observations for s in segments])  # (O, 9, 9, 3)
        self.latent_dim = segments[0].latents.shape[1]
        # Row o holds z_j for observation o = o_j (zeros at each final observation, which has none).
        self.latents = np.zeros((len(self.observations), self.latent_dim), dtype=np.float32)
        self.latents[np.concatenate([f + np.arange(len(s.latents)) for f, s in zip(self.first, segments)])] = (
            np.concatenate([s.latents for s in segments]))
        self.doors = np.stack([door_colours(s.observations[0]) for s in segments]).astype(np.int64)  # (N, 4)
        self.target_doors = np.array([target_door(s.observations[0]) for s in segments], dtype=np.int64)  # (N,)
        # Only these cells can change colour, and only these entries can differ from the
        # reference room, whatever the colour tables (without rotation): the rest is not looked at.
        self.coloured_cells = coloured_cells(self.observations)
        self.varying_entries = varying_entries(self.observations, self.coloured_cells)
        # A hidden ball changes the centre's tile and colour entries too (lever (i)).
        centre = (CENTRE[0] * 9 + CENTRE[1]) * 3
        self.entries_without_ball = np.union1d(self.varying_entries, [centre, centre + 1, centre + 2])
        # The trajectories a colour pair's prompt is drawn from: those whose target is at another door.
        self.other_doors = [np.flatnonzero(self.target_doors != door) for door in range(4)]

    def sample_colour_pairs(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        """(batch_size, K) trajectory indices of lever (ii): the last one uniform over all, each
        earlier one uniform over the trajectories whose target is at another door than the last's."""
        last = rng.integers(len(self.lengths), size=batch_size)
        out = np.empty((batch_size, self.k), dtype=np.int64)
        out[:, -1] = last
        self.draw_prompts(out, np.arange(batch_size), rng)
        return out

    def draw_prompts(self, trajectories: np.ndarray, rows: np.ndarray, rng: np.random.Generator) -> None:
        """Draw the K - 1 prompts of ``rows`` of ``trajectories`` (B, K) again (lever (ii)), in place."""
        doors = self.target_doors[trajectories[rows, -1]]
        for door in range(4):
            of_door = rows[doors == door]
            pool = self.other_doors[door]
            if len(of_door) and len(pool) == 0:
                raise ValueError(f"no trajectory has its target at another door than door {door}: colour pairs "
                                 "need targets at two doors at least")
            trajectories[of_door, :-1] = pool[rng.integers(len(pool), size=(len(of_door), self.k - 1))]

    def sample(self, batch_size: int, rng: np.random.Generator) -> np.ndarray:
        """(batch_size, K) trajectory indices: K distinct ones of one random group per sequence
        (Algorithm 1, 16-19); with ``colour_pairs``, :meth:`sample_colour_pairs`."""
        if self.colour_pairs:
            return self.sample_colour_pairs(batch_size, rng)
        sizes = np.array([len(g) for g in self.groups])
        group = rng.integers(len(self.groups), size=batch_size)
        # K distinct positions in each group: the i-th drawn among the n - i not yet taken,
        # then moved past the taken ones (smallest first), which keeps every K-subset equally likely.
        draws = np.floor(rng.random((batch_size, self.k)) * (sizes[group, None] - np.arange(self.k))).astype(np.int64)
        positions = np.zeros_like(draws)
        for i in range(self.k):
            position = draws[:, i].copy()
            taken = np.sort(positions[:, :i], axis=1)
            for j in range(i):
                position += position >= taken[:, j]
            positions[:, i] = position
        offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        return np.concatenate(self.groups)[offsets[group, None] + positions]

    def colour_tables(self, trajectories: np.ndarray, permutation: np.ndarray | None = None) -> np.ndarray:
        """(B, K, 8) colour maps: each segment into its sequence's last room (across tasks), or
        with ``colour_pairs`` each earlier segment's target colour swapped with the last one's;
        then the sequence's (B, 8) colour ``permutation`` (if any)."""
        b, k = trajectories.shape
        tables = np.tile(np.arange(8), (b, k, 1))
        if self.colour_pairs:
            doors = self.doors[trajectories]  # (B, K, 4)
            colour = np.take_along_axis(doors, self.target_doors[trajectories][..., None], axis=2)[..., 0]  # (B, K)
            own, last = colour[:, :-1], np.broadcast_to(colour[:, -1:], (b, k - 1))
            rows, segment = np.meshgrid(np.arange(b), np.arange(k - 1), indexing="ij")
            tables[rows, segment, own] = last
            tables[rows, segment, last] = own
        elif self.across_tasks:
            rows = np.arange(b)[:, None, None]
            segment = np.arange(k)[None, :, None]
            tables[rows, segment, self.doors[trajectories]] = self.doors[trajectories[:, -1]][:, None, :]
        if permutation is not None:
            tables = np.take_along_axis(permutation[:, None, :], tables, axis=2)
        return tables

    def draws(self, trajectories: np.ndarray, augmentation: AugmentationConfig, rng: np.random.Generator,
              segment_turn_probability: float = 0.0) -> tuple[np.ndarray, np.ndarray | None]:
        """The (B, K, 8) colour tables and the quarter turns ((B,) per sequence, (B, K) per
        stitched trajectory, or None) of a batch of (B, K) trajectories: a colour permutation
        and a turn per sequence (as ``augmentation`` asks), and with ``segment_turn_probability``
        a turn of each stitched trajectory of its own (:func:`segment_turns`). A sequence one of
        whose trajectories would land in a held-out room draws all of them again."""
        b, k = trajectories.shape
        permutation = colour_tables(b, rng) if augmentation.colour_permutation else None
        sequence_turns = rng.integers(4, size=b) if augmentation.rotation else None
        own = segment_turns((b, k), segment_turn_probability, rng) if segment_turn_probability > 0 else None

        def turns_of(rows: np.ndarray) -> np.ndarray | None:
            if own is None:
                return None if sequence_turns is None else sequence_turns[rows]
            return own[rows] if sequence_turns is None else (own[rows] + sequence_turns[rows, None]) % 4

        def offending(rows: np.ndarray) -> np.ndarray:
            turns = turns_of(rows)
            chosen = trajectories[rows]
            turns = turns[:, None].repeat(k, axis=1) if turns is not None and turns.ndim == 1 else turns
            doors, target = mapped_rooms(self.doors[chosen], self.target_doors[chosen],
                                         self.colour_tables(chosen, None if permutation is None else permutation[rows]),
                                         turns)
            return self.heldout.contains(doors, target).any(axis=1)

        def redraw(rows: np.ndarray) -> None:
            if self.colour_pairs:
                self.draw_prompts(trajectories, rows, rng)
            if permutation is not None:
                permutation[rows] = colour_tables(len(rows), rng)
            if sequence_turns is not None:
                sequence_turns[rows] = rng.integers(4, size=len(rows))
            if own is not None:
                own[rows] = segment_turns((len(rows), k), segment_turn_probability, rng)

        if permutation is not None or sequence_turns is not None or own is not None or self.colour_pairs:
            redraw_until_allowed(offending, redraw, b, "stitched sequences")
        return self.colour_tables(trajectories, permutation), turns_of(np.arange(b))

    def tokens(self, trajectories: np.ndarray, tables: np.ndarray, quarter_turns: np.ndarray | None = None,
               hidden_ball: np.ndarray | None = None, ball_offset: np.ndarray | None = None) -> Tokens:
        """The packed tokens of (B, K) trajectories, each segment recoloured by its (8,) table
        of ``tables`` (B, K, 8) and each sequence turned ``quarter_turns`` (B,) clockwise, or each
        segment by its own of ``quarter_turns`` (B, K); the last trajectory of each sequence that
        ``hidden_ball`` (B,) flags without its ball, and of each with a ``ball_offset`` (B,) k > 0
        with its ball in the colour of the door k doors on from its target (after its table)."""
        b, k = trajectories.shape
        segment_lengths = self.lengths[trajectories]  # (B, K) observations
        if not self.final_token:
            segment_lengths = segment_lengths - np.eye(k, dtype=segment_lengths.dtype)[-1]  # tokens: the last one less
        sequence_lengths = segment_lengths.sum(axis=1)
        placements = np.array(_placements(sequence_lengths, self.row_length))  # (B, 2) row, offset
        rows, width = int(placements[:, 0].max()) + 1, int((placements[:, 1] + sequence_lengths).max())
        flat_lengths = segment_lengths.reshape(-1)  # segments in sequence order
        n = int(flat_lengths.sum())
        segment_of = np.repeat(np.arange(b * k), flat_lengths)  # each token's segment
        segment_starts = np.concatenate([[0], np.cumsum(flat_lengths)[:-1]])
        position = np.arange(n) - segment_starts[segment_of]  # timestep within its trajectory
        sequence_of = segment_of // k
        sequence_starts = segment_starts[::k]
        column = placements[sequence_of, 1] + np.arange(n) - sequence_starts[sequence_of]
        destination = placements[sequence_of, 0] * width + column  # flat index of a (rows, width) grid
        source = self.first[trajectories.reshape(-1)][segment_of] + position
        last = position == self.lengths[trajectories.reshape(-1)][segment_of] - 1  # a final observation

        observations = permute_colours(self.observations[source], tables.reshape(b * k, 8)[segment_of],
                                       self.coloured_cells)
        entries = self.varying_entries
        if hidden_ball is not None and hidden_ball.any():
            observations = hide_ball(observations, hidden_ball[sequence_of] & (segment_of % k == k - 1))
            entries = self.entries_without_ball
        if ball_offset is not None and ball_offset.any():
            flat_of = trajectories.reshape(-1)[segment_of]
            colours_now = np.take_along_axis(tables.reshape(b * k, 8)[segment_of], self.doors[flat_of], axis=1)  # (n, 4)
            other = (self.target_doors[flat_of] + ball_offset[sequence_of]) % 4
            recoloured = (ball_offset[sequence_of] > 0) & (segment_of % k == k - 1)
            recoloured &= observations[:, CENTRE[0], CENTRE[1], 0] == BALL_TILE  # the hidden have none
            observations[recoloured, CENTRE[0], CENTRE[1], 1] = colours_now[np.arange(len(other)), other][recoloured]
        if quarter_turns is not None:
            # One turn per sequence (B,), or one per stitched trajectory (B, K): the turned recipe.
            turns_of = quarter_turns[sequence_of] if quarter_turns.ndim == 1 else quarter_turns.reshape(-1)[segment_of]
            observations = rotate(observations, turns_of)
            entries = None  # a turned room changes other cells
        grid = np.broadcast_to(_PAD_OBSERVATION, (rows * width, 9, 9, 3)).copy()
        grid[destination] = observations

        def laid_out(values: np.ndarray, fill=0) -> np.ndarray:
            out = np.full((rows * width, *values.shape[1:]), fill, dtype=values.dtype)
            out[destination] = values
            return out.reshape(rows, width, *values.shape[1:])

        # A final observation's row of self.latents is zeros, which is what a token without a
        # target, or the first token's missing previous latent (the row before it), must carry.
        targets = self.latents[source]
        previous = self.latents[source - 1]
        ends = np.stack([placements[:, 0], placements[:, 1] + sequence_lengths - 1], axis=1)
        # The target door of each token's room: recolouring keeps it, a turn of k moves it k doors on.
        doors = self.target_doors[trajectories.reshape(-1)][segment_of]
        # Each segment's target colour after its table (a turn moves doors, not colours).
        flat = trajectories.reshape(-1)
        colours = tables.reshape(b * k, 8)[np.arange(b * k), self.doors[flat, self.target_doors[flat]]][segment_of]
        if quarter_turns is not None:
            doors = (doors + turns_of) % 4
        return Tokens(grid.reshape(rows, width, 9, 9, 3), torch.from_numpy(laid_out(previous)),
                      torch.from_numpy(laid_out(position == 0, False)), torch.from_numpy(laid_out(position)),
                      torch.from_numpy(laid_out(segment_of % k)), torch.from_numpy(laid_out(targets)),
                      torch.from_numpy(laid_out(~last, False)), torch.from_numpy(laid_out(sequence_of, -1)),
                      ends.astype(np.int64), SparseObservations.from_numpy(grid, entries),
                      torch.from_numpy(laid_out(doors, 0)), torch.from_numpy(laid_out(colours, 0)))

    def batch(self, batch_size: int, augmentation: AugmentationConfig, rng: np.random.Generator,
              segment_turn_probability: float = 0.0, hidden_ball_share: float = 0.0,
              conflicting_ball_share: float = 0.0) -> Tokens:
        """A training batch: sampled, recoloured, augmented and packed. With
        ``segment_turn_probability`` p, each stitched trajectory is, with probability p, turned by
        its own 1-3 quarter turns after the recolouring: trajectories of rooms turned against each
        other, which share the target's colour but not its position (the turned recipe). With
        ``hidden_ball_share``, that share of the sequences (each with that probability) shows its
        last trajectory without the ball (the reading recipe's lever (i)); with
        ``conflicting_ball_share``, another share (drawn apart) shows it with its ball in the colour
        of another door of its room, 1-3 doors on (lever (i'))."""
        trajectories = self.sample(batch_size, rng)
        draws = self.draws(trajectories, augmentation, rng, segment_turn_probability)
        hidden = conflicting = None
        if hidden_ball_share > 0 or conflicting_ball_share > 0:
            draw = rng.random(batch_size)
            hidden = draw < hidden_ball_share
            conflicting = np.where((draw >= hidden_ball_share) & (draw < hidden_ball_share + conflicting_ball_share),
                                   rng.integers(1, 4, size=batch_size), 0)
        return self.tokens(trajectories, *draws, hidden_ball=hidden, ball_offset=conflicting)


def segment_turns(shape: tuple[int, ...], probability: float, rng: np.random.Generator) -> np.ndarray:
    """Quarter turns of the turned recipe's stitched trajectories: with ``probability`` a turn
    of 1, 2 or 3 quarters (equally likely), else 0; so ``probability`` is the share turned."""
    return rng.integers(1, 4, size=shape) * (rng.random(shape) < probability)


@dataclass(frozen=True)
class SegmentTurns:
    """The turned recipe: each stitched trajectory turned by its own 1-3 quarter turns with
    ``probability``, reached linearly over the first ``curriculum_fraction`` of the updates (a
    curriculum from same-room to turned pairs; 0: from the first update)."""

    probability: float
    curriculum_fraction: float = 0.0
    door_weight: float = 0.0  # the door head's loss weight (needs a model with door_head)

    def probability_at(self, step: int, total: int) -> float:
        ramp = self.curriculum_fraction * total
        return self.probability if ramp <= 0 else self.probability * min(1.0, step / ramp)


@dataclass(frozen=True)
class ReadingLevers:
    """The reading recipe's training levers (``prompt_dtla_reading``; (v), the checkpoint
    selection, is the stage's): (i) ``hidden_ball_share`` of the sequences show their last
    trajectory without the ball; (ii) ``colour_pairs``: prompts of other rooms sharing only the
    target's colour (:class:`BatchAssembler`); (iii) ``prompted_loss``: the latent loss on the
    last trajectory only; (iv) ``colour_head_weight``: the weight of the colour head's loss."""

    hidden_ball_share: float = 0.0
    colour_pairs: bool = False
    prompted_loss: bool = False
    colour_head_weight: float = 0.0
    conflicting_ball_share: float = 0.0  # (i'): the last trajectory's ball in another door's colour


def loss_mask(tokens: Tokens, prompted_only: bool) -> torch.Tensor:
    """(R, T) the tokens whose latent counts in the loss: every one with a target, or with
    ``prompted_only`` those of each sequence's last trajectory alone (lever (iii); Prompt-DT's loss
    on the query segment): the first trajectory, with no prompt before it, teaches nothing of reading."""
    mask = tokens.has_target
    if prompted_only:
        if tokens.sequence_ids is None:  # one sequence per row (padding has trajectory 0)
            last = tokens.trajectory.max(dim=1, keepdim=True).values.expand_as(tokens.trajectory)
        else:  # packed rows: the largest trajectory index of each token's sequence
            ids, real = tokens.sequence_ids, tokens.sequence_ids >= 0
            largest = torch.zeros(int(ids.max()) + 1, dtype=tokens.trajectory.dtype)
            largest = largest.scatter_reduce(0, ids[real], tokens.trajectory[real], "amax")
            last = largest[ids.clamp(min=0)]
        mask = mask & (tokens.trajectory == last)
    return mask


def prompt_ends(tokens: Tokens) -> torch.Tensor:
    """(R, T) each prompt's last token (a final observation of a trajectory before the last of its
    sequence): by the causal mask, it has seen the whole prompt and nothing after it."""
    real = tokens.sequence_ids >= 0 if tokens.sequence_ids is not None else torch.ones_like(tokens.has_target)
    following = torch.zeros_like(tokens.is_start)
    following[:, :-1] = tokens.is_start[:, 1:] & real[:, 1:]  # the next token starts a trajectory of this row
    if tokens.sequence_ids is not None:
        following[:, :-1] &= tokens.sequence_ids[:, 1:] == tokens.sequence_ids[:, :-1]
    return following & real & ~tokens.has_target


def training_loss(model: PromptTransformer, tokens: Tokens, bf16_autocast: bool,
                  door_weight: float = 0.0, levers: ReadingLevers = ReadingLevers()) -> torch.Tensor:
    """Algorithm 1, line 21: the MSE between predicted and LAM latents, both standardised, at
    every token that has a target (with ``levers.prompted_loss``, of the last trajectory only:
    :func:`loss_mask`). With ``bf16_autocast`` the matrix products run in bf16 (fp32 weights,
    attention and loss: docs/performance.md). With ``door_weight``, plus that times the
    cross-entropy of the door head (which door of its room is the target) at every token. With
    ``levers.colour_head_weight``, plus that times the cross-entropy of the colour head at each
    prompt's last token (:func:`prompt_ends`): the prompt's target colour, read from the prompt."""
    device = model.start.device
    ids = tokens.sequence_ids.to(device) if tokens.sequence_ids is not None else None
    colour_weight = levers.colour_head_weight
    with torch.autocast(device.type, dtype=torch.bfloat16, enabled=bf16_autocast):
        if colour_weight > 0 or door_weight > 0:
            features = model.features(*model_inputs(tokens, device), ids)  # (B, T, C)
            predicted = model.head(features)
        else:
            predicted = predict(model, tokens, standardised=True)  # (B, T, D)
    with record_function("head and loss"):
        target = model.latents.standardise(tokens.targets.to(device))
        error = ((predicted.float() - target) ** 2).mean(dim=-1)  # (B, T)
        loss = error[loss_mask(tokens, levers.prompted_loss).to(device)].mean()
        if door_weight > 0:
            real = tokens.sequence_ids.to(device) >= 0
            door_logits = model.door(features)
            loss = loss + door_weight * F.cross_entropy(door_logits.float()[real], tokens.doors.to(device)[real])
        if colour_weight > 0:
            ends = prompt_ends(tokens).to(device)
            if ends.any():
                logits = model.colour(features).float()[ends]
                loss = loss + colour_weight * F.cross_entropy(logits, tokens.target_colours.to(device)[ends])
        return loss


def train_prompt_dtla(
    model: PromptTransformer,
    data: LabelledTrajectories,
    config: PromptDTLAConfig,
    seed: int,
    checkpoint_steps: list[int],
    on_checkpoint: Callable[[int, nn.Module], None],
    heldout: HeldoutRooms,
    device: str = "cpu",
    turns: SegmentTurns | None = None,
    levers: ReadingLevers = ReadingLevers(),
) -> PromptTransformer:
    """MSE between predicted and LAM latents (standardised) at every token that has one
    (Algorithm 1, line 21); sequences stitched within tasks, or across tasks with the same
    target door (``config.stitch_across_tasks``); with ``turns``, the turned recipe's stitched
    trajectories turned against each other; with ``levers``, the reading recipe's; never a room
    of the ``heldout`` tasks."""
    torch.manual_seed(seed)
    rng = np.random.default_rng([seed, 2])
    model.latents.fit(torch.from_numpy(np.concatenate([s.latents for s in data.segments])))
    model.to(device)
    optimiser = adamw(model, config.learning_rate, config.weight_decay)
    # The door head's loss reads every token, the latent loss only tokens before a sequence's last.
    door_weight = turns.door_weight if turns is not None else 0.0
    assembler = BatchAssembler(data, config.stitched_trajectories, config.stitch_across_tasks, heldout,
                               final_token=door_weight > 0, colour_pairs=levers.colour_pairs)
    bf16 = resolve_bf16_autocast(config.bf16_autocast, torch.device(device).type)

    total, step = checkpoint_steps[-1], iter(range(1, checkpoint_steps[-1] + 1))

    def batch_loss() -> torch.Tensor:
        p = turns.probability_at(next(step), total) if turns is not None else 0.0
        door_weight = turns.door_weight if turns is not None else 0.0
        tokens = assembler.batch(config.batch_size, config.augmentation, rng, p, levers.hidden_ball_share,
                                 levers.conflicting_ball_share)
        return training_loss(model, tokens, bf16, door_weight, levers)

    return train_with_checkpoints(model, optimiser, batch_loss, checkpoint_steps, on_checkpoint)


@torch.no_grad()
def teacher_forced_accuracy(model: PromptTransformer, decoder: nn.Module, demonstrations: Sequence[Segment],
                            tasks: np.ndarray, actions: Sequence[np.ndarray], batch: int = 256) -> dict[str, float | None]:
    """How well the model predicts the LAM's latents of held-out demonstrations given the true
    history (teacher forcing), each after another demonstration of its task as its prompt (the
    next of the task, cyclically), as at run time. ``teacher_forced_code_accuracy``: the share of
    the demonstrations' transitions where the prediction, snapped to the nearest code, is the
    LAM's code (None for continuous latents: no codes); ``teacher_forced_action_accuracy``: where
    the decoder maps it to the true action. Beside the decoder's own accuracy (Table 1), it tells
    whether a policy falls for the latents it learnt or for its decoder."""
    model.eval()
    decoder.eval()
    sequences, owners = [], []
    for task in np.unique(tasks):
        members = np.flatnonzero(tasks == task)
        for i, member in enumerate(members if len(members) > 1 else []):
            sequences.append([demonstrations[members[(i + 1) % len(members)]], demonstrations[member]])
            owners.append(member)
    if not sequences:
        raise ValueError("teacher forcing needs a task with two demonstrations; none has")
    codes, hits, total = len(model.latents.codes) > 0, np.zeros(2), 0
    for start in range(0, len(sequences), batch):
        tokens = pack(sequences[start : start + batch], model.config.latent_dim)  # one sequence per row
        own = tokens.has_target & (tokens.trajectory == 1)  # the demonstration's transitions, in order
        snapped = model.latents.snap(predict(model, tokens)[own.to(model.start.device)]).cpu()
        true_actions = torch.from_numpy(np.concatenate([actions[m] for m in owners[start : start + batch]]))
        hits += [(snapped == tokens.targets[own]).all(dim=-1).sum().item() if codes else 0,
                 (decoder(snapped).argmax(dim=1) == true_actions).sum().item()]
        total += len(true_actions)
    return {"teacher_forced_code_accuracy": float(hits[0] / total) if codes else None,
            "teacher_forced_action_accuracy": float(hits[1] / total)}


class PromptDTLAPolicy:
    """Algorithm 2 for a batch of episodes: each episode's prompt (or none), then its own history
    with the latents predicted so far; the decoder maps each predicted latent to an action.

    The prompts go through the transformer once per episode batch and every step adds one token
    per episode to a key-value cache (:class:`KVCache`): the same predictions as re-running the
    whole sequence each step (tests/test_policies.py), at a fraction of the cost.
    """

    def __init__(self, model: PromptTransformer, decoder: nn.Module, prompts: Sequence[Segment | None]) -> None:
        self.model, self.decoder, self.prompts = model.eval(), decoder.eval(), prompts
        self.latent_dim = model.config.latent_dim
        self.device = model.start.device

    @torch.no_grad()
    def reset(self, episode_ids: np.ndarray) -> None:
        prompts = [self.prompts[i] for i in episode_ids]
        prompted = [i for i, prompt in enumerate(prompts) if prompt is not None]
        longest = max((len(prompts[i].observations) for i in prompted), default=0)
        self.cache = self.model.empty_cache(len(prompts), longest + self.model.config.max_timestep)
        if prompted:
            tokens = pack([[prompts[i]] for i in prompted], self.latent_dim)
            lengths = torch.tensor([len(prompts[i].observations) for i in prompted], device=self.device)
            self.model.prefill(self.cache, torch.tensor(prompted, device=self.device), lengths,
                               *model_inputs(tokens, self.device))
        # The episode's own trajectory follows its prompt: trajectory index 1, or 0 without one.
        self.trajectory = torch.tensor([[int(p is not None)] for p in prompts], device=self.device)
        self.previous = torch.zeros(len(prompts), 1, self.latent_dim, device=self.device)
        self.timestep = 0

    @torch.no_grad()
    def act(self, observations: np.ndarray) -> np.ndarray:
        b = len(observations)
        full = lambda value, dtype: torch.full((b, 1), value, dtype=dtype, device=self.device)  # noqa: E731
        predicted = self.model.step(self.cache, SparseObservations.from_numpy(observations).to(self.device),
                                    self.previous, full(self.timestep == 0, torch.bool),
                                    full(self.timestep, torch.long), self.trajectory)
        latent = self.model.latents.snap(predicted)  # a latent action is a code (docs/deviations.md)
        self.previous = latent[:, None]
        self.timestep += 1
        return self.decoder(latent.cpu()).argmax(dim=1).numpy()
