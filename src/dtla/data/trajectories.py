"""The trajectory store: expert trajectories on disk and the loaders that hand them out.

## On-disk format (``.npz``, uncompressed so that 10k trajectories load in well under 2 s)
| array | shape | dtype | meaning |
|---|---|---|---|
| ``format_version`` | () | int64 | :data:`FORMAT_VERSION`; a mismatch is refused |
| ``observations`` | (sum(T_i + 1), 9, 9, 3) | uint8 | every trajectory's T_i + 1 observations, concatenated |
| ``actions`` | (sum(T_i),) | int8 | the true action of each transition |
| ``rewards`` | (sum(T_i),) | float32 | reward of each transition |
| ``lengths`` | (N,) | int32 | T_i, transitions per trajectory |
| ``door_colours`` | (N, 4) | int8 | the task's door colours (top, right, bottom, left) |
| ``target_door`` | (N,) | int8 | the task's target door, 0-3 |
| ``task_index`` | (N,) | int32 | the task's index in :func:`dtla.envs.all_tasks` of its env |
| ``optimal_return`` | (N,) | float32 | the oracle's best return from the start state |
| ``reset_seed`` | (N,) | int64 | the seed the episode was reset with |

Trajectories of one task are stored next to each other (``trajectories_per_task`` in a row).
Observation i of trajectory n is ``observations[obs_offsets[n] + i]``; transition i is
``actions[transition_offsets[n] + i]`` and goes from observation i to i + 1.

## Unlabelled data
The methods that learn from observation only (the LAM, the Prompt-DTLA policy) must never
read actions: they get an :class:`ObservationTrajectories` from
:meth:`TrajectoryStore.observations_only`, which holds no actions or rewards at all.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dtla.atomic import atomic_path

FORMAT_VERSION = 1
_REQUIRED = (
    "format_version",
    "observations",
    "actions",
    "rewards",
    "lengths",
    "door_colours",
    "target_door",
    "task_index",
    "optimal_return",
    "reset_seed",
)


class DataError(ValueError):
    """A data or model file is missing, truncated, or of an incompatible format."""


@dataclass
class Trajectory:
    """One episode: T + 1 observations, T actions and rewards, and its task."""

    observations: np.ndarray  # (T + 1, 9, 9, 3) uint8
    actions: np.ndarray  # (T,) int8
    rewards: np.ndarray  # (T,) float32
    door_colours: np.ndarray  # (4,) int8
    target_door: int
    task_index: int
    optimal_return: float
    reset_seed: int

    @property
    def length(self) -> int:
        return len(self.actions)

    @property
    def episode_return(self) -> float:
        return float(self.rewards.sum())


def _offsets(lengths: np.ndarray, extra_per_item: int) -> np.ndarray:
    """Start offsets, shape (N + 1,), of items of ``lengths + extra_per_item`` rows each."""
    return np.concatenate([[0], np.cumsum(lengths.astype(np.int64) + extra_per_item)])


@dataclass
class ObservationTrajectories:
    """Observations and tasks only: what the "unlabelled" learners may see."""

    observations: np.ndarray  # (sum(T_i + 1), 9, 9, 3) uint8
    lengths: np.ndarray  # (N,) int32
    door_colours: np.ndarray  # (N, 4) int8
    target_door: np.ndarray  # (N,) int8
    task_index: np.ndarray  # (N,) int32
    obs_offsets: np.ndarray = field(init=False)  # (N + 1,)

    def __post_init__(self) -> None:
        self.obs_offsets = _offsets(self.lengths, 1)

    def __len__(self) -> int:
        return len(self.lengths)

    def trajectory_observations(self, n: int) -> np.ndarray:
        """Observations of trajectory ``n``, shape (T_n + 1, 9, 9, 3)."""
        return self.observations[self.obs_offsets[n] : self.obs_offsets[n + 1]]

    def transition_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """Row indices (o_t, o_t+1) of every transition, each of shape (sum(T_i),)."""
        starts = np.concatenate(
            [np.arange(self.obs_offsets[n], self.obs_offsets[n + 1] - 1) for n in range(len(self))]
        ) if len(self) else np.zeros(0, dtype=np.int64)
        return starts, starts + 1


@dataclass
class TrajectoryStore:
    """All arrays of one trajectory file (see the module docstring for the layout)."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    lengths: np.ndarray
    door_colours: np.ndarray
    target_door: np.ndarray
    task_index: np.ndarray
    optimal_return: np.ndarray
    reset_seed: np.ndarray

    def __post_init__(self) -> None:
        self.obs_offsets = _offsets(self.lengths, 1)
        self.transition_offsets = _offsets(self.lengths, 0)
        n = len(self.lengths)
        consistent = (
            len(self.observations) == self.obs_offsets[-1]
            and len(self.actions) == len(self.rewards) == self.transition_offsets[-1]
            and all(len(a) == n for a in (self.door_colours, self.target_door, self.task_index,
                                            self.optimal_return, self.reset_seed))
        )
        if not consistent:
            raise DataError("trajectory arrays have inconsistent lengths")

    def __len__(self) -> int:
        return len(self.lengths)

    # --- building and saving ------------------------------------------------------------
    @staticmethod
    def from_trajectories(trajectories: list[Trajectory]) -> TrajectoryStore:
        def stack(values, dtype, shape=()):
            return np.asarray(values, dtype=dtype).reshape((len(trajectories), *shape))

        return TrajectoryStore(
            observations=np.concatenate([t.observations for t in trajectories]).astype(np.uint8),
            actions=np.concatenate([t.actions for t in trajectories]).astype(np.int8),
            rewards=np.concatenate([t.rewards for t in trajectories]).astype(np.float32),
            lengths=stack([t.length for t in trajectories], np.int32),
            door_colours=stack([t.door_colours for t in trajectories], np.int8, (4,)),
            target_door=stack([t.target_door for t in trajectories], np.int8),
            task_index=stack([t.task_index for t in trajectories], np.int32),
            optimal_return=stack([t.optimal_return for t in trajectories], np.float32),
            reset_seed=stack([t.reset_seed for t in trajectories], np.int64),
        )

    def save(self, path: str | Path) -> None:
        """Write atomically (temporary file, then rename)."""
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as handle:
                np.savez(handle, format_version=np.int64(FORMAT_VERSION), **self._arrays())

    def _arrays(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name) for name in _REQUIRED if name != "format_version"}

    @staticmethod
    def load(path: str | Path) -> TrajectoryStore:
        """Load a file, refusing a missing, truncated or incompatible one with :class:`DataError`."""
        path = Path(path)
        if not path.is_file():
            raise DataError(f"trajectory file {path} is missing: run `dvc repro dataset`")
        try:
            with np.load(path, allow_pickle=False) as archive:
                missing = [name for name in _REQUIRED if name not in archive.files]
                if missing:
                    raise DataError(f"{path} lacks arrays {missing}: not a trajectory file")
                version = int(archive["format_version"])
                if version != FORMAT_VERSION:
                    raise DataError(
                        f"{path} has format version {version}, this code reads {FORMAT_VERSION}: "
                        "rerun `dvc repro dataset`"
                    )
                arrays = {name: archive[name] for name in _REQUIRED if name != "format_version"}
        except (zipfile.BadZipFile, EOFError, OSError, ValueError) as error:
            if isinstance(error, DataError):
                raise
            raise DataError(f"{path} is truncated or corrupt ({error}): rerun `dvc repro dataset`") from None
        try:
            return TrajectoryStore(**arrays)
        except DataError as error:
            raise DataError(f"{path}: {error}: rerun `dvc repro dataset`") from None

    # --- reading ------------------------------------------------------------------------
    def trajectory(self, n: int) -> Trajectory:
        o0, o1 = self.obs_offsets[n], self.obs_offsets[n + 1]
        t0, t1 = self.transition_offsets[n], self.transition_offsets[n + 1]
        return Trajectory(
            observations=self.observations[o0:o1],
            actions=self.actions[t0:t1],
            rewards=self.rewards[t0:t1],
            door_colours=self.door_colours[n],
            target_door=int(self.target_door[n]),
            task_index=int(self.task_index[n]),
            optimal_return=float(self.optimal_return[n]),
            reset_seed=int(self.reset_seed[n]),
        )

    def returns(self) -> np.ndarray:
        """Episode return of each trajectory, shape (N,)."""
        return np.add.reduceat(self.rewards, self.transition_offsets[:-1]) if len(self) else np.zeros(0)

    def select(self, indices: np.ndarray) -> TrajectoryStore:
        """A new store holding the chosen trajectories, in the given order."""
        return TrajectoryStore.from_trajectories([self.trajectory(int(i)) for i in indices])

    def observations_only(self) -> ObservationTrajectories:
        """The unlabelled view: observations and tasks, no actions or rewards."""
        return ObservationTrajectories(
            observations=self.observations,
            lengths=self.lengths,
            door_colours=self.door_colours,
            target_door=self.target_door,
            task_index=self.task_index,
        )
