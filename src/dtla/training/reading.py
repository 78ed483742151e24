"""The reading recipe's checkpoint selection (lever (v)): cue-conflict episodes beside the return.

A checkpoint chosen by its same-room return alone is the one that best follows the ball or the
prompt's end position, whichever the model uses (docs/deviations.md, "Does it read its prompt?").
Lever (v) adds the share of the selection episodes that, prompted under cue conflict (condition
(e) of :mod:`dtla.training.shift`: the prompt's target colour names another door than the ball,
and the prompt's target stands at a third door), go first to the prompt's colour. The episodes
are the selection episodes themselves (``evaluation_plan``'s checkpoint episodes, so they follow
its split of the held-out tasks), and the prompts are drawn from the demonstrations of those
episodes' tasks only, never of the others.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from dtla.data.trajectories import TrajectoryStore
from dtla.envs import Task
from dtla.training.evaluation import demonstrations_of, start_poses
from dtla.training.rollout import BatchPolicy, EpisodeSpec, run_episodes
from dtla.training.shift import PromptPool, choose_prompts, destination, destination_shares

# The seed stream of the selection's cue-conflict prompts (beside evaluation's 0-3 and the shift study's 5-6).
CONFLICT_STREAM = 7


@dataclass(frozen=True)
class ConflictEpisodes:
    """Selection episodes prompted under cue conflict, with the doors the shares need."""

    specs: list[EpisodeSpec]
    prompt_index: np.ndarray  # (E,) each episode's prompt in the pool store
    prompt_colour_door: np.ndarray  # (E,) the episode's door of the prompt's target colour
    prompt_target_door: np.ndarray  # (E,) where the prompt's target stands

    def shares(self, policy: BatchPolicy, max_steps: int) -> dict[str, float]:
        """Where the episodes went (``shift.DESTINATIONS``) under ``policy`` (built with the prompts)."""
        episodes = run_episodes(policy, self.specs, batch_size=len(self.specs), max_steps=max_steps)
        return destination_shares(np.array([destination(e.observations) for e in episodes]),
                                  np.array([s.task.target_door for s in self.specs]), self.prompt_colour_door,
                                  self.prompt_target_door)


def conflict_episodes(specs: Sequence[EpisodeSpec], store: TrajectoryStore, prompt_tasks: Sequence[Task],
                      training_tasks: frozenset[Task], seed: int) -> ConflictEpisodes:
    """The selection episodes ``specs`` that can be prompted under cue conflict from ``store``'s
    demonstrations (GoToDoorRandom's) of ``prompt_tasks`` (the selection's GoToDoorRandom tasks),
    each with its prompt: the same for every checkpoint."""
    allowed = demonstrations_of("GoToDoorRandom", store, prompt_tasks)
    if len(allowed) == 0 or not specs:  # no demonstration to prompt from: no bonus (a tiny split)
        none = np.zeros(0, dtype=np.int64)
        return ConflictEpisodes([], none, none, none)
    pool = PromptPool.of(store.select(allowed))
    rng = np.random.default_rng([CONFLICT_STREAM, seed, len(specs)])
    choice = choose_prompts("cue_conflict", [s.task for s in specs], start_poses(specs), pool, rng, training_tasks)
    kept = np.flatnonzero(choice.index >= 0)
    return ConflictEpisodes([specs[i] for i in kept], allowed[choice.index[kept]], choice.prompt_colour_door[kept],
                            choice.prompt_target_door[kept])


def conflict_bonus(episodes: dict[str, ConflictEpisodes], policy_for: Callable[[object, ConflictEpisodes], BatchPolicy],
                   weight: float, max_steps: int) -> Callable[[object, str], float]:
    """``Evaluator.selection_bonus``: ``weight`` x the share of an env's cue-conflict selection
    episodes that go first to the prompt's colour (0 where the env has none)."""

    def bonus(model: object, env: str) -> float:
        played = episodes[env]
        if not played.specs:
            return 0.0
        return weight * played.shares(policy_for(model, played), max_steps)["prompt_colour"]

    return bonus
