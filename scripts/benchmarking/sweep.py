"""The README's sweep point, ``dvc exp run -S lam.num_codes=30``, after the full run in the same
clone and cache, and the README's comparison commands on it (``reports/sweep_example.md``)."""

from __future__ import annotations

import shlex
import subprocess
import time
from pathlib import Path

from benchmarking.repro import STAGE_START

SWEEP_PARAM = "lam.num_codes=30"  # the README's sweep point


def measure_sweep(cwd: Path, env: dict[str, str], log_path: Path, where: str = "its clone after dvc repro") -> dict:
    """``dvc exp run -S lam.num_codes=30`` after the full run, in the same clone and cache: its
    wall-clock and the stages it ran (the run is committed first: ``dvc exp run`` needs a commit),
    then the README's comparison commands on it (``"example"``, for ``reports/sweep_example.md``)."""
    subprocess.run(["git", "add", "-A"], cwd=cwd, check=True, capture_output=True)
    staged = subprocess.run(["git", "diff", "--cached", "--quiet"], cwd=cwd).returncode != 0
    if staged:  # a kept clone timed before (--sweep-in) holds this commit already
        subprocess.run(["git", "-c", "user.name=benchmark", "-c", "user.email=benchmark@localhost", "commit", "-qm",
                        "benchmark: the full run"], cwd=cwd, check=True, capture_output=True)
    started = time.perf_counter()
    result = subprocess.run(["dvc", "exp", "run", "-S", SWEEP_PARAM], cwd=cwd, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - started
    log_path.write_text(result.stdout)
    if result.returncode != 0:
        raise SystemExit(f"dvc exp run failed with exit code {result.returncode}; its output is in {log_path}")
    ran = [line.split("'")[1] for line in result.stdout.splitlines() if STAGE_START.match(line)]
    return {"params": SWEEP_PARAM, "wall_s": wall, "stages_run": ran, "example": sweep_example(cwd, env, where, result.stdout)}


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
