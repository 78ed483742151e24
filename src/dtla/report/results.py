"""``reports/results.csv``: every result of every stage, in one tidy table.

Columns: ``table, method, env, n_labelled, n_unlabelled, seed, metric, value``, one
row per seed; an empty cell where a column does not apply. Stages write their own rows into
their metrics JSON under ``"results"``; :func:`gather_results` only collects them from the exact
files of the current grid (the report stage derives the list from the params), so a new table's
stage needs no change here and a stale file from another grid is never read.

The policies' rows (Tables 3-5, paper A.2): ``vpt_bc`` in table 3 and ``la_policy`` in table 4,
each at (L = ``n_labelled``, N = ``n_unlabelled``); ``bc`` (no L), ``prompt_dtla`` and
``prompt_dtla_paper`` (L = the decoder's) in table 5. Metrics: ``best_return`` /
``best_fraction_of_optimal`` is the best of the evaluation checkpoints (the paper's protocol:
chosen and scored on the same episodes, so biased upwards), ``final_*`` the final checkpoint on
more episodes; ``best_test_return`` / ``best_test_fraction_of_optimal`` that same best checkpoint
(chosen per env on the checkpoint episodes) scored again on as many test episodes as the final
one, with reset seeds of their own and the right prompt: the paper's choice without its
selection bias, and what the claims read; ``final_return_wrong_prompt`` / ``final_return_no_prompt`` are Prompt-DTLA's
prompt controls (a same-room demonstration of another target; no demonstration).
``teacher_forced_code_accuracy`` / ``teacher_forced_action_accuracy`` (every Prompt-DTLA stage, at
L = ``policies.table5_n_labelled``): on the held-out prompt demonstrations' transitions, given
another demonstration of the task as prompt and the true history, the share where the
transformer's prediction, snapped to the nearest code, is the LAM's code, and the share where
the decoder turns it into the true action.

``variant`` (the last column, so that a reader of the columns before it by position sees today's
rows unchanged): which pipeline a row belongs to (:class:`dtla.training.outputs.Variant`). Empty
for the default one (the LAM and the VPT IDM with the egocentric prior); ``no_prior`` for the
plain VPT IDM and VPT-BC on its labels; ``no_prior_k<K>`` for the vanilla LAM with K codes, its
decoder, and the LA policy and Prompt-DTLA on it. The method names are the same in every variant,
so every table and claim of the default pipeline reads only the rows with an empty variant
(:func:`aggregate`'s default); a file written before the column existed reads as default rows.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from collections import defaultdict
from pathlib import Path
from typing import Any, Iterable

from dtla.data.trajectories import DataError

COLUMNS = ("table", "method", "env", "n_labelled", "n_unlabelled", "seed", "metric", "value", "variant")
METHODS = ("lam_decoder", "vpt_idm", "bc", "vpt_bc", "la_policy", "prompt_dtla", "prompt_dtla_paper")
ENVS = ("GoToDoorRandom", "GoToDoorNew")
METRICS = ("accuracy", "best_return", "final_return", "best_fraction_of_optimal", "final_fraction_of_optimal",
           "best_test_return", "best_test_fraction_of_optimal", "final_return_wrong_prompt", "final_return_no_prompt",
           "teacher_forced_code_accuracy", "teacher_forced_action_accuracy")
# Table 5's rows, in the paper's order (Prompt-DTLA with the paper's own recipe last).
TABLE5_METHODS = ("bc", "vpt_bc", "la_policy", "prompt_dtla", "prompt_dtla_paper")
# The paper's baselines of Prompt-DTLA (section 4.1).
BASELINES = ("bc", "vpt_bc", "la_policy")
# The variant column: the default pipeline, the plain VPT IDM, a vanilla LAM with K codes.
DEFAULT_VARIANT, NO_PRIOR_IDM = "", "no_prior"
_NO_PRIOR_LAM = re.compile(r"no_prior_k[1-9][0-9]*")
VARIANTS_ALLOWED = '"" (the default), "no_prior", "no_prior_k<K>" (K a positive integer)'


def no_prior_lam(num_codes: int) -> str:
    """The variant of the vanilla LAM with ``num_codes`` codes and what is built on it."""
    return f"no_prior_k{num_codes}"


def is_variant(name: Any) -> bool:
    return name in (DEFAULT_VARIANT, NO_PRIOR_IDM) or (isinstance(name, str) and bool(_NO_PRIOR_LAM.fullmatch(name)))


class ResultsError(DataError):
    """A result row does not follow the fixed names of results.csv, or a metrics file the report
    reads is malformed or incomplete: a bad input file, so a stage exits with code 2 naming it
    (:func:`dtla.stages.run_stage`)."""


def check_row(row: dict[str, Any], source: str) -> dict[str, Any]:
    missing = [c for c in COLUMNS if c not in row]
    if missing:
        raise ResultsError(f"{source}: result row lacks {missing}")
    for column, allowed in (("method", METHODS), ("env", ENVS), ("metric", METRICS)):
        if row[column] not in allowed:
            raise ResultsError(f"{source}: {column} = {row[column]!r}; allowed: {', '.join(allowed)}")
    if row["table"] not in (1, 3, 4, 5):
        raise ResultsError(f"{source}: table = {row['table']!r}; allowed: 1, 3, 4, 5")
    if not is_variant(row["variant"]):
        raise ResultsError(f"{source}: variant = {row['variant']!r}; allowed: {VARIANTS_ALLOWED}")
    return {c: row[c] for c in COLUMNS}


def read_metrics(path: Path, *keys: str) -> dict[str, Any]:
    """A stage's metrics file, parsed; :class:`ResultsError` naming the file where it is not a
    JSON object or lacks one of ``keys`` (the fields its reader takes): a file of another format
    is a defect of its stage, never a partial run, so it stops the report."""
    try:
        payload = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ResultsError(f"{path}: not JSON ({error})") from None
    if not isinstance(payload, dict):
        raise ResultsError(f"{path}: holds a {type(payload).__name__}, not a JSON object")
    absent = [key for key in keys if key not in payload]
    if absent:
        raise ResultsError(f"{path}: lacks {', '.join(repr(key) for key in absent)}; "
                           f"it holds {', '.join(map(repr, payload)) or 'nothing'}")
    return payload


def gather_results(paths: Iterable[Path]) -> tuple[list[dict[str, Any]], list[Path]]:
    """The ``"results"`` rows of exactly ``paths``, sorted, and those of ``paths`` that do not exist.

    Only the listed files are read (never whatever else their folder holds), so the report
    shows the current grid and nothing of an older one. A listed file without a ``"results"``
    list is a :class:`ResultsError` naming it: every stage of the list writes one, so a file
    without it would otherwise drop that stage's rows without a word.
    """
    rows, missing = [], []
    for path in paths:
        if not path.is_file():
            missing.append(path)
            continue
        results = read_metrics(path, "results")["results"]
        if not isinstance(results, list):
            raise ResultsError(f"{path}: \"results\" is a {type(results).__name__}, not a list of rows")
        rows += [check_row(row, str(path)) for row in results]
    return sorted(rows, key=_sort_key), missing


def _sort_key(row: dict[str, Any]) -> tuple:
    def number(value: Any) -> float:
        return -1.0 if value is None or value == "" else float(value)

    # The variant right after the table: the default rows keep today's order, each variant's follow.
    return (row["table"], row["variant"], METHODS.index(row["method"]), ENVS.index(row["env"]),
            number(row["n_labelled"]), number(row["n_unlabelled"]), row["seed"], METRICS.index(row["metric"]))


def to_csv(rows: Iterable[dict[str, Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({c: ("" if row[c] is None else row[c]) for c in COLUMNS})
    return buffer.getvalue()


def read_csv(text: str) -> list[dict[str, Any]]:
    """Rows back from results.csv, numbers parsed, empty cells as None but the variant's ("")."""
    rows = []
    for raw in csv.DictReader(io.StringIO(text)):
        row: dict[str, Any] = dict(raw)
        row["variant"] = raw.get("variant") or DEFAULT_VARIANT  # absent from a file older than the column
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


