"""Run the seeds of one grid point side by side, so that every core is busy.

On these small models two one-thread processes beat one two-thread process by 1.4-1.7x, so
each job gets its own process and one thread; fewer jobs than workers (one seed alone, or
the third seed on two cores) share out the spare threads, up to the machine's cores. Processes are forked, so a worker
starts in milliseconds and shares the parent's loaded data; the parent runs no torch op
before forking. Each job seeds itself, so results do not depend on scheduling.
"""

from __future__ import annotations

import multiprocessing
import os
from typing import Any, Callable, Sequence

import torch


def threads_per_job(n_jobs: int, workers: int, cores: int | None = None) -> list[int]:
    """Torch threads for each job, in submission order: the ``workers`` threads shared by the
    jobs running at once (fewer jobs than workers, or a last short round, get the spare ones),
    never more than the machine's ``cores``."""
    cores = cores or os.cpu_count() or 1
    processes = max(1, min(workers, n_jobs))
    threads = [max(1, min(workers // processes, cores))] * n_jobs
    last_round = n_jobs % processes
    for i in range(n_jobs - last_round, n_jobs):
        threads[i] = max(1, min(workers // last_round, cores))
    return threads


# The function and jobs of the current map, inherited by forked workers (no pickling of
# closures or data; only job indices and results cross the pipe).
_CURRENT: tuple[Callable[[Any], Any], Sequence[Any], list[int]] | None = None


def _run(index: int) -> Any:
    assert _CURRENT is not None
    function, jobs, threads = _CURRENT
    torch.set_num_threads(threads[index])
    return function(jobs[index])


def map_jobs(function: Callable[[Any], Any], jobs: Sequence[Any], workers: int) -> list[Any]:
    """``[function(job) for job in jobs]``, in ``workers`` processes; results in job order."""
    global _CURRENT
    _CURRENT = (function, jobs, threads_per_job(len(jobs), workers))
    try:
        if workers <= 1 or len(jobs) <= 1 or "fork" not in multiprocessing.get_all_start_methods():
            return [_run(i) for i in range(len(jobs))]
        with multiprocessing.get_context("fork").Pool(min(workers, len(jobs))) as pool:
            return pool.map(_run, range(len(jobs)), chunksize=1)
    finally:
        _CURRENT = None
