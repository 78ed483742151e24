"""Benchmark: environment throughput, and the wall-clock and peak memory of each DVC stage.

Run from the repository root after ``dvc repro`` (it reads each stage's exact command and
dependencies from ``dvc.lock``)::

    python scripts/benchmark.py                      # every locked stage
    python scripts/benchmark.py --stages expert dataset

Each stage's locked command reruns in a scratch copy of the repository (its ``data/`` deps
copied in), so the repository's own outputs are never touched. Results go to
``reports/benchmarks.md``. This is a measurement, not a test: numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import yaml

import dtla  # noqa: F401  (registers the environments)
from dtla.atomic import write_text
from dtla.data.trajectories import TrajectoryStore
from dtla.envs import ENV_IDS, split_tasks
from dtla.training.ppo import make_vector_env
from dtla.training.rollout import OraclePolicy, cycled_specs, run_episodes

REPO = Path(__file__).resolve().parents[1]


def env_steps_per_second(n_steps: int = 20_000) -> float:
    env = gym.make(ENV_IDS["GoToDoorRandom"])
    env.reset(seed=0)
    env.action_space.seed(0)
    started = time.perf_counter()
    for _ in range(n_steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - started)


def vector_env_steps_per_second(num_envs: int = 32, n_steps: int = 1_000) -> float:
    envs = make_vector_env("GoToDoorRandom", num_envs, max_steps=30)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    started = time.perf_counter()
    for _ in range(n_steps):
        envs.step(rng.integers(0, 6, size=num_envs))
    seconds = time.perf_counter() - started
    envs.close()
    return num_envs * n_steps / seconds


def oracle_rollouts_per_second(n_episodes: int = 2_000) -> float:
    specs = cycled_specs(split_tasks(190, 0).train, n_episodes, seed=0)
    started = time.perf_counter()
    run_episodes(OraclePolicy(), specs, batch_size=256)
    return n_episodes / (time.perf_counter() - started)


def dataset_load_seconds() -> float | None:
    path = REPO / "data/dataset/train.npz"
    if not path.is_file():
        return None
    started = time.perf_counter()
    TrajectoryStore.load(path)
    return time.perf_counter() - started


def run_measured(cmd: str, cwd: Path) -> tuple[float, float, int]:
    """Run a shell command; return (wall-clock s, peak RSS MiB of the process tree's largest, exit code)."""
    started = time.perf_counter()
    process = subprocess.Popen(cmd, shell=True, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    seconds = time.perf_counter() - started
    # ru_maxrss of a waited child is in KiB on Linux: the shell and the stage process it ran.
    return seconds, usage.ru_maxrss / 1024, os.waitstatus_to_exitcode(status)


def benchmark_stages(names: list[str] | None) -> list[tuple[str, float, float]]:
    lock = yaml.safe_load((REPO / "dvc.lock").read_text())["stages"]
    names = names or list(lock)
    rows = []
    with tempfile.TemporaryDirectory(prefix="dtla-bench-") as scratch:
        root = Path(scratch)
        for name in ("params.yaml", "dvc.yaml"):
            shutil.copy(REPO / name, root / name)
        for name in names:
            stage = lock[name]
            for dep in stage.get("deps", []):
                source = REPO / dep["path"]
                if dep["path"].startswith("data/") and source.exists() and not (root / dep["path"]).exists():
                    target = root / dep["path"]
                    target.parent.mkdir(parents=True, exist_ok=True)
                    (shutil.copytree if source.is_dir() else shutil.copy)(source, target)
            print(f"benchmark: {name}: {stage['cmd']}", flush=True)
            seconds, peak_mib, code = run_measured(stage["cmd"], root)
            if code != 0:
                raise SystemExit(f"stage {name} failed with exit code {code}")
            rows.append((name, seconds, peak_mib))
            print(f"  {seconds:.1f} s, peak {peak_mib:.0f} MiB", flush=True)
    return rows


def render(micro: dict[str, str], stages: list[tuple[str, float, float]]) -> str:
    cpu = platform.processor() or platform.machine()
    lines = [
        "# Benchmarks",
        "",
        f"Measured by `python scripts/benchmark.py` on {os.cpu_count()} CPU cores ({cpu}), "
        f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}. Each stage reran its "
        "`dvc.lock` command at the committed params in a scratch copy of the repository.",
        "",
        "## Environment and data",
        "",
        "| measurement | value |",
        "|---|---|",
        *[f"| {name} | {value} |" for name, value in micro.items()],
        "",
        "## Stages (default params)",
        "",
        "| stage | wall-clock (s) | peak memory (MiB) |",
        "|---|---:|---:|",
        *[f"| `{name}` | {seconds:.1f} | {peak:.0f} |" for name, seconds, peak in stages],
        f"| **total** | {sum(s for _, s, _ in stages):.1f} | max {max((p for *_, p in stages), default=0):.0f} |",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stages", nargs="*", help="stage names as in dvc.lock (default: all)")
    parser.add_argument("--output", default=str(REPO / "reports/benchmarks.md"))
    args = parser.parse_args()
    os.chdir(REPO)
    micro = {
        "env steps/s, one env (random actions)": f"{env_steps_per_second():,.0f}",
        "env steps/s, gymnasium SyncVectorEnv x 32": f"{vector_env_steps_per_second():,.0f}",
        "oracle episodes/s, batched rollouts (256 envs)": f"{oracle_rollouts_per_second():,.0f}",
    }
    load = dataset_load_seconds()
    if load is not None:
        micro["load 10k trajectories (train.npz)"] = f"{load:.3f} s"
    stages = benchmark_stages(args.stages)
    write_text(args.output, render(micro, stages))
    print(f"benchmark: wrote {args.output}")


if __name__ == "__main__":
    sys.exit(main())