def code_purity(counts: dict[str, list[int]]) -> float:
    """The share of transitions whose code's majority action is their own: Σ_c max_a n(c, a) / Σ n,
    from one env's code x action counts (``code_action_counts`` of a decoder's metrics)."""
    return sum(max(row) for row in counts.values()) / sum(sum(row) for row in counts.values())


def _keyed(rows: Iterable[dict[str, Any]], variant: str) -> Iterable[tuple[tuple, dict[str, Any]]]:
    """(key, row) of each row of ``variant``, keyed by (table, method, env, n_labelled, n_unlabelled, metric)."""
    for row in rows:
        if row["variant"] == variant:
            yield (row["table"], row["method"], row["env"], row["n_labelled"], row["n_unlabelled"], row["metric"]), row


class SeedList(list):
    """A cell's values over seeds (:func:`aggregate`), and ``lacking``: how many seeds the params
    expect that it has not (only a draft report has any: :func:`lacking_row`)."""

    lacking: int = 0


class SeedValues(dict):
    """{seed: value} of a cell (:func:`aggregate_by_seed`), and ``lacking``: the seeds the params
    expect that it has not (only a draft report has any). A claim on an arm with seeds lacking gives
    no verdict (:func:`dtla.report.statistics.contrast_test` counts them)."""

    lacking: frozenset = frozenset()


