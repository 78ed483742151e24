"""``scripts/benchmark.py`` times one ``dvc repro`` in a fresh clone, here of a few tiny stages
(matrix stages among them, whose lock DVC writes once, after the last)."""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path

import pytest

from conftest import REPO_ROOT, load_script, make_dvc_repo, run
from reliability_pipeline import PIPELINE_PARAMS, built_pipeline

pytestmark = pytest.mark.slow


def test_benchmark_times_a_repro_in_a_fresh_clone(tmp_path):
    repo = make_dvc_repo(tmp_path / "repo", PIPELINE_PARAMS)
    env = {**os.environ, "TMPDIR": str(tmp_path)}  # the kept scratch folder goes with the test's
    output = run([sys.executable, str(REPO_ROOT / "scripts" / "benchmark.py"), "--repo", str(repo), "--keep",
                  "--stages", "tasks_figure", "decoder"], tmp_path, env=env).stdout
    assert "mean busy cores" in output
    assert not (repo / "data").exists()  # the clone ran, not the repository

    summary = json.loads((repo / "reports" / "metrics" / "benchmark.json").read_text())
    stages = summary["repro"]["stages"]
    names = [stage["name"] for stage in stages]
    assert names[0] == "validate_params"  # DVC's order: every stage depends on it
    assert set(names) == {"validate_params", "tasks_figure", "expert", "dataset", "lam", "decoder@2", "decoder@4"}
    assert summary["targets"] == ["tasks_figure", "decoder"] and summary["sweep"] is None  # no sweep after targets
    figure = stages[names.index("tasks_figure")]
    assert figure["cmd"] == "python -m dtla.stages.tasks_figure"
    total = summary["dvc_repro_wall_s"]
    assert 0 < sum(stage["wall_s"] for stage in stages) <= total
    assert all(stage["wall_s"] > 0 and stage["cpu_s"] > 0 for stage in stages), stages
    assert figure["peak_rss_mib"] > 50  # python, numpy and matplotlib
    assert 0 < summary["mean_busy_cores"] <= summary["machine"]["cpu_cores"]
    assert summary["throughput"]["env_steps_per_s"] > 100
    assert set(summary["machine"]["isa_flags"]) == {"avx2", "avx512f", "avx512_bf16", "amx"}
    # The time outside a stage's seed jobs, from the job times its process noted (a seed a job: the
    # decoder trains seed 0 and the claims' seed 3).
    decoder = stages[names.index("decoder@2")]
    assert decoder["jobs"] == 2 and 0 < decoder["jobs_s"] < decoder["wall_s"]
    assert decoder["outside_jobs_s"] == pytest.approx(decoder["wall_s"] - decoder["jobs_s"], abs=1e-3)
    assert figure["jobs_s"] is None and figure["outside_jobs_s"] is None  # no seed jobs: nothing to subtract

    markdown = (repo / "reports" / "benchmarks.md").read_text()
    assert f"dvc repro wall-clock: {total:.1f} s" in markdown and "| `tasks_figure` |" in markdown
    assert f"| `decoder@2` | {decoder['wall_s']:.1f} | {decoder['outside_jobs_s']:.1f} |" in markdown

    # The measurements after the repro, again from the kept scratch folder's record of it.
    scratch = re.search(r"benchmark: kept (\S+)", output).group(1)
    assert scratch.startswith(str(tmp_path))
    (repo / "reports" / "metrics" / "benchmark.json").unlink()
    run([sys.executable, str(REPO_ROOT / "scripts" / "benchmark.py"), "--repo", str(repo), "--resume", scratch],
        tmp_path, env=env)
    resumed = json.loads((repo / "reports" / "metrics" / "benchmark.json").read_text())
    assert resumed["repro"] == summary["repro"] and resumed["dvc_repro_wall_s"] == total
    # Resumed with the recorded targets: still no sweep (which would run the whole DAG).
    assert resumed["targets"] == summary["targets"] and resumed["sweep"] is None
    assert not (Path(scratch) / "sweep.log").exists()


def test_the_evaluation_breakdown_prompts_as_the_stage_does(tmp_path_factory, monkeypatch):
    """The benchmark's timed evaluation runs the stage's own prompt assignment on a trained model."""
    benchmark = load_script("benchmark")  # the CLI, which hands on scripts/benchmarking/update.py's function
    root = built_pipeline(tmp_path_factory)
    monkeypatch.chdir(root)  # the function changes into the clone: back to this folder afterwards
    n_unlabelled = PIPELINE_PARAMS["prompt_dtla"]["n_unlabelled"][0]
    seconds = benchmark.evaluation_breakdown(root, n_unlabelled)
    assert set(seconds) == {"checkpoint evaluation (s)", "final evaluation (s)"}
    assert all(value > 0 for value in seconds.values())


def test_the_quick_look_runs_what_only_the_sweep_points_run_cache_would_restore(tmp_path):
    # One stage of one param: after the full run (x = 1) a sweep point (x = 2) leaves its run-cache
    # entry and its results in the workspace. The quick look at x = 2 must run the stage, as from
    # the full run alone, not restore it; the full run's own entry stays, and the workspace is the
    # full run's again afterwards.
    sys.path.insert(0, str(REPO_ROOT / "scripts"))
    from benchmarking.sweep import measure_quick_look

    repo = tmp_path / "repo"
    repo.mkdir()
    (repo / "params.yaml").write_text("x: 1\n")
    (repo / "dvc.yaml").write_text(
        "stages:\n  square:\n    cmd: python -c \"import yaml; x = yaml.safe_load(open('params.yaml'))['x']; "
        "open('out.txt', 'w').write(str(x * x))\"\n    params: [x]\n    outs: [out.txt]\n")
    for command in (["git", "init", "-q"], ["git", "config", "user.email", "t@example.com"],
                    ["git", "config", "user.name", "t"], ["dvc", "init", "-q"], ["dvc", "repro", "-q"],
                    ["git", "add", "-A"], ["git", "commit", "-qm", "the full run"]):
        run(command, repo)
    runs = repo / ".dvc" / "cache" / "runs"
    full_run_entries = sorted(p for p in runs.rglob("*") if p.is_file())
    full_run_finished = max(p.stat().st_mtime for p in full_run_entries)
    assert "Running stage 'square'" in run(["dvc", "exp", "run", "-S", "x=2"], repo).stdout
    assert (repo / "out.txt").read_text() == "4"  # the sweep point's results applied

    look = measure_quick_look(repo, dict(os.environ), tmp_path / "quick_look.log", full_run_finished, ("-S", "x=2"))
    assert look["stages_run"] == ["square"] and look["run_cache_entries_removed"] == 1
    assert look["command"] == "dvc exp run -S x=2" and look["wall_s"] > 0
    assert (repo / "out.txt").read_text() == "1" and (repo / "params.yaml").read_text() == "x: 1\n"
    assert all(p.is_file() for p in full_run_entries)
