"""Benchmark: one whole ``dvc repro`` from scratch, each stage's wall-clock, CPU and peak memory,
and the throughput of the environment and of each model's training step.

Run from anywhere; it measures the committed state of a repository (default: this one)::

    python scripts/benchmark.py                          # the whole DAG on the committed params.yaml
    python scripts/benchmark.py --params params-paper.yaml
    python scripts/benchmark.py --stages lam@0           # dvc repro of these targets (and their upstream)
    python scripts/benchmark.py --resume /tmp/dtla-bench-x  # the rest, after a run whose repro finished
    python scripts/benchmark.py --sweep-in /tmp/dtla-bench-x/repo  # the README's sweeps, after --keep --no-sweep

The repository is ``git clone``d into a scratch folder, whose DVC cache and run-cache are
empty, and ``dvc repro --force`` runs every stage (``--force`` for the ``cache: false`` outputs
committed to git, which a fresh clone already holds); the clone imports its own ``src/``
(``PYTHONPATH``).
Each measurement lives in a module of ``scripts/benchmarking/``: the repro stage by stage
(``repro``), the sweep point and its quick look (``sweep``), timed loops (``throughput``), a Prompt-DTLA update's
phases (``update``), the machine (``machine``), the projection to more cores (``projection``) and
the rendering (``render``). ``mean_busy_cores`` is the whole tree's CPU time over the wall-clock.

Writes ``reports/benchmarks.md`` and ``reports/metrics/benchmark.json`` of the measured
repository (or ``--output-dir``). This is a measurement, not a test: numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # scripts/benchmarking, also when imported by path

from benchmarking.machine import machine  # noqa: E402
from benchmarking.projection import committed_projection, markdown  # noqa: E402
from benchmarking.render import render, rounded  # noqa: E402
from benchmarking.repro import (JOB_TIMES_ENV, REPRO_RECORD, attribute_job_times, load_repro,  # noqa: E402
                                measure_repro, training_steps)
from benchmarking.sweep import SWEEP_EXAMPLE, measure_quick_look, measure_sweep  # noqa: E402
from benchmarking.throughput import micro_benchmarks  # noqa: E402
from benchmarking.update import (BASELINE_REF, BREAKDOWN_N, breakdown_in, evaluation_breakdown,  # noqa: E402, F401
                                 prompt_dtla_inputs, prompt_model, update_breakdown)

REPO = Path(__file__).resolve().parents[1]
JOB_TIMES = "job_times.jsonl"  # in the scratch folder: each stage's map of jobs, as its process noted it


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repo", type=Path, default=REPO, help="the git repository to measure (default: this one)")
    parser.add_argument("--params", type=Path, help="a params file to run instead of the committed params.yaml")
    parser.add_argument("--stages", nargs="*", default=[], help="dvc repro targets (default: the whole DAG)")
    parser.add_argument("--output-dir", type=Path, help="where reports/ goes (default: the measured repository)")
    parser.add_argument("--keep", action="store_true", help="keep the scratch clone (its path is printed)")
    parser.add_argument("--baseline-ref", default=BASELINE_REF,
                        help="the git revision whose Prompt-DTLA update is timed beside this one's ('before')")
    parser.add_argument("--no-sweep", action="store_true",
                        help="skip the README's sweep point and its quick look after the run")
    parser.add_argument("--sweep-in", type=Path, metavar="CLONE",
                        help="only the sweep point and its quick look, in the repository CLONE of a finished "
                             "--keep --no-sweep run; adds them to that run's benchmark files")
    parser.add_argument("--quick-look-in", type=Path, metavar="CLONE",
                        help="as --sweep-in, the quick look alone (the sweep point's time kept)")
    parser.add_argument("--resume", type=Path, metavar="SCRATCH",
                        help="the measurements after the repro only, in the scratch folder SCRATCH of a run "
                             "that finished its dvc repro (its repro.json) but not the rest")
    parser.add_argument("--project", action="store_true",
                        help="only print the wall-clock on 2-32 cores projected from the repository's committed "
                             "benchmark (scripts/benchmarking/projection.py; docs/performance.md quotes it)")
    parser.add_argument("--breakdown", type=Path, help=argparse.SUPPRESS)  # internal: time one code version
    args = parser.parse_args()
    if args.breakdown:  # run in a subprocess, with that code version on PYTHONPATH
        print(json.dumps(update_breakdown(args.breakdown)))
        return None
    repo = args.repo.resolve()
    if args.project:
        print("\n".join(markdown(committed_projection(repo))))
        return None
    out_dir = (args.output_dir or repo / "reports").resolve()
    if args.sweep_in or args.quick_look_in:
        return sweep_only((args.sweep_in or args.quick_look_in).resolve(), out_dir, with_sweep=bool(args.sweep_in))
    params_file = args.params.resolve() if args.params else None

    scratch = args.resume.resolve() if args.resume else Path(tempfile.mkdtemp(prefix="dtla-bench-"))
    root = scratch / "repo"
    env = {**os.environ, "PYTHONPATH": str(root / "src"), "PYTHONUNBUFFERED": "1", "DVC_NO_ANALYTICS": "1"}
    finished = False
    try:
        if args.resume:
            repro = load_repro(scratch / REPRO_RECORD)
        else:
            subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(repo), str(root)], check=True)
            if params_file:
                shutil.copy(params_file, root / "params.yaml")
            print(f"benchmark: dvc repro in {root} (log: {scratch / 'repro.log'})", flush=True)
            repro = measure_repro(root, args.stages, {**env, JOB_TIMES_ENV: str(scratch / JOB_TIMES)},
                                  scratch / "repro.log")
            # Kept at once: what follows the repro can fail without losing its hour (--resume).
            (scratch / REPRO_RECORD).write_text(json.dumps(asdict(repro)))

        sys.path.insert(0, str(root / "src"))
        from dtla.atomic import write_json, write_text
        from dtla.config import load_params

        params = load_params(root / "params.yaml")
        attribute_job_times(repro, scratch / JOB_TIMES)
        for stage in repro.stages:
            stage.training_steps = training_steps(stage, params, root)
            if stage.training_steps is not None and stage.wall_s > 0:
                stage.steps_per_s = stage.training_steps / stage.wall_s
        breakdowns, evaluation, sweep, quick_look = {}, {}, None, None
        if prompt_model(root).is_file():
            inputs = scratch / "prompt_dtla_inputs.npz"
            prompt_dtla_inputs(root, inputs)
            baseline = scratch / "baseline"
            shutil.rmtree(baseline, ignore_errors=True)  # a resumed run's
            subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(repo), str(baseline)], check=True)
            subprocess.run(["git", "checkout", "-q", args.baseline_ref], cwd=baseline, check=True)
            for label, code in ((f"before ({args.baseline_ref[:7]})", baseline), ("after (this commit)", root)):
                breakdowns[label] = breakdown_in(Path(__file__).resolve(), code, inputs, env)
            evaluation = evaluation_breakdown(root)
        micro = micro_benchmarks(root)
        # The resumed run's targets are its record's: a sweep after a few stages would run the whole DAG.
        if not args.no_sweep and not repro.targets:
            sweep = measure_sweep(root, env, scratch / "sweep.log")
            quick_look = measure_quick_look(root, env, scratch / "quick_look.log",
                                            (scratch / REPRO_RECORD).stat().st_mtime)
        finished = True
    finally:
        if args.keep or args.resume or not finished:
            print(f"benchmark: kept {scratch}")
        else:
            os.chdir(REPO)
            shutil.rmtree(scratch, ignore_errors=True)

    cores = os.cpu_count() or 1
    prompt_stage = next((st for st in repro.stages if st.name == f"prompt_dtla@{BREAKDOWN_N}"), None)
    summary = {
        "dvc_repro_wall_s": round(repro.wall_s, 1),
        "mean_busy_cores": round(repro.cpu_s / repro.wall_s, 2),
        "lam_sweep_wall_s": round(sweep["wall_s"], 1) if sweep else None,
        "lam_quick_look_wall_s": round(quick_look["wall_s"], 1) if quick_look else None,
        # Core-time per update of prompt_dtla@1000 (wall-clock x cores / updates: evaluation,
        # start-up and idle cores included), and its CPU time per update.
        "prompt_dtla_update_core_ms": round(prompt_stage.wall_s * cores / prompt_stage.training_steps * 1000, 1)
        if prompt_stage and prompt_stage.training_steps else None,
        "prompt_dtla_update_cpu_ms": round(prompt_stage.cpu_s / prompt_stage.training_steps * 1000, 1)
        if prompt_stage and prompt_stage.training_steps else None,
        "sweep": sweep,
        "quick_look": quick_look,
        "update_breakdown_ms": breakdowns,
        "evaluation_breakdown_s": evaluation,
        "date": time.strftime("%Y-%m-%d"),
        "params": str(params_file.name if params_file else "params.yaml"),
        "targets": repro.targets,
        "machine": machine(),
        "repro": {key: value for key, value in asdict(repro).items() if key != "targets"},  # at the top level
        "throughput": micro,
    }
    if sweep:
        write_text(out_dir / SWEEP_EXAMPLE, sweep.pop("example"))
    summary = rounded(summary)  # benchmarks.md shows what benchmark.json holds (sweep_only renders it again)
    write_json(out_dir / "metrics" / "benchmark.json", summary)
    write_text(out_dir / "benchmarks.md", render(summary))
    print(f"benchmark: dvc repro {repro.wall_s:.1f} s, mean busy cores {summary['mean_busy_cores']:.2f}; "
          f"wrote {out_dir / 'benchmarks.md'} and {out_dir / 'metrics' / 'benchmark.json'}")


def sweep_only(root: Path, out_dir: Path, with_sweep: bool = True) -> None:
    """The sweep point (unless not ``with_sweep``) and its quick look in a kept clone whose full run
    ``out_dir``'s benchmark files already record (``--keep --no-sweep``): e.g. when only the report's
    code changed after the run started. The quick look's reference is the run's record, written
    when its ``dvc repro`` finished."""
    env = {**os.environ, "PYTHONPATH": str(root / "src"), "PYTHONUNBUFFERED": "1", "DVC_NO_ANALYTICS": "1"}
    status = subprocess.run(["dvc", "status", "-q"], cwd=root, env=env)
    if status.returncode != 0:
        raise SystemExit(f"{root} is not up to date with its dvc.yaml: run `dvc repro` there first")
    sys.path.insert(0, str(root / "src"))
    from dtla.atomic import write_json, write_text

    summary = json.loads((out_dir / "metrics" / "benchmark.json").read_text())
    if with_sweep:
        sweep = measure_sweep(root, env, root.parent / "sweep.log")
        summary["lam_sweep_wall_s"] = round(sweep["wall_s"], 1)
        write_text(out_dir / SWEEP_EXAMPLE, sweep.pop("example"))
        summary["sweep"] = sweep
        print(f"benchmark: sweep {sweep['wall_s']:.1f} s, {len(sweep['stages_run'])} stages", flush=True)
    elif not summary.get("sweep"):
        raise SystemExit(f"{out_dir / 'metrics' / 'benchmark.json'} has no sweep point: use --sweep-in")
    quick_look = measure_quick_look(root, env, root.parent / "quick_look.log",
                                    (root.parent / REPRO_RECORD).stat().st_mtime)
    summary["lam_quick_look_wall_s"] = round(quick_look["wall_s"], 1)
    summary["quick_look"] = quick_look
    write_json(out_dir / "metrics" / "benchmark.json", rounded(summary))
    write_text(out_dir / "benchmarks.md", render(summary))
    print(f"benchmark: quick look {quick_look['wall_s']:.1f} s, {len(quick_look['stages_run'])} stages; "
          f"wrote {out_dir / 'benchmarks.md'}")


if __name__ == "__main__":
    sys.exit(main())
