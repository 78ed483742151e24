"""A parameter sweep through DVC's experiment queue, as docs/guarantees.md "Sharing and scaling" shows.

Two values of the turned recipe's door-head weight (``prompt_dtla.turned_recipe_door_weight``, the
lever docs/deviations.md weighs) are queued with one ``dvc exp run --queue -S key=a,b``, run by
``dvc queue start -j 2`` (two workers side by side), and both experiments must come out of
``dvc exp show --json`` finished, each with its own value. Each reran the turned recipe and what
depends on it, and nothing else (its ``dvc queue logs``): not the other recipes, the LAMs or the
baselines, whose params it did not change (``tests/test_params_tracking.py`` checks the keys stage
by stage; ``tests/test_pipeline.py`` which stages a ``lam.*`` change reruns). The README's example
sweeps ``lam.num_codes``; the queue works the same for any key, and this one's downstream is five
tiny stages an experiment where the LAMs' is twenty, on both cores.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any, Iterator

import pytest

from conftest import downstream, run, stages_run
from reliability_pipeline import PIPELINE_PARAMS, built_pipeline, copy_repo, pipeline_stages

pytestmark = pytest.mark.slow

KEY = ("prompt_dtla", "turned_recipe_door_weight")
SWEEP = (0.0, 0.5)
assert PIPELINE_PARAMS[KEY[0]][KEY[1]] not in SWEEP  # both values are changes
TIMEOUT_S = 900


def experiments(show: list[dict[str, Any]]) -> Iterator[dict[str, Any]]:
    """Every experiment revision in ``dvc exp show --json`` (DVC 3 layout)."""
    for baseline in show:
        for experiment in baseline.get("experiments") or []:
            yield from experiment.get("revs", [])


def swept_value(revision: dict[str, Any]) -> float:
    return revision["data"]["params"]["params.yaml"]["data"][KEY[0]][KEY[1]]


@pytest.fixture
def repo(tmp_path_factory) -> Iterator[Path]:
    repo = copy_repo(built_pipeline(tmp_path_factory), tmp_path_factory.mktemp("sweep") / "repo")
    run(["git", "add", "-A"], repo)
    run(["git", "commit", "-qm", "pipeline ran"], repo)
    yield repo
    run(["dvc", "queue", "stop", "--kill"], repo, check=False)  # no worker outlives the test


def test_queued_sweep_runs_both_values(repo):
    run(["dvc", "exp", "run", "--queue", "-S", f"{'.'.join(KEY)}={SWEEP[0]},{SWEEP[1]}"], repo)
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
    assert sorted(swept_value(rev) for rev in finished) == sorted(SWEEP)
    for rev in finished:  # each experiment ran through to the report's headline metrics
        metrics = rev["data"]["metrics"]
        assert "reports/metrics/headline.json" in metrics, sorted(metrics)

    # Each experiment's own log: the turned recipe and its dependants reran, nothing else. The
    # gate tracks the whole file; its output, a constant stamp, reruns nobody.
    turned = {spec.name for spec in pipeline_stages() if spec.group == "prompt_dtla_turned"}
    expected = {"validate_params"} | downstream(turned, repo)
    assert {"prompt_dtla_turned@16", "prompt_shift_turned@16", "report"} <= expected
    assert not {name for name in expected if name.split("@")[0] in {"prompt_dtla", "prompt_dtla_paper", "prompt_shift",
                                                                     "lam", "decoder", "bc", "la_policy"}}
    tasks = re.findall(r"^(\w+)\s.*\bSuccess\b", status, re.MULTILINE)
    assert len(tasks) == 2, status
    for task in tasks:
        log = run(["dvc", "queue", "logs", task], repo).stdout
        assert stages_run(log) == expected, log
