"""A parameter sweep through DVC's experiment queue, as README "Sharing and scaling" shows (issue 7).

Two values of ``lam.num_codes`` are queued with one ``dvc exp run --queue -S key=a,b``, run by
``dvc queue start -j 2`` (two workers side by side), and both experiments must come out of
``dvc exp show --json`` finished, each with its own value.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any, Iterator

import pytest

from conftest import run
from reliability_pipeline import PIPELINE_PARAMS, built_pipeline, copy_repo

pytestmark = pytest.mark.slow

SWEEP = (PIPELINE_PARAMS["lam"]["num_codes"] // 2, PIPELINE_PARAMS["lam"]["num_codes"] // 4)
TIMEOUT_S = 900


def experiments(show: list[dict[str, Any]]) -> Iterator[dict[str, Any]]:
    """Every experiment revision in ``dvc exp show --json`` (DVC 3 layout)."""
    for baseline in show:
        for experiment in baseline.get("experiments") or []:
            yield from experiment.get("revs", [])


def num_codes(revision: dict[str, Any]) -> int:
    return revision["data"]["params"]["params.yaml"]["data"]["lam"]["num_codes"]


@pytest.fixture
def repo(tmp_path_factory) -> Iterator[Path]:
    repo = copy_repo(built_pipeline(tmp_path_factory), tmp_path_factory.mktemp("sweep") / "repo")
    run(["git", "add", "-A"], repo)
    run(["git", "commit", "-qm", "pipeline ran"], repo)
    yield repo
    run(["dvc", "queue", "stop", "--kill"], repo, check=False)  # no worker outlives the test


def test_queued_sweep_runs_both_values(repo):
    run(["dvc", "exp", "run", "--queue", "-S", f"lam.num_codes={SWEEP[0]},{SWEEP[1]}"], repo)
    queued = run(["dvc", "queue", "status"], repo).stdout
    assert queued.count("Queued") == 2, queued

    run(["dvc", "queue", "start", "-j", "2"], repo)
    deadline = time.monotonic() + TIMEOUT_S
    while True:
        status = run(["dvc", "queue", "status"], repo).stdout
        if "Queued" not in status and "Running" not in status:
            break
        assert time.monotonic() < deadline, status
        time.sleep(5)
    assert status.count("Success") == 2, status

    show = json.loads(run(["dvc", "exp", "show", "--json"], repo).stdout)
    finished = [rev for rev in experiments(show) if rev.get("data") and not rev.get("error")]
    assert sorted(num_codes(rev) for rev in finished) == sorted(SWEEP)
    for rev in finished:  # each experiment ran through to the report's headline metrics
        metrics = rev["data"]["metrics"]
        assert "reports/metrics/headline.json" in metrics, sorted(metrics)
