"""``dvc exp show`` a person can read: after one ``dvc exp run`` its metric columns are
the headline numbers only (``reports/metrics/headline.json``, the pipeline's only DVC metrics), at
most 30 of them, and they come first, right after the experiment's own columns."""

from __future__ import annotations

import csv
import io
import json

import pytest

from conftest import run
from reliability_pipeline import built_pipeline, copy_repo

pytestmark = pytest.mark.slow

HEADLINE = "reports/metrics/headline.json"
EXPERIMENT_COLUMNS = ("Experiment", "rev", "typ", "Created", "parent", "State", "Executor")


def flat_keys(data: dict, prefix: str = "") -> list[str]:
    """DVC's column names of a metrics file: nested keys joined by '.'."""
    keys = []
    for key, value in data.items():
        keys += flat_keys(value, f"{prefix}{key}.") if isinstance(value, dict) else [f"{prefix}{key}"]
    return keys


def test_exp_show_leads_with_the_headline_and_nothing_else(tmp_path_factory):
    repo = copy_repo(built_pipeline(tmp_path_factory), tmp_path_factory.mktemp("exp-show") / "repo")
    run(["git", "add", "-A"], repo)
    run(["git", "commit", "-qm", "pipeline ran"], repo)
    run(["dvc", "exp", "run"], repo)  # nothing changed: every stage is cached, one experiment recorded

    show = json.loads(run(["dvc", "exp", "show", "--json"], repo).stdout)
    [experiment] = [rev for baseline in show for exp in baseline.get("experiments") or [] for rev in exp["revs"]]
    metrics_files = experiment["data"]["metrics"]
    assert set(metrics_files) == {HEADLINE}, sorted(metrics_files)
    headline = flat_keys(metrics_files[HEADLINE]["data"])
    assert headline == sorted(json.loads((repo / HEADLINE).read_text()))
    assert all(value is not None for value in metrics_files[HEADLINE]["data"].values())  # shown, not dropped

    header = next(csv.reader(io.StringIO(run(["dvc", "exp", "show", "--csv"], repo).stdout)))
    first = [column for column in header if column not in EXPERIMENT_COLUMNS][:len(headline)]
    assert first == headline, header[:20]
    assert len(headline) <= 30
