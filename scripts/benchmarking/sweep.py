"""The README's sweep point, ``dvc exp run -S lam.num_codes=30``, after the full run in the same
clone and cache, and the README's comparison commands on it (``reports/sweep_example.md``); then its
quick look on the base replicates alone, from the same full run."""

from __future__ import annotations

import shlex
import subprocess
import time
from pathlib import Path

from benchmarking.repro import STAGE_START

SWEEP_PARAM = "lam.num_codes=30"  # the README's sweep point
# README "A quick look on the three replicates of `seeds`": the claims' seeds emptied, the LAM and
# what is downstream of it rerun (the stages outside that part keep their files).
QUICK_LOOK_ARGS = ("--downstream", "lam", "-S", "claims.seeds=[]", "-S", SWEEP_PARAM)


def measure_sweep(cwd: Path, env: dict[str, str], log_path: Path, where: str = "its clone after dvc repro") -> dict:
    """``dvc exp run -S lam.num_codes=30`` after the full run, in the same clone and cache: its
    wall-clock and the stages it ran (the run is committed first: ``dvc exp run`` needs a commit),
    then the README's comparison commands on it (``"example"``, for ``reports/sweep_example.md``)."""
    subprocess.run(["git", "add", "-A"], cwd=cwd, check=True, capture_output=True)
    staged = subprocess.run(["git", "diff", "--cached", "--quiet"], cwd=cwd).returncode != 0
    if staged:  # a kept clone timed before (--sweep-in) holds this commit already
        subprocess.run(["git", "-c", "user.name=benchmark", "-c", "user.email=benchmark@localhost", "commit", "-qm",
                        "benchmark: the full run"], cwd=cwd, check=True, capture_output=True)
    wall, output = timed_exp_run(cwd, env, ("-S", SWEEP_PARAM), log_path)
    return {"params": SWEEP_PARAM, "wall_s": wall, "stages_run": stages_run(output),
            "example": sweep_example(cwd, env, where, output)}


def timed_exp_run(cwd: Path, env: dict[str, str], args: tuple[str, ...], log_path: Path) -> tuple[float, str]:
    """``dvc exp run`` + ``args`` in ``cwd``: its wall-clock and what it printed (also into ``log_path``)."""
    started = time.perf_counter()
    result = subprocess.run(["dvc", "exp", "run", *args], cwd=cwd, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - started
    log_path.write_text(result.stdout)
    if result.returncode != 0:
        raise SystemExit(f"dvc exp run failed with exit code {result.returncode}; its output is in {log_path}")
    return wall, result.stdout


def stages_run(output: str) -> list[str]:
    """The stages a ``dvc repro`` or ``dvc exp run`` ran, in order, from what it printed."""
    return [line.split("'")[1] for line in output.splitlines() if STAGE_START.match(line)]


def measure_quick_look(cwd: Path, env: dict[str, str], log_path: Path, full_run_finished: float,
                       args: tuple[str, ...] = QUICK_LOOK_ARGS) -> dict:
    """The README's quick look, ``dvc exp run`` + ``args``, timed from the full run's state as a user
    who ran ``dvc repro`` and then this finds it: the workspace is reset to the committed full run,
    and the run-cache entries written after ``full_run_finished`` (a ``time.time()``: the sweep
    point's) are removed, or the base replicates' stages at the sweep point that DVC keeps entries for
    would be restored from them instead of run. The workspace is reset again afterwards."""
    runs = cwd / ".dvc" / "cache" / "runs"
    removed = [path for path in runs.rglob("*") if path.is_file() and path.stat().st_mtime > full_run_finished]
    for path in removed:
        path.unlink()
    # An entry is runs/<2 chars>/<stage key>/<outputs key>: DVC fails on a stage key left empty.
    for folder in sorted((p for p in runs.rglob("*") if p.is_dir()), key=lambda p: len(p.parts), reverse=True):
        if not any(folder.iterdir()):
            folder.rmdir()
    reset_to_the_full_run(cwd, env)
    wall, output = timed_exp_run(cwd, env, args, log_path)
    reset_to_the_full_run(cwd, env)
    return {"command": shlex.join(["dvc", "exp", "run", *args]), "wall_s": wall,
            "stages_run": stages_run(output), "run_cache_entries_removed": len(removed)}


def reset_to_the_full_run(cwd: Path, env: dict[str, str]) -> None:
    """The workspace as the committed full run left it (``dvc exp run`` applies its results), checked
    with ``dvc status``."""
    subprocess.run(["git", "reset", "-q", "--hard", "HEAD"], cwd=cwd, check=True, capture_output=True)
    subprocess.run(["dvc", "checkout", "-q", "--force"], cwd=cwd, env=env, check=True, capture_output=True)
    if subprocess.run(["dvc", "status", "-q"], cwd=cwd, env=env).returncode != 0:
        raise SystemExit(f"{cwd} is not the full run after a reset: `dvc status` there names what differs")


# What README "Change a parameter and compare" shows after the sweep point, as a person types it; captured
# in a 200-column terminal into reports/sweep_example.md, which the README quotes
# (tests/test_readme.py checks the quote, and that every line fits 200 columns).
SWEEP_EXAMPLE = "sweep_example.md"
SWEEP_EXAMPLE_COLUMNS = 200
SWEEP_EXAMPLE_COMMANDS = (
    ["dvc", "exp", "show", "--only-changed", "--drop", "^(data|reports)/"],
    ["dvc", "metrics", "diff"],
    ["dvc", "params", "diff"],
)


def sweep_example(cwd: Path, env: dict[str, str], where: str, run_output: str) -> str:
    """The README's comparison commands run in ``cwd`` right after ``dvc exp run -S SWEEP_PARAM``
    (its results applied to the workspace; ``run_output`` is what that printed, of which the last two
    lines are shown), as a Markdown console block under a provenance line."""
    env = {**env, "COLUMNS": str(SWEEP_EXAMPLE_COLUMNS)}
    lines = [f"<!-- scripts/benchmark.py, {time.strftime('%Y-%m-%d')}, {where}; COLUMNS={SWEEP_EXAMPLE_COLUMNS} -->",
             "```console", f"$ dvc exp run -S {SWEEP_PARAM}", "...", *run_output.rstrip().splitlines()[-2:]]
    for command in SWEEP_EXAMPLE_COMMANDS:
        result = subprocess.run(command, cwd=cwd, env=env, text=True, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT)
        if result.returncode != 0:
            raise SystemExit(f"{shlex.join(command)} failed with exit code {result.returncode}:\n{result.stdout}")
        lines += [f"$ {shlex.join(command)}", *(line.rstrip() for line in result.stdout.rstrip().splitlines())]
    return "\n".join(lines + ["```"]) + "\n"