def lacking_row(row: dict[str, Any]) -> dict[str, Any]:
    """A placeholder row of a draft report: the seed the params expect where its stage's file lacks it
    (its value nan). Tables and claims count it as lacking, never as a number."""
    return {**row, "value": math.nan}


def _is_lacking(row: dict[str, Any]) -> bool:
    return isinstance(row["value"], float) and math.isnan(row["value"])


def aggregate(rows: Iterable[dict[str, Any]], variant: str = DEFAULT_VARIANT) -> dict[tuple, SeedList]:
    """Values over seeds of one ``variant`` (the default pipeline unless named), keyed by
    (table, method, env, n_labelled, n_unlabelled, metric); a draft's lacking seeds counted, not listed."""
    grouped: dict[tuple, SeedList] = defaultdict(SeedList)
    for key, row in _keyed(rows, variant):
        if _is_lacking(row):
            grouped[key].lacking += 1
        else:
            grouped[key].append(row["value"])
    return dict(grouped)


def aggregate_by_seed(rows: Iterable[dict[str, Any]], variant: str = DEFAULT_VARIANT) -> dict[tuple, SeedValues]:
    """:func:`aggregate` keeping the seeds: {key: {seed: value}}, so that a claim pairs the arms that
    share a seed (seed s of every method shares its expert, dataset, subsets and LAM). Raises on a
    seed given twice for one key."""
    grouped: dict[tuple, SeedValues] = defaultdict(SeedValues)
    for key, row in _keyed(rows, variant):
        if row["seed"] in grouped[key] or row["seed"] in grouped[key].lacking:
            raise ResultsError(f"{key} (variant {variant!r}) has seed {row['seed']} twice")
        if _is_lacking(row):
            grouped[key].lacking = grouped[key].lacking | {row["seed"]}
        else:
            grouped[key][row["seed"]] = row["value"]
    return dict(grouped)


def mean_or_none(values: list[float] | None) -> float | None:
    """The mean over seeds, or None where there are no values (or, in a draft, some seeds lack)."""
    return mean_and_standard_error(values)[0] if values and not getattr(values, "lacking", 0) else None


def table1_values(rows: Iterable[dict[str, Any]], by_seed: bool = False) -> dict[tuple[str, str, str, int], Any]:
    """{(variant, method, env, n_labelled): accuracies over seeds} of Table 1, every variant (with
    ``by_seed``, {seed: accuracy} as :func:`aggregate_by_seed`)."""
    rows = list(rows)
    grouping = aggregate_by_seed if by_seed else aggregate
    return {
        (variant, method, env, n): values
        for variant in sorted({row["variant"] for row in rows})
        for (table, method, env, n, _, metric), values in grouping(rows, variant).items()
        if table == 1 and metric == "accuracy"
    }


