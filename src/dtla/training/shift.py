"""Prompts under distribution shift: which demonstration prompts an episode, and where it went.

The paper's future work asks whether Prompt-DTLA generalises under distribution shift between
training and test. In GoToDoor a prompt of the episode's own room ends next to the target door,
so "go where the prompt ended" and "read the target's colour from the prompt" cannot be told
apart. These conditions can (every prompt an expert demonstration of a held-out task):

- ``same_room`` (a): a demonstration of the episode's own task: the reference;
- ``same_wall`` (b): another task whose target door has the episode's target colour on the
  same wall (colour and position agree);
- ``other_wall`` (c): another task whose target door has that colour on another wall (colour
  and position disagree);
- ``turned`` (d): a demonstration of the episode's own task turned by 1, 2 or 3 quarter turns
  with everything in it: an expert trajectory of the turned room (actions are egocentric), the
  same colours in the same cyclic order, the target door on another wall. The turned room is no
  training task and the turned demonstration does not start at the episode's start pose;
- ``cue_conflict`` (e): the ball names one door, the prompt another: a demonstration of another
  room whose target colour is not the ball's but is a door of the episode's room, and whose
  target door stands at a third position (neither the ball's door nor that door). GoToDoorNew's
  targets are all pink, so its episodes draw from GoToDoorRandom's held-out demonstrations;
- ``no_cue`` (f): a test only reading the prompt can pass. The policy sees the room without its
  ball (:class:`WithoutBall`: the centre cell shown empty, as in the reading recipe's training
  frames), so nothing it sees names the target; the env keeps its ball, so the room's dynamics,
  start states and optimal return are those of every other condition. The prompt is a
  demonstration of another room whose target has the episode's target colour on another wall (as
  in (c)), so its colour names the door to reach and its end position another. On GoToDoorNew the
  prompt is another GoToDoorNew room's: find the pink door;
- ``no_prompt``: the same episodes without a prompt, what a model that ignores its prompt does;
- ``no_cue_no_prompt``: (f)'s episodes (the same rooms, the ball hidden from the policy too, the
  same episodes kept) without their prompt, so that (f) against no prompt is paired episode by
  episode. Its
  destination shares name the doors of (f)'s unshown prompt: how often a model that sees no
  prompt goes where the prompt would have pointed.

Every prompt obeys :func:`dtla.training.evaluation.away_from_start` (never from the episode's start
pose), the rule of Table 5's evaluation too. Where an episode went is :func:`destination`, the door
it reached (arrived at facing it and stayed, or ended at), split by :func:`destination_shares` into
the door of the ball's colour, of the prompt's target colour, at the prompt's target position,
another door or none. Pure NumPy:
the stage labels the chosen demonstrations and rolls the episodes out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from dtla.data.trajectories import TrajectoryStore
from dtla.envs import Task, all_tasks
from dtla.envs.gotodoor import GRID_SIZE, door_approach_cell
from dtla.envs.tasks import DOOR_POSITIONS
from dtla.envs.oracle import agent_state
from dtla.training.augmentation import hide_ball, rotate
from dtla.training.evaluation import away_from_start, first_poses
from dtla.training.rollout import BatchPolicy

CONDITIONS = ("same_room", "same_wall", "other_wall", "turned", "cue_conflict", "no_cue", "no_prompt",
              "no_cue_no_prompt")
# The conditions whose episodes are shown a prompt; each no-prompt twin plays the episodes its
# prompted condition keeps, without the prompt.
PROMPTED = ("same_room", "same_wall", "other_wall", "turned", "cue_conflict", "no_cue")
NO_PROMPT_TWIN = {"no_cue_no_prompt": "no_cue"}
# The conditions whose policy sees the room without its ball (:class:`WithoutBall`).
WITHOUT_CUE = ("no_cue", "no_cue_no_prompt")
# Where an episode went (see destination), a partition: the door of the ball's colour, of the
# prompt's target colour (where it differs), at the prompt's target position (where it differs
# from both), another door, none.
DESTINATIONS = ("target", "prompt_colour", "prompt_position", "other_door", "no_door")
NO_DOOR = -1
_APPROACH = tuple(door_approach_cell(d) for d in range(4))
# The heading (0 east, 1 south, 2 west, 3 north) of an agent on a door's approach cell facing the door.
_STEP_HEADING = {(1, 0): 0, (0, 1): 1, (-1, 0): 2, (0, -1): 3}
_FACING = tuple(_STEP_HEADING[(DOOR_POSITIONS[d][0] - _APPROACH[d][0], DOOR_POSITIONS[d][1] - _APPROACH[d][1])]
                for d in range(4))


class WithoutBall:
    """``policy`` shown the room without its ball: every observation it is given passes through
    :func:`dtla.training.augmentation.hide_ball` (the centre cell encoded empty), as lever (i) of
    the reading recipe trains it. The env keeps its ball, an obstacle the agent cannot see: the
    episodes, their dynamics and optimal returns are the plain room's, and the recorded
    observations (which :func:`destination` reads) still show it."""

    def __init__(self, policy: BatchPolicy) -> None:
        self.policy = policy

    def reset(self, episode_ids: np.ndarray) -> None:
        self.policy.reset(episode_ids)

    def act(self, observations: np.ndarray) -> np.ndarray:
        return self.policy.act(hide_ball(observations))


def turn_task(task: Task, quarter_turns: int) -> Task:
    """The task's room turned ``quarter_turns`` clockwise: door i (top, right, bottom, left is
    clockwise order) moves to door i + k."""
    k = quarter_turns % 4
    colours = tuple(task.door_colours[(i - k) % 4] for i in range(4))
    return Task(colours, (task.target_door + k) % 4)  # type: ignore[arg-type]


def turnable_tasks(tasks: Sequence[Task], training_tasks: frozenset[Task]) -> tuple[Task, ...]:
    """The tasks that condition (d) can prompt: those one of whose turns (1-3 quarter turns) is no
    training task."""
    return tuple(task for task in tasks if any(turn_task(task, k) not in training_tasks for k in range(1, 4)))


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


def turn_pose(poses: np.ndarray, quarter_turns: int) -> np.ndarray:
    """(..., 3) agent poses (x, y, heading) in the room turned ``quarter_turns`` clockwise, as
    :func:`~dtla.training.augmentation.rotate` turns an observation: (x, y) -> (8 - y, x), heading + 1
    per quarter turn."""
    x, y, heading = np.moveaxis(np.asarray(poses, dtype=np.int64), -1, 0)
    for _ in range(quarter_turns % 4):
        x, y, heading = GRID_SIZE - 1 - y, x, (heading + 1) % 4
    return np.stack([x, y, heading], axis=-1)


@dataclass(frozen=True)
class PromptPool:
    """The demonstrations prompts are drawn from: each one's room, target door and start pose."""

    door_colours: np.ndarray  # (N, 4) colour ids, top, right, bottom, left
    target_door: np.ndarray  # (N,)
    start_poses: np.ndarray  # (N, 3) x, y, heading of the first observation

    @staticmethod
    def of(store: TrajectoryStore) -> PromptPool:
        return PromptPool(store.door_colours.astype(np.int64), store.target_door.astype(np.int64), first_poses(store))

    def target_colour(self) -> np.ndarray:
        return self.door_colours[np.arange(len(self.target_door)), self.target_door]


