"""One ``dvc repro`` timed stage by stage.

While it runs, the process tree under ``dvc`` is sampled every 0.2 s (peak resident memory per
stage), and DVC's progress lines ("Running stage 'x':" to "Updating lock file" or the next stage)
time each stage. A stage's CPU time is the growth of ``dvc``'s reaped-children CPU over the stage
(exact: DVC waits for each stage's processes). Each stage process notes how long its map of jobs
(training and evaluation of its seeds, ``dtla.training.parallel.map_jobs``) took in a file outside
the workspace (``DTLA_JOB_TIMES``); the rest of the stage's wall-clock is start-up (imports),
loading, writing and DVC's bookkeeping.
"""

from __future__ import annotations

import argparse

import json
import os
import re
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import psutil

SAMPLE_EVERY_S = 0.2
STAGE_START = re.compile(r"^Running stage '([^']+)':")
STAGE_END = re.compile(r"^Updating lock file")
JOB_TIMES_ENV = "DTLA_JOB_TIMES"  # dtla.training.parallel.JOB_TIMES_ENV (the clone's code may predate it)


@dataclass
class StageRecord:
    """One stage of the measured ``dvc repro``."""

    name: str
    cmd: str = ""
    started: float = 0.0  # seconds since dvc repro started
    wall_s: float = 0.0
    cpu_s: float = 0.0
    peak_rss_mib: float = 0.0
    training_steps: int | None = None  # gradient updates (env steps for the expert), if known
    steps_per_s: float | None = None  # training_steps / wall_s: start-up and evaluation included
    jobs_s: float | None = None  # wall-clock of the stage's map of seed jobs (training, evaluation), if it has one
    outside_jobs_s: float | None = None  # wall_s - jobs_s: imports, loading, writing and DVC
    jobs: int | None = None  # the seed jobs of that map


@dataclass
class ReproRecord:
    targets: list[str] = field(default_factory=list)  # dvc repro's targets (none: the whole DAG)
    wall_s: float = 0.0
    cpu_s: float = 0.0
    peak_rss_mib: float = 0.0  # the whole tree, dvc included
    stages: list[StageRecord] = field(default_factory=list)
    started_epoch: float = 0.0  # time.time() when dvc repro started (the job times' clock)


def _children_cpu(process: psutil.Process) -> float:
    times = process.cpu_times()
    return times.children_user + times.children_system