def table5_values(rows: Iterable[dict[str, Any]], n_labelled: int, variant: str = DEFAULT_VARIANT,
                  by_seed: bool = False) -> dict[tuple, Any]:
    """Table 5's values over seeds of one ``variant``, keyed by (method, env, n_unlabelled, metric)
    (with ``by_seed``, {seed: value} as :func:`aggregate_by_seed`).

    Table 5 holds BC and Prompt-DTLA's own rows, and takes VPT-BC and the LA policy from
    Tables 3 and 4 at L = ``n_labelled`` (``policies.table5_n_labelled``; paper: 20).
    """
    values: dict[tuple, list[float]] = {}
    grouping = aggregate_by_seed if by_seed else aggregate
    for (table, method, env, labelled, n_unlabelled, metric), seeds in grouping(rows, variant).items():
        if table in (3, 4, 5) and labelled in (None, n_labelled):
            values[(method, env, n_unlabelled, metric)] = seeds
    return values


# Table 5 at this N is what the README quotes and tables.md's bars hold to.
HEADLINE_N_UNLABELLED = 1000
# The results.csv metric of each prompt control.
PROMPT_CONTROLS = {"right": "final_return", "wrong": "final_return_wrong_prompt", "none": "final_return_no_prompt"}
# Prompt-DTLA's teacher-forced accuracies: of the transformer's codes, and of the actions they decode to.
TEACHER_FORCED = ("teacher_forced_code_accuracy", "teacher_forced_action_accuracy")
# headline.json is the pipeline's only DVC metric (dvc.yaml), so its keys are the metric columns of
# `dvc exp show`: few and short, so that a row fits a 200-column terminal (README, "Change a
# parameter and compare"). Short name -> results.csv name.
HEADLINE_ENVS = {"new": "GoToDoorNew", "random": "GoToDoorRandom"}
HEADLINE_METHODS = {"bc": "bc", "vpt_bc": "vpt_bc", "la_policy": "la_policy", "dtla": "prompt_dtla"}
HEADLINE_TABLE1 = {"lam": "lam_decoder", "idm": "vpt_idm"}


def headline_metrics(rows: list[dict[str, Any]], table5_n_labelled: int, n_unlabelled: int,
                     table1_n_labelled: int) -> dict[str, float | None]:
    """The numbers ``dvc exp show`` compares, of the default pipeline: means over seeds, 4 decimals,
    None where missing.

    - ``new/<method>``, ``random/<method>``: Table 5's final return at N = ``n_unlabelled`` (the
      grid's largest) on each env, for BC, VPT-BC, the LA policy and Prompt-DTLA (``dtla``);
    - ``new/dtla_wrong``, ``new/dtla_none``: Prompt-DTLA's final return on GoToDoorNew with a
      same-room wrong prompt and with none (the prompt controls);
    - ``table1/lam``, ``table1/idm``: Table 1's accuracy on GoToDoorRandom at n =
      ``table1_n_labelled`` (the smallest labelled subset).

    The keys are the same whatever has run, so that experiments line up column by column.
    """
    table5 = table5_values(rows, table5_n_labelled)
    means: dict[str, float | None] = {}
    for short_env, env in HEADLINE_ENVS.items():
        for short_method, method in HEADLINE_METHODS.items():
            means[f"{short_env}/{short_method}"] = mean_or_none(table5.get((method, env, n_unlabelled, "final_return")))
    for control in ("wrong", "none"):
        values = table5.get(("prompt_dtla", "GoToDoorNew", n_unlabelled, PROMPT_CONTROLS[control]))
        means[f"new/dtla_{control}"] = mean_or_none(values)
    for short_method, method in HEADLINE_TABLE1.items():
        accuracies = [row["value"] for row in rows if (row["variant"], row["table"], row["method"], row["env"],
                                                       row["n_labelled"], row["metric"]) == (
                          DEFAULT_VARIANT, 1, method, "GoToDoorRandom", table1_n_labelled, "accuracy")]
        # A draft's lacking seed (nan) leaves the mean out, as mean_or_none does for a cell.
        means[f"table1/{short_method}"] = None if any(map(math.isnan, accuracies)) else mean_or_none(accuracies)
    return {key: None if value is None else round(value, 4) for key, value in means.items()}
