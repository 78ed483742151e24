"""What ``dvc.yaml``, ``.gitignore`` and ``.dvcignore`` promise, checked without running a stage."""

from __future__ import annotations

import pytest

from conftest import REPO_ROOT, run
from reliability_pipeline import pipeline_stages


def test_the_only_metrics_are_the_headline():
    # `dvc exp show` and `dvc metrics diff` print every metric of every file declared as DVC
    # metrics: only the headline numbers are, so that they fit a 200-column terminal;
    # the per-stage files are plain outputs (still committed, cache: false) that the report reads.
    metrics = {path: spec.name for spec in pipeline_stages() for path in spec.metrics}
    assert metrics == {"reports/metrics/headline.json": "report"}
    outs = {path for spec in pipeline_stages() for path in spec.outs}
    assert {"reports/metrics/expert.json", "reports/metrics/dataset.json"} <= outs


def test_no_stage_writes_wall_clock():
    # A rerun must leave git status clean; scripts/benchmark.py measures time instead.
    outs = {path for spec in pipeline_stages() for path in spec.outs}
    assert not {path for path in outs if "timing" in path}


@pytest.mark.parametrize("path", [".venv/bin/python", "src/dtla/__pycache__/config.cpython-311.pyc",
                                  "src/dtla.egg-info/PKG-INFO", ".pytest_cache/README.md", "data/expert/seed_0/model.pt"])
def test_git_ignores(path):
    assert run(["git", "check-ignore", "--no-index", "-q", path], REPO_ROOT, check=False).returncode == 0


@pytest.mark.parametrize("path", ["src/dtla/envs/__pycache__/tasks.cpython-311.pyc", "src/dtla/data/x.pyc",
                                  "src/dtla.egg-info/PKG-INFO", ".pytest_cache/README.md"])
def test_dvc_ignores_byte_code_and_tool_caches(path):
    # Directory deps (src/dtla/envs, ...) must hash the same on every machine.
    assert run(["dvc", "check-ignore", "-q", path], REPO_ROOT, check=False).returncode == 0