def measure_repro(cwd: Path, targets: list[str], env: dict[str, str], log_path: Path) -> ReproRecord:
    """Run ``dvc repro [targets]`` in ``cwd``; time, sample and attribute resources to stages."""
    record = ReproRecord(targets=list(targets), started_epoch=time.time())
    started = time.perf_counter()
    process = subprocess.Popen(["dvc", "repro", "--force", *targets], cwd=cwd, env=env, text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    dvc = psutil.Process(process.pid)
    current: list[StageRecord] = []  # the running stage, if any (shared with the sampler)
    cpu_at_start = [0.0]
    done = threading.Event()

    def sample() -> None:
        while not done.wait(SAMPLE_EVERY_S):
            try:
                tree = dvc.children(recursive=True)
                rss = sum(_rss(p) for p in tree)
                whole = rss + dvc.memory_info().rss
            except psutil.Error:
                continue
            record.peak_rss_mib = max(record.peak_rss_mib, whole / 2**20)
            if current:
                current[0].peak_rss_mib = max(current[0].peak_rss_mib, rss / 2**20)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    def finish(now: float) -> None:
        stage = current.pop()
        stage.wall_s = now - stage.started
        stage.cpu_s = _children_cpu(dvc) - cpu_at_start[0]

    with open(log_path, "w") as log:
        for line in process.stdout:
            log.write(line)
            now = time.perf_counter() - started
            if match := STAGE_START.match(line):
                # DVC writes the lock of a run of matrix stages (lam@0, lam@1, ...) once, after
                # the last: a stage also ends where the next one starts.
                if current:
                    finish(now)
                stage = StageRecord(name=match.group(1), started=now)
                record.stages.append(stage)
                current[:] = [stage]
                cpu_at_start[0] = _children_cpu(dvc)
            elif line.startswith("> ") and current and not current[0].cmd:
                current[0].cmd = line[2:].strip()
            elif STAGE_END.match(line) and current:
                finish(now)
        if current:
            finish(time.perf_counter() - started)
    # Reaping dvc here gives the CPU time of the whole tree (every process was waited for).
    _, status, usage = os.wait4(process.pid, 0)
    record.wall_s = time.perf_counter() - started
    done.set()
    sampler.join()
    record.cpu_s = usage.ru_utime + usage.ru_stime
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        raise SystemExit(f"dvc repro failed with exit code {code}; its output is in {log_path}")
    return record


REPRO_RECORD = "repro.json"  # the scratch folder's record of its dvc repro


def load_repro(path: Path) -> ReproRecord:
    """The :class:`ReproRecord` that a run wrote to ``path`` when its ``dvc repro`` finished."""
    if not path.is_file():
        raise SystemExit(f"--resume: {path} does not exist (the run's dvc repro did not finish)")
    record = json.loads(path.read_text())
    return ReproRecord(**{**record, "stages": [StageRecord(**stage) for stage in record["stages"]]})


def _rss(process: psutil.Process) -> int:
    try:
        return process.memory_info().rss
    except psutil.Error:
        return 0


def training_steps(stage: StageRecord, params, root: Path) -> int | None:
    """Gradient updates a stage ran (env steps for the expert), from its metrics or params."""
    from dtla.training import outputs as out

    # A no-prior twin runs its stage's code; a claims twin too, on the seeds of claims.seeds, and a
    # stage of both lists on both.
    group = stage.name.split("@")[0].removesuffix("_claims").removesuffix("_no_prior")
    lists = re.search(r"--replicates (\w+)", stage.cmd)
    seed_lists = out.replicates_from(argparse.Namespace(replicates=lists.group(1) if lists else "seeds"))
    seeds = seed_lists.seeds(params)
    layouts = seed_lists.layouts(out.replicate_params(params, seed_lists))
    n_unlabelled = re.search(r"--n-unlabelled (\d+)", stage.cmd)
    codes = re.search(r"--no-prior-codes (\d+)", stage.cmd)
    variant = out.no_prior(int(codes.group(1))) if codes else out.no_prior() if "--no-prior" in stage.cmd else out.DEFAULT
    per_stage_seeds = 1 if "--seed" in stage.cmd else len(seeds)
    if group == "expert":
        return params.expert.total_env_steps * len(seeds)
    if group == "lam":
        return params.lam.train_steps * len(seeds)
    if group in ("decoder", "idm"):
        n = int(re.search(r"--n-labelled (\d+)", stage.cmd).group(1))
        files = [root / out.table1_metrics(group, seed, n, variant, layouts[seed]) for seed in seeds]
        return sum(json.loads(f.read_text())["steps_run"] for f in files) if all(f.is_file() for f in files) else None
    budgets = {"bc": params.policy_mlp, "vpt_bc": params.policy_mlp, "la_policy": params.policy_mlp,
               "prompt_dtla": params.prompt_dtla, "prompt_dtla_paper": params.prompt_dtla}
    if group in budgets and n_unlabelled:
        return budgets[group].steps_for(int(n_unlabelled.group(1))) * per_stage_seeds
    return None




def attribute_job_times(record: ReproRecord, path: Path) -> None:
    """Each stage's ``jobs_s`` and ``outside_jobs_s`` from the job times its processes noted in
    ``path`` (one JSON line per map of jobs: when it ended, how long it took), by when each map
    started; stages with no map of jobs keep ``None``."""
    if not path.is_file():
        return
    for line in path.read_text().splitlines():
        entry = json.loads(line)
        began = entry["ended"] - entry["seconds"] - record.started_epoch
        stage = next((s for s in record.stages if s.started <= began <= s.started + s.wall_s), None)
        if stage is not None:
            stage.jobs_s = (stage.jobs_s or 0.0) + entry["seconds"]
            stage.jobs = (stage.jobs or 0) + entry["jobs"]
    for stage in record.stages:
        if stage.jobs_s is not None:
            stage.outside_jobs_s = max(0.0, stage.wall_s - stage.jobs_s)
