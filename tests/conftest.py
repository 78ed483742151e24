"""Shared fixtures: tiny params and throwaway DVC repositories that run the real stages."""

from __future__ import annotations

import copy
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import types
from pathlib import Path
from typing import Any

import pytest
import yaml

REPO_ROOT = Path(__file__).resolve().parents[1]

# Small enough that the expert + dataset stages run in seconds, large enough to exercise
# every code path (several PPO updates, several tasks per file, batched rollouts).
TINY_OVERRIDES: dict[str, Any] = {
    "env": {"heldout_tasks": 10},
    # The tiny expert is far from the oracle: no bar (tests/test_dataset.py checks the bar itself).
    # One worker: a stage of both seed lists trains two seeds here, and the params tracer
    # (tests/params_tracer.py) sees only the stage's own process, not forked workers.
    "expert": {"total_env_steps": 2048, "num_envs": 4, "rollout_steps": 64, "eval_episodes": 8,
               "min_success_rate": 0.0, "min_fraction_of_optimal": 0.0, "num_workers": 1},
    "dataset": {"n_trajectories": 48, "trajectories_per_task": 4, "prompts_per_task": 2,
                "new_tasks": 6, "rollout_batch": 16},
    # One worker: a lone seed would get the spare core's thread, and two-thread convolutions are
    # not bit-for-bit repeatable (the default run's three seeds get one thread each).
    "lam": {"train_steps": 30, "warmup_steps": 5, "log_every": 10, "batch_size": 32, "num_workers": 1},
    "labelled": {"n_trajectories": [2, 4], "max_steps": 50, "eval_every": 25, "patience": 2, "num_workers": 1},
    # One N and one L: five policy stages (tests/test_pipeline.py runs a grid of two of each).
    "policies": {"n_unlabelled": [16], "n_labelled": [4], "table5_n_labelled": 4,
                 "eval_checkpoints": 2, "eval_episodes": 4, "final_eval_episodes": 4, "num_workers": 1,
                 "figure_n_unlabelled": 16},
    "policy_mlp": {"train_steps": 20, "min_train_steps": 10, "batch_size": 16},
    "prompt_dtla": {"train_steps": 20, "min_train_steps": 10, "batch_size": 8, "n_unlabelled": [16],
                    "paper_recipe_n_unlabelled": [16], "turned_recipe_n_unlabelled": [16]},
    "prompt_shift": {"episodes": 8, "prompt_dtla_n_unlabelled": [16]},
    # One vanilla LAM: ten no-prior stages, each variant's code path once.
    "no_prior": {"lam_num_codes": [6], "policy_num_codes": [6], "prompt_dtla_n_unlabelled": [16]},
    # One claim seed, beside every seed list the tests use (0-2): the claims' stages run too.
    "claims": {"seeds": [3], "n_unlabelled": [16], "prompt_shift_n_unlabelled": [16]},
    # The reading recipe and one leave-one-out variant: each of its stages' code paths once.
    "prompt_dtla_reading": {"n_unlabelled": [16], "leave_one_out": ["ball"]},
}


def deep_update(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``base`` with ``overrides`` merged in, section by section."""
    merged = copy.deepcopy(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = deep_update(merged[key], value)
        else:
            merged[key] = value
    return merged


def default_params() -> dict[str, Any]:
    return yaml.safe_load((REPO_ROOT / "params.yaml").read_text())


def tiny_params(extra: dict[str, Any] | None = None) -> dict[str, Any]:
    params = deep_update(default_params(), TINY_OVERRIDES)
    return deep_update(params, extra or {})


def load_script(name: str) -> types.ModuleType:
    """A module of ``scripts/`` (not a package: they run as ``python scripts/<name>.py``)."""
    spec = importlib.util.spec_from_file_location(name, REPO_ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


def run(cmd: list[str], cwd: Path, check: bool = True, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run a command, returning its output; on failure show what it printed."""
    result = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, env=env)
    if check and result.returncode != 0:
        raise AssertionError(f"{' '.join(cmd)} failed ({result.returncode}):\n{result.stdout}\n{result.stderr}")
    return result


def stages_run(output: str) -> set[str]:
    """The stages a ``dvc repro`` / ``dvc exp run`` printed as run ("Running stage 'x':")."""
    return set(re.findall(r"^Running stage '([^']+)':", output, re.MULTILINE))


def dag_edges(repo: Path, target: str | None = None) -> list[tuple[str, str]]:
    """The (upstream, downstream) stage pairs of ``dvc dag`` (of ``target``)."""
    dag = ["dvc", "dag", "--dot"] + ([target] if target else [])
    return re.findall(r'"([^"]+)" -> "([^"]+)"', run(dag, repo).stdout)


