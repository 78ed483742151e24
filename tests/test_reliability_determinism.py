"""The same params and seed give byte-identical outputs (issue 4, "Determinism").

The tiny pipeline runs in two fresh repositories; the md5 that ``dvc.lock`` records for every
out (models, datasets, metrics) must agree, and so must every DVCLive training curve except
the wall-clock ones (:data:`reliability_pipeline.TIMING_LOGS` and the timing files).
"""

from __future__ import annotations

import pytest
import yaml

from conftest import make_dvc_repo, run
from reliability_pipeline import PIPELINE_PARAMS, TIMING_FOLDER, built_pipeline, file_hashes, output_hashes, pipeline_stages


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
            if not out.startswith(TIMING_FOLDER):
                assert any(path == out or path.startswith(out + "/") for path in compared), f"{spec.name}: {out}"


@pytest.mark.slow
def test_two_runs_give_identical_outputs(two_runs):
    first, second = two_runs
    assert output_hashes(first) == output_hashes(second)


@pytest.mark.slow
def test_two_runs_give_identical_metrics_files(two_runs):
    first, second = two_runs
    metrics = file_hashes(first, "reports/metrics")
    assert metrics and metrics == file_hashes(second, "reports/metrics")
