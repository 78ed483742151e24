"""The same params and seed give byte-identical outputs.

The tiny pipeline runs, then every stage runs again (``dvc repro -f`` in a committed copy); the
md5 that ``dvc.lock`` records for every out (models, datasets, metrics, DVCLive training curves)
must agree, and, since no stage writes wall-clock, ``git status`` stays clean.
"""

from __future__ import annotations

import pytest
import yaml

from conftest import run
from reliability_pipeline import built_pipeline, copy_repo, file_hashes, output_hashes, pipeline_stages


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    """The tiny pipeline, and a committed copy of it in which `dvc repro -f` ran every stage
    again from its inputs (DVC deletes a stage's outputs before it runs): two runs."""
    first = built_pipeline(tmp_path_factory)
    second = copy_repo(first, tmp_path_factory.mktemp("rerun") / "repo")
    run(["git", "add", "-A"], second)
    run(["git", "commit", "-qm", "pipeline ran"], second)
    assert run(["git", "status", "--porcelain"], second).stdout == ""
    rerun = run(["dvc", "repro", "-f"], second).stdout
    return first, second, rerun


@pytest.mark.slow
def test_every_stage_ran_and_every_out_is_compared(two_runs):
    first, _, rerun = two_runs
    assert set(yaml.safe_load((first / "dvc.lock").read_text())["stages"]) == {s.name for s in pipeline_stages()}
    assert {f"Running stage '{spec.name}'" for spec in pipeline_stages()} <= set(rerun.replace("':", "'").splitlines())
    compared = output_hashes(first)
    for spec in pipeline_stages():
        for out in spec.outs:
            assert out in compared, f"{spec.name}: {out}"


@pytest.mark.slow
def test_two_runs_give_identical_outputs(two_runs):
    first, second, _ = two_runs
    assert output_hashes(first) == output_hashes(second)


@pytest.mark.slow
def test_two_runs_give_identical_metrics_files(two_runs):
    first, second, _ = two_runs
    metrics = file_hashes(first, "reports/metrics")
    assert metrics and metrics == file_hashes(second, "reports/metrics")


@pytest.mark.slow
def test_a_forced_rerun_of_every_stage_leaves_git_status_clean(two_runs):
    # The committed files (dvc.lock, reports/) must not change when every stage reruns: no
    # wall-clock, no timestamps, nothing but results.
    _, second, _ = two_runs
    assert run(["git", "status", "--porcelain"], second).stdout == ""
