"""Stage ``report``: gather every result into ``reports/results.csv`` and render the tables and figures.

Reads only metrics files (``reports/metrics/**``: the ``"results"`` rows each stage writes,
the LAM's curves, the decoders' code x action counts), never a model. Writes
- ``reports/results.csv`` (tidy: one row per seed, see :mod:`dtla.report.results`);
- ``reports/tables.md`` (each paper table with the paper's values and a verdict);
- ``reports/figures/latent_actions.png`` and ``reports/figures/lam_curves.png``.
All are deterministic; the stages' wall-clock (``reports/timings/``) stays out of them, and
``scripts/benchmark.py`` measures every stage for ``reports/benchmarks.md``.
"""

from __future__ import annotations

import json
from dtla.atomic import write_text
from dtla.config import Paths, load_params
from dtla.report.figures import lam_curves_figure, latent_actions_figure
from dtla.report.results import gather_results, read_csv, to_csv
from dtla.report.tables import render_tables
from dtla.stages import run_stage
from dtla.stages import table1_outputs as out

RESULTS = Paths.reports / "results.csv"
TABLES = Paths.reports / "tables.md"
FIGURE_ENV = "GoToDoorRandom"
# The metrics folders whose "results" rows make results.csv (each is a dep in dvc.yaml).
RESULT_DIRS = (out.TABLE1_METRICS,)


def code_counts_by_seed(seeds: list[int]) -> dict[int, dict[str, list[int]]]:
    """Each seed's code x action counts, from its decoder with the fewest labels (same LAM)."""
    counts = {}
    for seed in seeds:
        files = sorted(out.TABLE1_METRICS.glob(f"decoder_seed{seed}_n*.json"))
        if files:
            counts[seed] = json.loads(files[0].read_text())["code_action_counts"][FIGURE_ENV]
    return counts


@run_stage
def main() -> None:
    params = load_params()
    rows = [row for directory in RESULT_DIRS for row in gather_results(directory)]
    write_text(RESULTS, to_csv(rows))
    # The tables are rendered from results.csv as written, so the file is their one source.
    write_text(TABLES, render_tables(read_csv(RESULTS.read_text())))
    counts = code_counts_by_seed(params.seeds)
    if counts:
        latent_actions_figure(counts, FIGURE_ENV, Paths.figures / "latent_actions.png")
    curves = {seed: json.loads(out.lam_metrics(seed).read_text())["curves"]
              for seed in params.seeds if out.lam_metrics(seed).is_file()}
    if curves:
        lam_curves_figure(curves, Paths.figures / "lam_curves.png")
    print(f"report: {len(rows)} result rows -> {RESULTS}, {TABLES}, figures for {len(curves)} LAM seeds")


if __name__ == "__main__":
    main()
