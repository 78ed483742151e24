"""The same params and seed give byte-identical outputs.

The tiny pipeline runs (``dvc repro``), then every stage runs a second time in a committed copy,
its outputs deleted first, as ``dvc repro --force`` would run it (tests/reliability_pipeline.py,
:func:`second_run`). Every file under ``data/`` and ``reports/`` (models, datasets, metrics,
DVCLive training curves, figures) must agree byte for byte; DVC must find every out at the md5
its ``dvc.lock`` records; and, since no stage writes wall-clock, ``git status`` stays clean.
"""

from __future__ import annotations

import pytest
import yaml

from conftest import run
from reliability_pipeline import built_pipeline, dag_order, file_hashes, pipeline_stages, second_run

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    return built_pipeline(tmp_path_factory), second_run(tmp_path_factory)


def test_every_stage_ran_twice_and_every_out_is_compared(two_runs):
    first, second = two_runs
    names = {spec.name for spec in pipeline_stages()}
    assert set(yaml.safe_load((first / "dvc.lock").read_text())["stages"]) == names
    order = dag_order(second)
    assert sorted(order) == sorted(names)
    assert order.index("expert") < order.index("dataset") < order.index("lam") < order.index("report")
    compared = file_hashes(first, "data", "reports")
    for spec in pipeline_stages():
        for out in spec.outs:
            assert any(path == out or path.startswith(out.rstrip("/") + "/") for path in compared), f"{spec.name}: {out}"


def test_two_runs_give_identical_files(two_runs):
    first, second = two_runs
    assert file_hashes(first, "data", "reports") == file_hashes(second, "data", "reports")


def test_dvc_finds_the_second_runs_outs_at_the_locked_md5(two_runs):
    _, second = two_runs
    assert "Data and pipelines are up to date." in run(["dvc", "status"], second).stdout


def test_a_second_run_of_every_stage_leaves_git_status_clean(two_runs):
    # The committed files (dvc.lock, reports/) must not change when every stage reruns: no
    # wall-clock, no timestamps, nothing but results.
    _, second = two_runs
    assert run(["git", "status", "--porcelain"], second).stdout == ""
