"""The N-trajectory subsets of Tables 3-5: one per (seed, N), shared by every method.

The paper draws its unlabelled subsets at random and says no more. How a subset is drawn
decides how many *tasks* it covers, and task diversity decides generalisation (reference
notes: the same BC on 1,000 trajectories of 1,000 tasks scored 0.59, on 125 tasks x 8 0.45).
So a subset spreads over as many tasks as it can while keeping at least
``min_per_task`` trajectories of each (Prompt-DTLA stitches K = 2 of one task): N / 2 random
training tasks x 2 random trajectories of each, up to every task of the dataset
(docs/deviations.md).
"""

from __future__ import annotations

import numpy as np

# A stream of its own, so the subsets do not share random numbers with anything else.
SUBSET_STREAM = 11


def policy_subset(task_index: np.ndarray, n_trajectories: int, seed: int, min_per_task: int = 2) -> np.ndarray:
    """Indices of the seed's ``n_trajectories`` trajectories: whole task groups, sorted.

    ``task_index`` (N_dataset,) names each trajectory's task.
    """
    tasks, inverse = np.unique(task_index, return_inverse=True)
    groups = [np.flatnonzero(inverse == k) for k in range(len(tasks))]
    if not min_per_task <= n_trajectories <= len(task_index):
        raise ValueError(
            f"n_trajectories = {n_trajectories}: allowed {min_per_task}..{len(task_index)} for this dataset"
        )
    n_tasks = min(len(tasks), n_trajectories // min_per_task)
    base, extra = divmod(n_trajectories, n_tasks)
    rng = np.random.default_rng([SUBSET_STREAM, seed, n_trajectories])
    chosen_tasks = np.sort(rng.choice(len(tasks), size=n_tasks, replace=False))
    picked = []
    for rank, task in enumerate(chosen_tasks):
        count = base + (rank < extra)
        if count > len(groups[task]):
            raise ValueError(
                f"n_trajectories = {n_trajectories} needs {count} trajectories of a task that has {len(groups[task])}"
            )
        picked.append(np.sort(rng.choice(groups[task], size=count, replace=False)))
    return np.concatenate(picked)
