"""Stage ``report``: gather every result into ``reports/results.csv`` and render the tables and figures.

Reads only metrics files, never a model, and of those exactly the ones the current grid
(``params.yaml``) makes: every decoder and IDM of Table 1 (seeds x labelled sizes) and every
policy stage (:func:`dtla.stages.outputs.policy_metrics_files`), so a stale file left in a
folder by another grid never leaks in; an expected file that is missing is named in
``tables.md`` and warned about. Writes
- ``reports/results.csv`` (tidy: one row per seed, see :mod:`dtla.report.results`);
- ``reports/tables.md`` (Tables 1-5 and the prompt controls, the paper's values beside ours,
  each claim with its 95% interval over seeds and verdict (:mod:`dtla.report.claims`), each bar
  met or not; Table 2 from ``params.yaml``);
- ``reports/metrics/headline.json`` (the numbers ``dvc exp show`` compares);
- ``reports/figures/figure2.png`` (ours and the paper's Table 5) and our points
  ``reports/plots/figure2.csv`` (``dvc plots``);
- ``reports/figures/latent_actions.png`` and ``reports/figures/lam_curves.png``.
All are deterministic (no stage writes wall-clock);
``scripts/benchmark.py`` measures every stage for ``reports/benchmarks.md``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from dtla.atomic import write_json, write_text
from dtla.config import Params, Paths, load_params
from dtla.report.figures import figure2, figure2_series, lam_curves_figure, latent_actions_figure, series_csv
from dtla.report.results import gather_results, headline_metrics, read_csv, table5_values, to_csv
from dtla.report.tables import render_tables
from dtla.stages import run_stage
from dtla.stages import outputs as out

RESULTS = Paths.reports / "results.csv"
TABLES = Paths.reports / "tables.md"
HEADLINE = Paths.metrics / "headline.json"
FIGURE2 = Paths.figures / "figure2.png"
FIGURE2_POINTS = Paths.reports / "plots" / "figure2.csv"
FIGURE_ENV = "GoToDoorRandom"
ACTION_MODEL_KINDS = ("decoder", "idm")


def expected_metrics_files(params: Params) -> list[Path]:
    """The metrics file of every stage of the current DAG whose ``"results"`` rows make results.csv."""
    table1 = [out.table1_metrics(kind, seed, n) for kind in ACTION_MODEL_KINDS
              for seed in params.seeds for n in params.labelled.n_trajectories]
    return table1 + out.policy_metrics_files(params)


def code_counts_by_seed(params: Params) -> dict[int, dict[str, list[int]]]:
    """Each seed's code x action counts, from its decoder with the fewest labels (same LAM)."""
    counts = {}
    for seed in params.seeds:
        path = out.table1_metrics("decoder", seed, min(params.labelled.n_trajectories))
        if path.is_file():
            counts[seed] = json.loads(path.read_text())["code_action_counts"][FIGURE_ENV]
    return counts


@run_stage
def main() -> None:
    params = load_params()
    rows, missing = gather_results(expected_metrics_files(params))
    for path in missing:
        print(f"warning: {path} is missing; its cells in {TABLES} show —", file=sys.stderr)
    write_text(RESULTS, to_csv(rows))
    # Everything below is rendered from results.csv as written, so the file is their one source.
    rows = read_csv(RESULTS.read_text())
    write_text(TABLES, render_tables(rows, params, missing))
    write_json(HEADLINE, headline_metrics(rows, params.policies.table5_n_labelled, max(params.policies.n_unlabelled),
                                          min(params.labelled.n_trajectories)))
    series = figure2_series(table5_values(rows, params.policies.table5_n_labelled))
    write_text(FIGURE2_POINTS, series_csv(series))
    figure2(series, FIGURE2)
    counts = code_counts_by_seed(params)
    if counts:
        latent_actions_figure(counts, FIGURE_ENV, Paths.figures / "latent_actions.png")
    curves = {seed: json.loads(out.lam_metrics(seed).read_text())["curves"]
              for seed in params.seeds if out.lam_metrics(seed).is_file()}
    if curves:
        lam_curves_figure(curves, Paths.figures / "lam_curves.png")
    print(f"report: {len(rows)} result rows ({len(missing)} expected files missing) -> {RESULTS}, {TABLES}, "
          f"{HEADLINE}, {FIGURE2}, figures for {len(curves)} LAM seeds")


if __name__ == "__main__":
    main()
