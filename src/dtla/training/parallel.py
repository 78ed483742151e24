"""Run the seeds of one grid point side by side, so that every core is busy.

On these small models two one-thread processes beat one two-thread process by 1.4-1.7x, so
each job gets its own process and one thread; fewer jobs than workers (one seed alone, or
the third seed on two cores) share out the spare threads, up to the machine's cores. On a CPU the
processes are forked, so a worker starts in milliseconds and shares the parent's loaded data; the
parent runs no torch op before forking. CUDA cannot be initialised again in a forked child (the
parent has asked the driver for its devices, ``dtla.config.resolve_device``), so on CUDA the
workers are started with ``spawn``: each imports torch afresh (about 2 s) and receives the job
function and its data pickled (cloudpickle: the stages' jobs are closures). Each job seeds
itself, so results do not depend on scheduling.

Where the jobs run is the machine's business, not the experiment's, so it is set in the
environment, not in ``params.yaml`` (a change reruns nothing; like ``dvc repro -j``):
``DTLA_PARALLEL=local`` (the default: the processes above) or ``DTLA_PARALLEL=submitit``, one
submitit job per seed (a SLURM job array where ``sbatch`` exists, else submitit's local
executor; ``DTLA_SUBMITIT_CLUSTER`` forces ``slurm`` or ``local``), its logs and pickles in
``DTLA_SUBMITIT_FOLDER`` (default ``.submitit/`` in the workspace, which a cluster's shared file
system holds for every node), and ``DTLA_SUBMITIT_PARAMETERS``, a JSON object handed to
``executor.update_parameters`` (``{"slurm_partition": "cpu", "timeout_min": 60}``). The stage
waits for every job and fails naming each job that failed.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import torch

from dtla.config import ParamsError

# The fewest processes ``auto`` runs where a stage has that many seeds: on 2 cores, three one-thread
# processes for three seeds beat two (docs/deviations.md: an update at N = 1,000 took 92 ms in each
# of three processes and 66 ms in each of two, so three seeds at once took 9.2 min against 11.9 for
# two and then one on two threads); so oversubscribing a small machine up to three pays.
AUTO_MIN_WORKERS = 3


def resolve_workers(setting: int | str, n_jobs: int, cores: int | None = None) -> int:
    """The processes that run a stage's ``n_jobs`` seeds: ``setting`` itself, or for ``auto`` at
    least min(n_jobs, max(cores, AUTO_MIN_WORKERS)): every seed at once where the machine has a core
    for each (a stage's seven claim seeds at once on seven cores or more), and on a small machine as many as
    measured best (three on two cores, see AUTO_MIN_WORKERS); then one more while a short last round
    would hand its jobs a spare thread (:func:`threads_per_job`): two-thread convolutions are not
    bit-for-bit repeatable (docs/guarantees.md), so under ``auto`` every seed trains on one thread and
    its result does not depend on the machine. Seven seeds on two cores: four processes, then three."""
    if setting != "auto":
        return int(setting)
    cores = cores or os.cpu_count() or 1
    workers = max(1, min(n_jobs, max(cores, AUTO_MIN_WORKERS)))
    while n_jobs % workers and workers // (n_jobs % workers) > 1:
        workers += 1  # ends at n_jobs at the latest (one round)
    return workers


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
# closures or data; only job indices and results cross the pipe), or unpickled by spawned ones.
_CURRENT: tuple[Callable[[Any], Any], Sequence[Any], list[int]] | None = None

BACKENDS = ("local", "submitit")
SUBMITIT_CLUSTERS = ("slurm", "local")
# Where a benchmark asks each stage process to note how long its map of jobs took
# (scripts/measure/repro.py): the stage's wall-clock outside it is start-up, loading and writing.
JOB_TIMES_ENV = "DTLA_JOB_TIMES"


@dataclass(frozen=True)
class Backend:
    """Where a stage's jobs run (:func:`backend_from_environment`)."""

    name: str = "local"
    cluster: str | None = None  # submitit's cluster; None: slurm where sbatch exists, else local
    folder: Path = Path(".submitit")
    parameters: dict[str, Any] = field(default_factory=dict)


def backend_from_environment(environ: dict[str, str] | None = None) -> Backend:
    """The :class:`Backend` the ``DTLA_PARALLEL`` / ``DTLA_SUBMITIT_*`` variables set; a bad
    value raises :class:`ParamsError` naming the variable and what is allowed."""
    environ = os.environ if environ is None else environ
    name = environ.get("DTLA_PARALLEL", "local")
    if name not in BACKENDS:
        raise ParamsError(f"DTLA_PARALLEL = {name!r}; allowed: {', '.join(BACKENDS)}")
    cluster = environ.get("DTLA_SUBMITIT_CLUSTER") or None
    if cluster is not None and cluster not in SUBMITIT_CLUSTERS:
        raise ParamsError(f"DTLA_SUBMITIT_CLUSTER = {cluster!r}; allowed: {', '.join(SUBMITIT_CLUSTERS)} "
                          "(unset: slurm where sbatch exists, else local)")
    raw = environ.get("DTLA_SUBMITIT_PARAMETERS", "{}")
    try:
        parameters = json.loads(raw)
    except json.JSONDecodeError as error:
        raise ParamsError(f"DTLA_SUBMITIT_PARAMETERS = {raw!r} is not JSON ({error}); allowed: a JSON object "
                          "of submitit executor parameters") from None
    if not isinstance(parameters, dict):
        raise ParamsError(f"DTLA_SUBMITIT_PARAMETERS = {raw!r}; allowed: a JSON object of submitit executor parameters")
    return Backend(name, cluster, Path(environ.get("DTLA_SUBMITIT_FOLDER", ".submitit")), parameters)


class JobsFailed(RuntimeError):
    """Jobs of a stage's map failed on the cluster backend; the message names each one."""


def _run(index: int) -> Any:
    assert _CURRENT is not None
    function, jobs, threads = _CURRENT
    torch.set_num_threads(threads[index])
    return function(jobs[index])


def _start_spawned(payload: bytes) -> None:
    global _CURRENT
    import cloudpickle

    _CURRENT = cloudpickle.loads(payload)


def _run_one(function: Callable[[Any], Any], job: Any) -> Any:
    """One job on a cluster node: one thread, as every job under ``auto`` locally."""
    torch.set_num_threads(1)
    return function(job)


def start_method(device: str) -> str:
    """``spawn`` where the jobs use CUDA (a forked child cannot initialise it), else ``fork``."""
    return "spawn" if device == "cuda" else "fork"


def map_jobs(function: Callable[[Any], Any], jobs: Sequence[Any], workers: int | str,
             device: str = "cpu") -> list[Any]:
    """``[function(job) for job in jobs]``, in ``workers`` processes (a count, or ``auto``:
    :func:`resolve_workers`) on ``device`` (``cuda``: spawned processes), or as cluster jobs
    (``DTLA_PARALLEL=submitit``); results in job order."""
    backend = backend_from_environment()
    started = time.perf_counter()
    if backend.name == "submitit":
        results = _map_submitit(function, jobs, backend)
    else:
        results = _map_local(function, jobs, workers, start_method(device))
    _note_time(len(jobs), time.perf_counter() - started)
    return results


def _map_local(function: Callable[[Any], Any], jobs: Sequence[Any], workers: int | str, method: str) -> list[Any]:
    global _CURRENT
    workers = resolve_workers(workers, len(jobs))
    _CURRENT = (function, jobs, threads_per_job(len(jobs), workers))
    try:
        if workers <= 1 or len(jobs) <= 1 or method not in multiprocessing.get_all_start_methods():
            return [_run(i) for i in range(len(jobs))]
        context = multiprocessing.get_context(method)
        options = {}
        if method == "spawn":
            import cloudpickle

            options = {"initializer": _start_spawned, "initargs": (cloudpickle.dumps(_CURRENT),)}
        with context.Pool(min(workers, len(jobs)), **options) as pool:
            return pool.map(_run, range(len(jobs)), chunksize=1)
    finally:
        _CURRENT = None


def _map_submitit(function: Callable[[Any], Any], jobs: Sequence[Any], backend: Backend) -> list[Any]:
    """One submitit job per element of ``jobs`` (a job array on SLURM); wait for all, then fail
    naming every job that failed, with its log folder."""
    import submitit

    executor = submitit.AutoExecutor(folder=backend.folder / "%j", cluster=backend.cluster)
    executor.update_parameters(**{"timeout_min": 60, "cpus_per_task": 1, **backend.parameters})
    submitted = executor.map_array(_run_one, [function] * len(jobs), list(jobs))
    results, failures = [], []
    for job, submitted_job in zip(jobs, submitted):
        try:
            results.append(submitted_job.result())
        except Exception as error:  # submitit raises the job's error with its trace, or why the job died
            # Its message: the trace, whose last line is the error, then where the logs are.
            trace = str(error).rsplit("\n----------------------", 1)[0]
            lines = [line.strip() for line in trace.splitlines() if line.strip()]
            failures.append(f"job {job!r} (submitit {submitted_job.job_id}, logs in {submitted_job.paths.folder}): "
                            f"{lines[-1] if lines else type(error).__name__}")
    if failures:
        raise JobsFailed(f"{len(failures)} of {len(jobs)} jobs failed: " + "; ".join(failures))
    return results


def _note_time(n_jobs: int, seconds: float) -> None:
    """Append this map's wall-clock to the file ``DTLA_JOB_TIMES`` names, if set (a benchmark's,
    outside the workspace: no output of the stage changes)."""
    path = os.environ.get(JOB_TIMES_ENV)
    if path:
        with open(path, "a") as file:  # one short line per map: appended whole
            file.write(json.dumps({"pid": os.getpid(), "ended": time.time(), "seconds": seconds,
                                   "jobs": n_jobs}) + "\n")