def reached_from(names: set[str], edges: list[tuple[str, str]]) -> set[str]:
    """``names`` and every stage reached from them along ``edges`` ((from, to) pairs)."""
    reached, frontier = set(names), list(names)
    while frontier:
        stage = frontier.pop()
        for source, target_stage in edges:
            if source == stage and target_stage not in reached:
                reached.add(target_stage)
                frontier.append(target_stage)
    return reached


def downstream(names: set[str], repo: Path, target: str | None = None,
               edges: list[tuple[str, str]] | None = None) -> set[str]:
    """``names`` and every stage that depends on one of them, from ``dvc dag`` (of ``target``;
    or from ``edges`` already read)."""
    return reached_from(names, dag_edges(repo, target) if edges is None else edges)


def upstream(names: set[str], edges: list[tuple[str, str]]) -> set[str]:
    """``names`` and every stage they depend on."""
    return reached_from(names, [(target, source) for source, target in edges])


def make_dvc_repo(root: Path, params: dict[str, Any]) -> Path:
    """A fresh git + DVC repository holding this repo's pipeline and the given params."""
    root.mkdir(parents=True, exist_ok=True)
    for name in ("dvc.yaml", "pyproject.toml", ".gitignore"):
        shutil.copy(REPO_ROOT / name, root / name)
    shutil.copytree(REPO_ROOT / "src", root / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    run(["git", "init", "-q"], root)
    run(["git", "config", "user.email", "test@example.com"], root)
    run(["git", "config", "user.name", "test"], root)
    run(["dvc", "init", "-q"], root)
    shutil.copy(REPO_ROOT / ".dvcignore", root / ".dvcignore")  # over dvc init's empty one
    run(["dvc", "config", "core.analytics", "false"], root)
    run(["dvc", "config", "core.check_update", "false"], root)
    run(["git", "add", "-A"], root)
    run(["git", "commit", "-qm", "tiny pipeline"], root)  # DVCLive needs a commit to exist
    return root


@pytest.fixture(scope="session", autouse=True)
def quick_stage_starts(tmp_path_factory):
    """Each test worker's stages start forked from a process that imported their libraries
    (tests/zygote.py); ``DTLA_TEST_ZYGOTE=0`` runs them with the real interpreter."""
    if os.environ.get("DTLA_TEST_ZYGOTE", "1") == "0":
        yield
        return
    import zygote

    env, server = zygote.install(str(tmp_path_factory.mktemp("zygote")))
    with pytest.MonkeyPatch.context() as patch:  # the environment as it was, after the session
        for key, value in env.items():
            patch.setenv(key, value)
        try:
            yield
        finally:
            server.kill()
            server.wait()


def real_interpreter_env() -> dict[str, str]:
    """The environment with every stage run by the real interpreter, not forked (tests/zygote.py)."""
    import zygote

    return {key: value for key, value in os.environ.items() if key != zygote.SOCKET_VARIABLE}


@pytest.fixture
def tiny_repo(tmp_path: Path) -> Path:
    """A throwaway DVC repo with tiny params (no stage run yet)."""
    return make_dvc_repo(tmp_path / "repo", tiny_params())


@pytest.fixture
def in_tmp_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Run a test from an empty directory (stages resolve data/ and reports/ from the cwd)."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


# The order in which pytest-xdist hands out the modules (`--dist loadfile --no-loadscope-reorder`,
# pyproject.toml; a worker gets the next module when at most two of its tests are left): first
# the module whose first test builds the shared tiny pipeline (tests/reliability_pipeline.py),
# beside the modules that make their own repositories and a minute or two of modules that need none,
# so that no worker waits for the shared
# build with nothing to do; then the shared pipeline's readers, the longest first; the quick
# modules, in collection order, fill the gaps at the end.
MODULES_FIRST = (
    "test_reliability_determinism", "test_dataset", "test_minari", "test_ppo",
    # Modules of their own, a minute or two in all, while the shared pipeline is built.
    "test_policies", "test_report", "test_report_inputs", "test_shift", "test_evaluation", "test_reading",
    "test_no_cue", "test_reading_claims", "test_statistics",
    "test_pipeline", "test_sweep", "test_params_paper", "test_benchmark", "test_api", "test_params_tracking",
    "test_reliability_params", "test_reliability_interrupt", "test_reliability_remote", "test_reliability_split",
    "test_exp_show",
    "test_no_prior",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {name: i for i, name in enumerate(MODULES_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.stem, len(rank)))  # stable: each module's own order kept


os.environ.setdefault("DVC_NO_ANALYTICS", "1")
