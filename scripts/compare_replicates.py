"""Seed standard errors of a run whose seeds shared one expert and dataset, beside this one's.

Reads ``reports/results.csv`` at git revision ``--before`` (a committed single-dataset run) and
the working tree's (``--after``), and writes ``docs/replicates.md``: Table 5 at N = 1,000, each
method's mean ± standard error over seeds in both runs, and the claims whose verdict moved.
Both runs are read with this checkout's params (the same grid). The intervals of a run whose seeds
share one dataset leave out the variation a new draw of the data brings, so its standard errors are
expected to come out smaller than those of a run whose seeds each draw their own::

    python scripts/compare_replicates.py --before 40e289e
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dtla.config import Params, load_params
from dtla.report.families import claim_families
from dtla.report.results import ENVS, HEADLINE_N_UNLABELLED, TABLE5_METHODS, mean_and_standard_error, read_csv, table5_values
from dtla.report.tables import METHOD_LABELS

ROOT = Path(__file__).resolve().parents[1]

# The Table 5 quantities compared, in the order they are listed.
COMPARED_METRICS = ("final_return", "best_return")


@dataclass(frozen=True)
class SeedSpread:
    """One method's Table 5 value in one env before and after: (mean, standard error over seeds)."""

    method: str
    env: str
    metric: str
    before: tuple[float, float]
    after: tuple[float, float]
    seeds: int  # those both runs have

    @property
    def error_ratio(self) -> float:
        """After's standard error over before's (inf where before's is 0)."""
        return self.after[1] / self.before[1] if self.before[1] > 0 else float("inf")


@dataclass(frozen=True)
class MovedVerdict:
    family: str
    setting: str
    before: str
    after: str


def seed_spreads(before: list[dict[str, Any]], after: list[dict[str, Any]], n_labelled: int,
                 n_unlabelled: int) -> list[SeedSpread]:
    """Every Table 5 method, env and metric at N = ``n_unlabelled`` that both runs hold, over the seeds
    both hold: a standard error shrinks with the seeds, so more seeds after would pass for the design."""
    shared = {row["seed"] for row in before} & {row["seed"] for row in after}
    first, second = (table5_values([row for row in rows if row["seed"] in shared], n_labelled)
                     for rows in (before, after))
    spreads = []
    for metric in COMPARED_METRICS:
        for method in TABLE5_METHODS:
            for env in ENVS:
                key = (method, env, n_unlabelled, metric)
                if key in first and key in second:
                    spreads.append(SeedSpread(method, env, metric, mean_and_standard_error(first[key]),
                                              mean_and_standard_error(second[key]), len(first[key])))
    return spreads


def median_error_ratio(spreads: list[SeedSpread]) -> float:
    """The median over methods, envs and metrics of after's standard error over before's."""
    return statistics.median(spread.error_ratio for spread in spreads)


def _verdicts(rows: list[dict[str, Any]], params: Params) -> dict[tuple[str, tuple], tuple[str, str]]:
    """{(family key, setting): (family title, verdict)} of every claim the rows allow."""
    return {(family.key, claim.where): (family.title, claim.verdict)
            for family in claim_families(rows, params) for claim in family.claims}


def moved_verdicts(before: list[dict[str, Any]], after: list[dict[str, Any]],
                   params: Params) -> tuple[int, list[MovedVerdict]]:
    """How many claims both runs hold, and those whose verdict differs, in report order."""
    first, second = _verdicts(before, params), _verdicts(after, params)
    shared = [key for key in second if key in first]
    moved = [MovedVerdict(second[key][0], ", ".join(f"{name} = {value}" for name, value in key[1]),
                          first[key][1], second[key][1])
             for key in shared if first[key][1] != second[key][1]]
    return len(shared), moved


def _cell(mean_and_error: tuple[float, float]) -> str:
    mean, error = mean_and_error
    return f"{mean:.3f} ± {error:.3f}"


def render(before: list[dict[str, Any]], after: list[dict[str, Any]], params: Params,
           before_label: str, after_label: str, n_unlabelled: int) -> str:
    """The comparison as markdown: a table of seed means ± standard errors, then the moved verdicts."""
    n_labelled = params.policies.table5_n_labelled
    lines = [
        f"Table 5 at N = {n_unlabelled:,} (L = {n_labelled}), mean ± standard error over the seeds both runs have "
        "(their number in the last column; the claims' verdicts below read every seed).",
        f"Before: {before_label}. After: {after_label}.",
        "",
        "| Method | Env | Quantity | Before | After | SE after / before | Seeds |",
        "|---|---|---|---|---|---|---:|",
    ]
    spreads = seed_spreads(before, after, n_labelled, n_unlabelled)
    for spread in spreads:
        lines.append(f"| {METHOD_LABELS[spread.method]} | {spread.env} | {spread.metric.replace('_', ' ')} | "
                     f"{_cell(spread.before)} | {_cell(spread.after)} | {spread.error_ratio:.2f} | {spread.seeds} |")
    if spreads:
        lines += ["", f"Median standard-error ratio (after / before): {median_error_ratio(spreads):.2f}."]
    shared, moved = moved_verdicts(before, after, params)
    lines += ["", f"Verdicts that moved: {len(moved)} of the {shared} claims both runs hold."]
    if moved:
        lines += ["", "| Claim family | Setting | Before | After |", "|---|---|---|---|"]
        lines += [f"| {m.family} | {m.setting} | {m.before} | {m.after} |" for m in moved]
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--before", required=True, help="git revision whose reports/results.csv is the shared-dataset run")
    parser.add_argument("--after", type=Path, default=ROOT / "reports" / "results.csv")
    parser.add_argument("--output", type=Path, default=ROOT / "docs" / "replicates.md")
    args = parser.parse_args()

    shown = subprocess.run(["git", "show", f"{args.before}:reports/results.csv"], cwd=ROOT,
                           capture_output=True, text=True)
    if shown.returncode != 0:
        raise SystemExit(f"--before {args.before!r}: no reports/results.csv at that revision ({shown.stderr.strip()})")
    before, after = read_csv(shown.stdout), read_csv(args.after.read_text())
    params = load_params(ROOT / "params.yaml")
    body = render(
        before, after, params,
        before_label=f"the committed run at `{args.before}`, whose three seeds shared one PPO expert and one 10k dataset",
        after_label="the run `dvc.lock` records, each seed with its own expert and dataset",
        n_unlabelled=HEADLINE_N_UNLABELLED,
    )
    args.output.write_text(
        "# What making every seed a replicate changed\n\n"
        f"Written by `python scripts/compare_replicates.py --before {args.before}` from the two runs' "
        "`reports/results.csv`; `tests/test_readme.py` checks the After column against this checkout's.\n\n"
        + body
    )
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
