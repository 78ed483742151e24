"""The same params and seed give byte-identical outputs (issue 4, "Determinism").

The tiny pipeline runs in two fresh repositories; the md5 that ``dvc.lock`` records for every
out (models, datasets, metrics, DVCLive training curves) must agree. No stage writes wall-clock,
so a forced rerun of every stage in a committed repository leaves ``git status`` clean (issue 7).
"""

from __future__ import annotations

import pytest
import yaml

from conftest import make_dvc_repo, run
from reliability_pipeline import PIPELINE_PARAMS, built_pipeline, copy_repo, file_hashes, output_hashes, pipeline_stages


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    first = built_pipeline(tmp_path_factory)
    second = make_dvc_repo(tmp_path_factory.mktemp("second-run") / "repo", PIPELINE_PARAMS)
    run(["dvc", "repro"], second)
    return first, second


@pytest.mark.slow
def test_every_stage_ran_and_every_out_is_compared(two_runs):
    first, _ = two_runs
    assert set(yaml.safe_load((first / "dvc.lock").read_text())["stages"]) == {s.name for s in pipeline_stages()}
    compared = output_hashes(first)
    for spec in pipeline_stages():
        for out in spec.outs:
            assert out in compared, f"{spec.name}: {out}"


@pytest.mark.slow
def test_two_runs_give_identical_outputs(two_runs):
    first, second = two_runs
    assert output_hashes(first) == output_hashes(second)


@pytest.mark.slow
def test_two_runs_give_identical_metrics_files(two_runs):
    first, second = two_runs
    metrics = file_hashes(first, "reports/metrics")
    assert metrics and metrics == file_hashes(second, "reports/metrics")


@pytest.mark.slow
def test_a_forced_rerun_of_every_stage_leaves_git_status_clean(tmp_path_factory):
    # The committed files (dvc.lock, reports/) must not change when every stage reruns: no
    # wall-clock, no timestamps, nothing but results. `dvc repro -f` reruns even cached stages.
    repo = copy_repo(built_pipeline(tmp_path_factory), tmp_path_factory.mktemp("rerun") / "repo")
    run(["git", "add", "-A"], repo)
    run(["git", "commit", "-qm", "pipeline ran"], repo)
    assert run(["git", "status", "--porcelain"], repo).stdout == ""
    rerun = run(["dvc", "repro", "-f"], repo).stdout
    assert {f"Running stage '{spec.name}'" for spec in pipeline_stages()} <= set(rerun.replace("':", "'").splitlines())
    assert run(["git", "status", "--porcelain"], repo).stdout == ""