@dataclass(frozen=True)
class PromptChoice:
    """For each episode: the pool demonstration that prompts it, the quarter turns it is shown
    turned by (0 but in ``turned``), the door where the shown prompt's target stands and the door
    of the episode's room with the shown prompt's target colour (``NO_DOOR`` if none)."""

    index: np.ndarray  # (E,) -1 where no demonstration fits (a small pool: the tiny pipeline)
    quarter_turns: np.ndarray  # (E,)
    prompt_target_door: np.ndarray  # (E,) -1 without a prompt
    prompt_colour_door: np.ndarray  # (E,) -1 without a prompt


def choose_prompts(condition: str, tasks: list[Task], poses: np.ndarray, pool: PromptPool,
                   rng: np.random.Generator, training_tasks: frozenset[Task] = frozenset()) -> PromptChoice:
    """One prompt per episode (its task and start pose (E, 3)) under ``condition``, uniformly among
    the pool's demonstrations (in ``turned``: the (demonstration, turn) pairs) that fit it, whose
    room as shown is no task of ``training_tasks`` and which as shown do not start at the episode's
    start pose; -1 where none does."""
    if condition not in PROMPTED:
        raise ValueError(f"condition {condition!r}; allowed: {', '.join(PROMPTED)}")
    colour = pool.target_colour()
    heldout = np.array([Task.from_indices(c, t) not in training_tasks
                        for c, t in zip(pool.door_colours, pool.target_door)], dtype=bool)
    turned_poses = [turn_pose(pool.start_poses, k) for k in range(4)]  # each (N, 3)
    chosen, turns = np.full(len(tasks), -1, dtype=np.int64), np.zeros(len(tasks), dtype=np.int64)
    for e, task in enumerate(tasks):
        doors = task.colour_indices().astype(np.int64)
        same_room = (pool.door_colours == doors).all(axis=1)
        same_wall = pool.target_door == task.target_door
        if condition == "turned":
            # The turn is drawn with the demonstration: the filters apply to the room and start as shown.
            pairs = [(n, k) for k in range(1, 4) if turn_task(task, k) not in training_tasks
                     for n in np.flatnonzero(same_room & same_wall & away_from_start(turned_poses[k], poses[e]))]
            if pairs:
                chosen[e], turns[e] = pairs[int(rng.integers(len(pairs)))]
            continue
        same_colour = colour == doors[task.target_door]
        colour_door = colour_doors(colour, doors)
        fits = {"same_room": same_room & same_wall,
                "same_wall": ~same_room & same_colour & same_wall,
                "other_wall": ~same_room & same_colour & ~same_wall,
                # (c)'s prompts: its colour the only cue in a room whose ball the policy does not see.
                "no_cue": ~same_room & same_colour & ~same_wall,
                # The ball's door, the prompt colour's door and the prompt's target position all differ.
                "cue_conflict": ~same_room & (colour_door != NO_DOOR) & (colour_door != task.target_door)
                                & (colour_door != pool.target_door) & ~same_wall}[condition]
        candidates = np.flatnonzero(fits & heldout & away_from_start(pool.start_poses, poses[e]))
        if len(candidates):
            chosen[e] = rng.choice(candidates)
    prompted = chosen >= 0
    target = np.where(prompted, (pool.target_door[chosen] + turns) % 4, NO_DOOR)
    colour_door = np.array([colour_doors(colour[chosen[e]:chosen[e] + 1], tasks[e].colour_indices())[0]
                            if prompted[e] else NO_DOOR for e in range(len(tasks))], dtype=np.int64)
    return PromptChoice(chosen, turns, target, colour_door)


