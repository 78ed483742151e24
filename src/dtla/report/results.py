"""``reports/results.csv``: every result of every stage, in one tidy table.

Columns (issue 3): ``table, method, env, n_labelled, n_unlabelled, seed, metric, value``, one
row per seed; an empty cell where a column does not apply. Stages write their own rows into
their metrics JSON under ``"results"``; :func:`gather_results` only collects them, so a new
table's stage needs no change here.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any, Iterable

COLUMNS = ("table", "method", "env", "n_labelled", "n_unlabelled", "seed", "metric", "value")
METHODS = ("lam_decoder", "vpt_idm", "bc", "vpt_bc", "la_policy", "prompt_dtla")
ENVS = ("GoToDoorRandom", "GoToDoorNew")
METRICS = ("accuracy", "best_return", "final_return", "best_fraction_of_optimal", "final_fraction_of_optimal")


class ResultsError(ValueError):
    """A result row does not follow the fixed names of results.csv."""


def check_row(row: dict[str, Any], source: str) -> dict[str, Any]:
    missing = [c for c in COLUMNS if c not in row]
    if missing:
        raise ResultsError(f"{source}: result row lacks {missing}")
    for column, allowed in (("method", METHODS), ("env", ENVS), ("metric", METRICS)):
        if row[column] not in allowed:
            raise ResultsError(f"{source}: {column} = {row[column]!r}; allowed: {', '.join(allowed)}")
    if row["table"] not in (1, 3, 4, 5):
        raise ResultsError(f"{source}: table = {row['table']!r}; allowed: 1, 3, 4, 5")
    return {c: row[c] for c in COLUMNS}


def gather_results(metrics_dir: Path) -> list[dict[str, Any]]:
    """Every ``"results"`` row of every JSON file under ``metrics_dir``, sorted."""
    rows = []
    for path in sorted(metrics_dir.rglob("*.json")):
        payload = json.loads(path.read_text())
        if isinstance(payload, dict):
            rows += [check_row(row, str(path)) for row in payload.get("results", [])]
    return sorted(rows, key=_sort_key)


def _sort_key(row: dict[str, Any]) -> tuple:
    def number(value: Any) -> float:
        return -1.0 if value is None or value == "" else float(value)

    return (row["table"], METHODS.index(row["method"]), ENVS.index(row["env"]), number(row["n_labelled"]),
            number(row["n_unlabelled"]), row["seed"], METRICS.index(row["metric"]))


def to_csv(rows: Iterable[dict[str, Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({c: ("" if row[c] is None else row[c]) for c in COLUMNS})
    return buffer.getvalue()


def read_csv(text: str) -> list[dict[str, Any]]:
    """Rows back from results.csv, numbers parsed, empty cells as None."""
    rows = []
    for raw in csv.DictReader(io.StringIO(text)):
        row: dict[str, Any] = dict(raw)
        for column in ("table", "n_labelled", "n_unlabelled", "seed"):
            row[column] = int(row[column]) if row[column] != "" else None
        row["value"] = float(row["value"])
        rows.append(row)
    return rows


def mean_and_standard_error(values: list[float]) -> tuple[float, float]:
    """Mean and standard error (sample std / sqrt(k)); the error is 0 for a single value."""
    k = len(values)
    mean = sum(values) / k
    if k < 2:
        return mean, 0.0
    variance = sum((v - mean) ** 2 for v in values) / (k - 1)
    return mean, math.sqrt(variance / k)


def aggregate(rows: Iterable[dict[str, Any]]) -> dict[tuple, list[float]]:
    """Values over seeds, keyed by (table, method, env, n_labelled, n_unlabelled, metric)."""
    grouped: dict[tuple, list[float]] = defaultdict(list)
    for row in rows:
        key = (row["table"], row["method"], row["env"], row["n_labelled"], row["n_unlabelled"], row["metric"])
        grouped[key].append(row["value"])
    return dict(grouped)
