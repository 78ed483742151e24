"""The wall-clock of a whole ``dvc repro`` on more cores, projected from a measured run.

The DAG's structure, as ``dvc repro`` runs it: one stage at a time; inside a stage, its seed jobs
(``dtla.training.parallel.map_jobs``) side by side, ``resolve_workers("auto", jobs, cores)``
processes of one thread each, a job starting as soon as a process is free (``Pool.map`` with
chunks of one). A stage's time is then

    serial part + the time its jobs take on ``cores`` cores,

where the serial part (start-up, imports, loading, writing, DVC's bookkeeping) takes the same time
on any machine, and the jobs share the cores: while ``k`` jobs run on ``c`` cores each progresses at
min(1, c / k) of a core (so three processes on two cores, as ``auto`` runs there, are simulated too).

What is measured and what is assumed:
- A job's work is CPU time of one core: the stage's CPU time less its serial CPU, split over its
  seeds evenly, except the experts', split by each seed's PPO runs (a seed that missed its bar
  retried; ``missed_attempts`` in the expert metrics). One thread per job, as ``auto`` trains.
- The serial part: where the run recorded the stage's time outside its jobs (``outside_jobs_s``),
  that (its CPU: that time less DVC's own CPU per stage, which the stage's CPU time leaves out); else the wall-clock of the run's smallest stage (``validate_params``: a Python start-up,
  ``load_params`` and DVC's bookkeeping) with that stage's CPU time as its CPU.
- The run's time outside its stages (DVC's start, reading the DAG) is added as measured.
- Not modelled: memory bandwidth and caches shared by more processes, and a faster clock on a
  bigger machine; so a projection is an estimate for the same kind of core.

:func:`project` takes the stages as :class:`StageWork` lists, so other DAG shapes are a list away:
:func:`cells_of_ten` merges each stage with its ``_claims`` twin (one stage holding a cell's ten
seeds), and :func:`at_budgets` rescales each job by the updates another params file trains.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

# The stage modules whose seeds run as jobs of map_jobs (directly, or through
# dtla.stages.action_stage / dtla.stages.policy_stage); the others run one process.
JOB_STAGES = ("expert", "lam", "decoder", "idm", "bc", "vpt_bc", "la_policy", "la_policy_eval", "prompt_dtla",
              "prompt_shift")
TRIVIAL_STAGE = "validate_params"
CORES = (2, 4, 8, 16, 32)


@dataclass(frozen=True)
class StageWork:
    """One stage: its serial seconds, and each job's CPU seconds on one core (none: no seed jobs,
    the stage is all serial)."""

    name: str
    serial_s: float
    jobs_cpu_s: tuple[float, ...] = ()
    cmd: str = ""


def module_of(cmd: str) -> str:
    """``lam`` for ``python -m dtla.stages.lam --no-prior``."""
    match = re.search(r"-m dtla\.stages\.(\w+)", cmd)
    return match.group(1) if match else ""


def stage_work(repro: Mapping, seeds_of: Callable[[str], int],
               attempts_of: Callable[[str], Sequence[int] | None] = lambda name: None) -> list[StageWork]:
    """The :class:`StageWork` of each stage of a benchmark's ``repro`` record (benchmark.json);
    ``seeds_of(cmd)`` is a stage's seed count, ``attempts_of(name)`` each seed's PPO runs for an
    expert stage (None: even shares)."""
    stages = repro["stages"]
    trivial = next(s for s in stages if s["name"] == TRIVIAL_STAGE)
    # DVC's own CPU a stage (the tree's less its stages' processes'): part of the time outside a
    # stage's jobs, but not of the stage's CPU time.
    dvc_cpu = (repro["cpu_s"] - sum(s["cpu_s"] for s in stages)) / len(stages) if "cpu_s" in repro else 0.0
    work = []
    for stage in stages:
        if stage.get("outside_jobs_s") is not None:
            serial_wall, serial_cpu = stage["outside_jobs_s"], max(stage["outside_jobs_s"] - dvc_cpu, 0.0)
        else:
            serial_wall, serial_cpu = trivial["wall_s"], trivial["cpu_s"]
        if module_of(stage["cmd"]) not in JOB_STAGES:
            # One process: its CPU time is its work, and its serial part is its wall-clock as measured.
            work.append(StageWork(stage["name"], stage["wall_s"], (), stage["cmd"]))
            continue
        cpu = max(stage["cpu_s"] - serial_cpu, 0.0)
        # The run's own count of a stage's jobs where it recorded one, else the params' seed list.
        weights = attempts_of(stage["name"]) or [1] * (stage.get("jobs") or seeds_of(stage["cmd"]))
        work.append(StageWork(stage["name"], serial_wall, tuple(cpu * w / sum(weights) for w in weights),
                              stage["cmd"]))
    return work


def auto_workers(n_jobs: int, cores: int) -> int:
    """``dtla.training.parallel.resolve_workers("auto", n_jobs, cores)`` (imported where the code
    has it, so the projection follows the code's rule)."""
    from dtla.training.parallel import resolve_workers

    return resolve_workers("auto", n_jobs, cores)


def jobs_wall_s(jobs_cpu_s: Sequence[float], workers: int, cores: int) -> float:
    """Wall-clock of ``jobs`` run by ``workers`` processes on ``cores`` cores, each job in the next
    free process in order, running jobs sharing the cores evenly (processor sharing)."""
    waiting = list(jobs_cpu_s)
    running: list[float] = []  # CPU seconds each running job has left
    clock = 0.0
    while waiting or running:
        while waiting and len(running) < workers:
            running.append(waiting.pop(0))
        rate = min(1.0, cores / len(running))  # of a core, for each running job
        step = min(running) / rate
        clock += step
        running = [left - step * rate for left in running]
        running = [left for left in running if left > 1e-12]
    return clock


def stage_wall_s(stage: StageWork, cores: int) -> float:
    if not stage.jobs_cpu_s:
        return stage.serial_s
    workers = auto_workers(len(stage.jobs_cpu_s), cores)
    return stage.serial_s + jobs_wall_s(stage.jobs_cpu_s, workers, cores)


def project(stages: Iterable[StageWork], cores: int, outside_stages_s: float = 0.0) -> float:
    """The projected ``dvc repro`` wall-clock (s) on ``cores`` cores: stages one after another."""
    return outside_stages_s + sum(stage_wall_s(stage, cores) for stage in stages)


def cells_of_ten(stages: Sequence[StageWork]) -> list[StageWork]:
    """The DAG whose stages hold all of a cell's seeds: each ``<stage>_claims`` twin merged into its
    base stage (``decoder_claims@20`` into ``decoder@20``: one serial part, both seed lists' jobs);
    where a twin's base is absent it stays a stage of its own."""
    by_name = {stage.name: stage for stage in stages}
    merged: dict[str, StageWork] = {}
    for stage in stages:
        base = stage.name.replace("_claims", "")
        if base != stage.name and base in by_name:
            target = merged[base]
            merged[base] = replace(target, jobs_cpu_s=target.jobs_cpu_s + stage.jobs_cpu_s)
        else:
            merged[stage.name] = stage
    return list(merged.values())


def with_width(stages: Sequence[StageWork], width: int) -> list[StageWork]:
    """The stages with ``width`` jobs each where they have seed jobs, each of the stage's mean job
    CPU: a DAG whose every stage holds ``width`` seeds."""
    return [replace(stage, jobs_cpu_s=(sum(stage.jobs_cpu_s) / len(stage.jobs_cpu_s),) * width)
            if stage.jobs_cpu_s else stage for stage in stages]


def at_budgets(stages: Sequence[StageWork], ratio_of: Callable[[StageWork], float]) -> list[StageWork]:
    """The stages with every job's CPU time scaled by ``ratio_of(stage)`` (updates under another
    params file over updates in the measured run); the serial parts stay."""
    return [replace(stage, jobs_cpu_s=tuple(cpu * ratio_of(stage) for cpu in stage.jobs_cpu_s)) for stage in stages]


def updates_per_seed(stage: StageWork, params, measured_steps: int | None = None) -> float | None:
    """The training updates (env steps for an expert) one seed of ``stage`` runs under ``params``:
    from the budgets (``steps_for(N)``); the action models stop early, so for them the run's
    ``measured_steps`` per seed, or under other params their ``labelled.max_steps`` (an upper bound)."""
    module = module_of(stage.cmd)
    n_unlabelled = re.search(r"--n-unlabelled (\d+)", stage.cmd)
    if module == "expert":
        return params.expert.total_env_steps
    if module == "lam":
        return params.lam.train_steps
    if module in ("decoder", "idm"):
        return measured_steps if measured_steps is not None else params.labelled.max_steps
    if module in ("bc", "vpt_bc", "la_policy") and n_unlabelled:
        return params.policy_mlp.steps_for(int(n_unlabelled.group(1)))
    if module == "prompt_dtla" and n_unlabelled:
        return params.prompt_dtla.steps_for(int(n_unlabelled.group(1)))
    return None  # evaluation and scoring stages: the same work under either params


def table(rows: Mapping[str, Sequence[StageWork]], outside_stages_s: float, cores: Sequence[int] = CORES
          ) -> dict[str, dict[int, float]]:
    """``{label: {cores: projected wall-clock (s)}}`` for each DAG of ``rows``."""
    return {label: {c: project(stages, c, outside_stages_s) for c in cores} for label, stages in rows.items()}


PARAMS_FILES = ("params.yaml", "params-paper.yaml")


def committed_projection(root: Path, cores: Sequence[int] = CORES) -> dict[str, dict[int, float]]:
    """The projection table of ``root``'s committed benchmark (``reports/metrics/benchmark.json``):
    for each params file of :data:`PARAMS_FILES`, today's DAG and the one whose stages hold all of a
    cell's seeds (:func:`cells_of_ten`); ``params-paper.yaml`` from the measured run's per-update
    costs at that file's budgets (:func:`at_budgets`)."""
    from dtla.config import load_params
    from dtla.training import outputs as out

    summary = json.loads((root / "reports" / "metrics" / "benchmark.json").read_text())
    repro = summary["repro"]
    measured = load_params(root / "params.yaml")

    def seeds_of(cmd: str) -> int:
        return len((out.CLAIMS if "--replicates claims" in cmd else out.BASE).seeds(measured))

    def attempts_of(name: str) -> list[int] | None:
        group = {"expert": out.BASE, "expert_claims": out.CLAIMS}.get(name)
        path = root / group.metrics() / "expert.json" if group else None
        if path is None or not path.is_file():
            return None
        seeds = json.loads(path.read_text())
        return [1 + len(seeds[key].get("missed_attempts", [])) for key in sorted(seeds) if key.startswith("seed_")]

    stages = stage_work(repro, seeds_of, attempts_of)
    outside = repro["wall_s"] - sum(stage["wall_s"] for stage in repro["stages"])
    steps = {stage["name"]: stage.get("training_steps") for stage in repro["stages"]}
    rows: dict[str, Sequence[StageWork]] = {}
    for name in PARAMS_FILES:
        target = load_params(root / name)

        def ratio(stage: StageWork) -> float:
            run = steps.get(stage.name)
            early_stopping = module_of(stage.cmd) in ("decoder", "idm") and run and stage.jobs_cpu_s
            mine = updates_per_seed(stage, measured, run / len(stage.jobs_cpu_s) if early_stopping else None)
            theirs = updates_per_seed(stage, target, mine if name == "params.yaml" else None)
            return 1.0 if mine is None or theirs is None else theirs / mine

        scaled = at_budgets(stages, ratio)
        rows[f"{name}, stages as now"] = scaled
        rows[f"{name}, a cell's seeds in one stage"] = cells_of_ten(scaled)
    return table(rows, outside, cores)


def markdown(projection: Mapping[str, Mapping[int, float]]) -> list[str]:
    """The projection as a Markdown table, hours for a day or more, else minutes."""
    cores = list(next(iter(projection.values())))
    lines = ["| DAG | " + " | ".join(f"{c} cores" for c in cores) + " |", "|---|" + "---:|" * len(cores)]
    for label, walls in projection.items():
        lines.append(f"| {label} | " + " | ".join(_duration(walls[c]) for c in cores) + " |")
    return lines


def _duration(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 3 * 3600 else f"{seconds / 60:.0f} min"