def colour_doors(colours: np.ndarray, doors: np.ndarray) -> np.ndarray:
    """(N,) the door of a room (``doors``: (4,) colour ids) of each colour id, ``NO_DOOR`` where
    the room has none of it."""
    match = np.asarray(colours)[:, None] == np.asarray(doors, dtype=np.int64)[None, :]  # (N, 4)
    return np.where(match.any(axis=1), match.argmax(axis=1), NO_DOOR)


def destination(observations: np.ndarray) -> int:
    """The door (0-3) an episode of (T + 1, 9, 9, 3) observations reached, or ``NO_DOOR``: the first
    door whose approach cell the agent arrives at *facing that door* (by a step or a turn) and
    stays at, still facing it, for its next step; else the door on whose approach cell the episode
    ends (where a success ends it); else none. Walking through an approach cell, or turning on it
    to set off elsewhere (turning through the door's heading included), reaches no door. Calibrated
    on the BFS oracle with epsilon-random actions (docs/deviations.md, tests/test_shift.py): of its
    successful episodes >= 99.6% are classed as the target at epsilon 0.1-0.3."""
    poses = [agent_state(o) for o in observations]
    last = len(poses) - 1
    for t in range(1, last):
        cell, heading = poses[t][:2], poses[t][2]
        if cell in _APPROACH and heading == _FACING[_APPROACH.index(cell)] and poses[t + 1] == poses[t] != poses[t - 1]:
            return _APPROACH.index(cell)
    return _APPROACH.index(poses[last][:2]) if poses[last][:2] in _APPROACH else NO_DOOR


def destination_shares(destinations: np.ndarray, target_doors: np.ndarray, prompt_colour_doors: np.ndarray,
                       prompt_target_doors: np.ndarray) -> dict[str, float]:
    """The share of episodes whose destination is the target (the ball's colour), the door of the
    prompt's target colour (where it differs from the target), the door at the prompt's target
    position (where it differs from both), another door or none (``DESTINATIONS``, a partition).
    A prompt door of ``NO_DOOR`` (no prompt, or its colour absent from the room) matches no door."""
    went = np.asarray(destinations)
    kinds = np.select([went == NO_DOOR, went == np.asarray(target_doors), went == np.asarray(prompt_colour_doors),
                       went == np.asarray(prompt_target_doors)], [4, 0, 1, 2], default=3)
    return {name: float((kinds == i).mean()) for i, name in enumerate(DESTINATIONS)}
