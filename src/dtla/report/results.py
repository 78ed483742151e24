"""``reports/results.csv``: every result of every stage, in one tidy table.

Columns (issue 3): ``table, method, env, n_labelled, n_unlabelled, seed, metric, value``, one
row per seed; an empty cell where a column does not apply. Stages write their own rows into
their metrics JSON under ``"results"``; :func:`gather_results` only collects them from the exact
files of the current grid (the report stage derives the list from the params), so a new table's
stage needs no change here and a stale file from another grid is never read.

The policies' rows (Tables 3-5, paper A.2): ``vpt_bc`` in table 3 and ``la_policy`` in table 4,
each at (L = ``n_labelled``, N = ``n_unlabelled``); ``bc`` (no L), ``prompt_dtla`` and
``prompt_dtla_paper`` (L = the decoder's) in table 5. Metrics: ``best_*`` is the best of the
evaluation checkpoints (the paper's protocol), ``final_*`` the final checkpoint on more
episodes; ``final_return_wrong_prompt`` / ``final_return_no_prompt`` are Prompt-DTLA's prompt
controls (a same-room demonstration of another target; no demonstration).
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
METHODS = ("lam_decoder", "vpt_idm", "bc", "vpt_bc", "la_policy", "prompt_dtla", "prompt_dtla_paper")
ENVS = ("GoToDoorRandom", "GoToDoorNew")
METRICS = ("accuracy", "best_return", "final_return", "best_fraction_of_optimal", "final_fraction_of_optimal",
           "final_return_wrong_prompt", "final_return_no_prompt")
# Table 5's rows, in the paper's order (Prompt-DTLA with the paper's own recipe last).
TABLE5_METHODS = ("bc", "vpt_bc", "la_policy", "prompt_dtla", "prompt_dtla_paper")
# The paper's baselines of Prompt-DTLA (section 4.1).
BASELINES = ("bc", "vpt_bc", "la_policy")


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


def gather_results(paths: Iterable[Path]) -> tuple[list[dict[str, Any]], list[Path]]:
    """The ``"results"`` rows of exactly ``paths``, sorted, and those of ``paths`` that do not exist.

    Only the listed files are read (never whatever else their folder holds), so the report
    shows the current grid and nothing of an older one.
    """
    rows, missing = [], []
    for path in paths:
        if not path.is_file():
            missing.append(path)
            continue
        payload = json.loads(path.read_text())
        if isinstance(payload, dict):
            rows += [check_row(row, str(path)) for row in payload.get("results", [])]
    return sorted(rows, key=_sort_key), missing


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


def mean_or_none(values: list[float] | None) -> float | None:
    """The mean over seeds, or None where there are no values."""
    return mean_and_standard_error(values)[0] if values else None


def table5_values(rows: Iterable[dict[str, Any]], n_labelled: int) -> dict[tuple, list[float]]:
    """Table 5's values over seeds, keyed by (method, env, n_unlabelled, metric).

    Table 5 holds BC and Prompt-DTLA's own rows, and takes VPT-BC and the LA policy from
    Tables 3 and 4 at L = ``n_labelled`` (``policies.table5_n_labelled``; paper: 20).
    """
    values: dict[tuple, list[float]] = {}
    for (table, method, env, labelled, n_unlabelled, metric), seeds in aggregate(rows).items():
        if table in (3, 4, 5) and labelled in (None, n_labelled):
            values[(method, env, n_unlabelled, metric)] = seeds
    return values


# results.csv's Table 1 accuracy at this n and Table 5 at this N make the headline numbers.
HEADLINE_N_LABELLED = 10
HEADLINE_N_UNLABELLED = 1000
# Headline key of each prompt-control metric.
PROMPT_CONTROLS = {"right": "final_return", "wrong": "final_return_wrong_prompt", "none": "final_return_no_prompt"}


def headline_metrics(rows: list[dict[str, Any]], n_labelled: int) -> dict[str, float | None]:
    """The numbers ``dvc exp show`` compares: means over seeds, 4 decimals, None where missing.

    The keys are the same whatever has run, so that experiments line up column by column.
    """
    table5 = table5_values(rows, n_labelled)
    n, big_n = HEADLINE_N_LABELLED, HEADLINE_N_UNLABELLED
    means: dict[str, float | None] = {}
    for method in ("lam_decoder", "vpt_idm"):
        accuracies = [row["value"] for row in rows if (row["table"], row["method"], row["env"], row["n_labelled"],
                                                       row["metric"]) == (1, method, "GoToDoorRandom", n, "accuracy")]
        means[f"table1/GoToDoorRandom/{method}/accuracy_n{n}"] = mean_or_none(accuracies)
    for env in ENVS:
        for method in TABLE5_METHODS:
            for metric in ("final_return", "best_return"):
                means[f"table5/{env}/{method}/{metric}"] = mean_or_none(table5.get((method, env, big_n, metric)))
    for method in ("prompt_dtla", "prompt_dtla_paper"):
        for control, metric in PROMPT_CONTROLS.items():
            values = table5.get((method, "GoToDoorNew", big_n, metric))
            means[f"prompts/GoToDoorNew/{method}/{control}"] = mean_or_none(values)
    return {key: None if value is None else round(value, 4) for key, value in means.items()}
