"""Stage ``report``: gather every result into ``reports/results.csv`` and render the tables and figures.

Reads only metrics files, never a model, and of those exactly the ones the current grid
(``params.yaml``) makes (:func:`expected_inputs`), so a stale file left in a folder by another
grid never leaks in:
- the ``"results"`` rows of every decoder and IDM of Table 1 (seeds x labelled sizes), with and
  without the egocentric prior (:func:`action_models`), and of every policy stage
  (:func:`dtla.training.outputs.policy_metrics_files`): :func:`expected_metrics_files`;
- each LAM's metrics (with the prior and each K of ``no_prior.lam_num_codes``), and its decoder's
  code x action counts at the smallest n (from that decoder's Table 1 file);
- the ``prompt_shift*`` metrics of every scored Prompt-DTLA model and the turned recipe's own
  policy metrics (its prompt controls; not rows of results.csv).
What a partial run leaves out, per kind:
- an expected file that is missing, of any kind above, is listed under "Missing results" at the
  top of ``tables.md``, warned about on stderr and counted in the summary line; its cells show —,
  and the LAM table, the figures and the shift rows are drawn from the seeds and models present.
  A partial run is a run in progress (``dvc repro`` of part of the DAG), so the report renders
  what there is and says what is not there, rather than refusing;
- a file that is there but lacks what its reader takes (``"results"``, ``"final"``, ``"curves"``,
  ``"code_action_counts"``, ``"seeds"``), or is not a JSON object, stops the report with a
  :class:`~dtla.report.results.ResultsError` naming the file: it is a defect of the stage that
  wrote it, and reading past it would drop its numbers without a word.
Every file is read for each seed of ``seeds`` and of ``claims.seeds`` that trains it (the
claims' seeds in the stages ``<stage>_claims``, at the claims' cells:
:func:`dtla.training.outputs.table1_metrics_files`, :func:`~dtla.training.outputs.policy_metrics_files`),
so a cell holds every seed it has and each results.csv row names its seed; the two per-seed
figures show the seeds of ``seeds``.
Writes
- ``reports/results.csv`` (tidy: one row per seed, see :mod:`dtla.report.results`);
- ``reports/tables.md`` (the paper's claims at a glance, then each claim's table of settings with
  its paired 95% interval over seeds and verdict after Holm's correction within its family
  (:mod:`dtla.report.claims`, :mod:`dtla.report.families`, :mod:`dtla.report.statistics`),
  then Tables 1-5 and the prompt controls, the paper's values beside ours, each bar met or not;
  Table 2 from ``params.yaml``) and ``reports/figures/claims.png`` (each claim's number to remember
  with its interval);
- ``reports/metrics/headline.json`` (the numbers ``dvc exp show`` compares);
- ``reports/figures/figure2.png`` (ours and the paper's Table 5) and our points
  ``reports/plots/figure2.csv`` (``dvc plots``);
- ``reports/figures/latent_actions.png`` and ``reports/figures/lam_curves.png``.
All are deterministic (no stage writes wall-clock);
``scripts/benchmark.py`` measures every stage for ``reports/benchmarks.md``.
"""

from __future__ import annotations

import sys
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable, Sequence

from dtla.atomic import write_json, write_text
from dtla.config import Params, Paths, load_params
from dtla.report.families import claim_families
from dtla.report.figures import (
    claims_figure, figure2, figure2_series, lam_curves_figure, latent_actions_figure, series_csv,
)
from dtla.report.reading import render_reading_study
from dtla.report.shift import render_shift, shift_families
from dtla.report.results import (
    code_purity, gather_results, headline_metrics, read_csv, read_metrics, table5_values, to_csv,
)
from dtla.report.tables import render_tables
from dtla.stages import run_stage
from dtla.training import outputs as out

RESULTS = Paths.reports / "results.csv"
TABLES = Paths.reports / "tables.md"
HEADLINE = Paths.metrics / "headline.json"
FIGURE2 = Paths.figures / "figure2.png"
CLAIMS_FIGURE = Paths.figures / "claims.png"
FIGURE2_POINTS = Paths.reports / "plots" / "figure2.csv"
FIGURE_ENV = "GoToDoorRandom"


def action_models(params: Params) -> list[tuple[str, out.Variant]]:
    """(kind, variant) of every action model of Table 1: the default decoder and IDM, then the
    decoder of each vanilla LAM (``no_prior.lam_num_codes``) and the plain IDM."""
    return out.table1_models(params)


def lam_variants(params: Params) -> list[out.Variant]:
    """The LAM with the prior, then the vanilla LAM at each K of ``no_prior.lam_num_codes``."""
    return out.lam_variants(params)


def expected_metrics_files(params: Params) -> list[Path]:
    """The metrics file of every stage of the current DAG whose ``"results"`` rows make results.csv:
    the grid's over ``seeds``, then the claims' cells over ``claims.seeds``."""
    return out.table1_metrics_files(params) + out.policy_metrics_files(params)


def lam_metrics_files(params: Params) -> list[Path]:
    """Each LAM's metrics file: every variant each seed list trains, every seed of the list."""
    return [out.lam_metrics(seed, variant, each) for each in out.REPLICATES
            for variant in out.lam_variants(params, each) for seed in each.seeds(params)]


def _shift_files(params: Params) -> list[tuple[tuple[str, int], out.Replicates]]:
    """(model, seed list) of every ``prompt_shift*`` metrics file of the current DAG."""
    return [(key, each) for key in out.shift_grid(params) for each in out.REPLICATES
            if key[1] in out.shift_n_unlabelled_of(params, key[0], each)]


def shift_metrics_files(params: Params) -> list[Path]:
    """The ``prompt_shift*`` metrics of every scored model and seed list, then the policy metrics of
    those models that no results row holds (the turned recipe's: its controls)."""
    results = set(expected_metrics_files(params))
    return ([out.shift_metrics(*key, each) for key, each in _shift_files(params)]
            + [path for key in out.shift_grid(params) if (path := out.policy_metrics(*key)) not in results])


def expected_inputs(params: Params) -> list[Path]:
    """Every metrics file the report reads, each once, in the order tables.md lists the missing:
    the results files, the LAMs', the shift study's."""
    return list(dict.fromkeys(expected_metrics_files(params) + lam_metrics_files(params)
                              + shift_metrics_files(params)))


def _by_seed(params: Params, path_of: Callable[[int, out.Replicates], Path], key: str,
             replicates: Sequence[out.Replicates] = out.REPLICATES) -> dict[int, dict[str, Any]]:
    """Each seed's metrics file of ``path_of(seed, its seed list)`` that exists, parsed and checked to
    hold ``key``: the seeds of every list in ``replicates`` (a missing file is in
    :func:`expected_inputs`, so tables.md lists it)."""
    return {seed: read_metrics(path, key) for each in replicates for seed in each.seeds(params)
            if (path := path_of(seed, each)).is_file()}


def code_counts_by_seed(params: Params, variant: out.Variant = out.DEFAULT,
                        replicates: Sequence[out.Replicates] = out.REPLICATES) -> dict[int, dict[str, dict[str, list[int]]]]:
    """Each seed's code x action counts per env, from its decoder with the fewest labels (same LAM;
    the counts are of the LAM's codes on the held-out transitions, whatever the decoder's n). A seed
    list that trains no decoder on ``variant``'s LAM has none."""
    def path_of(seed: int, each: out.Replicates) -> Path:
        n = min(out.table1_sizes(params, each))
        return out.table1_metrics("decoder", seed, n, variant, each)

    trained = [each for each in replicates if variant in out.lam_variants(params, each)]
    return {seed: metrics["code_action_counts"] for seed, metrics in _by_seed(params, path_of, "code_action_counts", trained).items()}


def lam_statistics(params: Params) -> dict[str, dict[str, list[float]]]:
    """Per LAM variant (results.csv's name), each statistic of Table 1's LAM table over seeds: codes
    in use and reconstruction loss at the end of training, the purity of its codes on each env."""
    statistics = {}
    for variant in lam_variants(params):
        stats: dict[str, list[float]] = defaultdict(list)
        trained = [each for each in out.REPLICATES if variant in out.lam_variants(params, each)]
        for metrics in _by_seed(params, lambda seed, each: out.lam_metrics(seed, variant, each), "final", trained).values():
            for key in ("codes_in_use", "reconstruction_loss"):
                stats[key].append(metrics["final"][key])
        for counts in code_counts_by_seed(params, variant).values():
            for env, env_counts in counts.items():
                stats[f"purity/{env}"].append(code_purity(env_counts))
        statistics[variant.name] = dict(stats)
    return statistics


def shift_inputs(params: Params) -> tuple[dict, dict, dict, int]:
    """The ``prompt_shift*`` metrics of every scored model, the same models' policy-stage metrics
    (their standard controls), and the baselines' at the turned recipe's first N (None: missing,
    or not a stage of the grid, so that a stale file of another grid is never read)."""
    results = set(expected_metrics_files(params))

    def read(path_of: Callable[[out.Replicates], Path], claims: bool, key: str) -> dict[str, Any] | None:
        """The seeds' file, with the claims' seeds' file of the same model (``claims``: the claims
        train it) merged in: one model's metrics over every seed it has."""
        found = [read_metrics(path, key) for each in (out.REPLICATES if claims else (out.BASE,))
                 if (path := path_of(each)).is_file()]
        if not found:
            return None
        merged = dict(found[0])
        for more in found[1:]:
            merged["seeds"] = {**merged["seeds"], **more["seeds"]}
            if "results" in merged:
                merged["results"] = merged["results"] + more["results"]
        return merged

    grid = out.shift_grid(params)
    n = params.prompt_dtla.turned_recipe_n_unlabelled[0]
    labelled = params.policies.table5_n_labelled
    claims_policies = {(stage, m, l, variant) for stage, m, l, variant in out.claims_policy_grid(params)}

    def policy(stage: str, m: int, l: int | None = None, in_grid_only: bool = False) -> dict[str, Any] | None:
        if in_grid_only and out.policy_metrics(stage, m, l) not in results:
            return None
        return read(lambda each: out.policy_metrics(stage, m, l, out.DEFAULT, each),
                    (stage, m, l, out.DEFAULT) in claims_policies, "results")

    baselines = {"bc": policy("bc", n, in_grid_only=True), "vpt_bc": policy("vpt_bc", n, labelled, True),
                 "la_policy": policy("la_policy", n, labelled, True)}
    return ({key: read(lambda each: out.shift_metrics(*key, each), key[1] in out.shift_n_unlabelled_of(
                params, key[0], out.CLAIMS), "seeds") for key in grid},
            {key: policy(*key) for key in grid}, baselines, n)


def reading_inputs(params: Params) -> dict[tuple[str, int], tuple[dict | None, dict | None]]:
    """The reading study's models (``outputs.reading_study_stages``) at each N: (policy metrics,
    prompt_shift metrics), None where a file is not there yet (the study's table says which)."""
    def read(path: Path, key: str) -> dict | None:
        return read_metrics(path, key) if path.is_file() else None

    return {(stage, n): (read(out.policy_metrics(stage, n), "results"), read(out.shift_metrics(stage, n), "seeds"))
            for stage in out.reading_study_stages(params) for n in params.prompt_dtla_reading.n_unlabelled}


@run_stage
def main() -> None:
    params = load_params()
    # Every input is read and checked before anything is written, so a malformed file stops the
    # report with the outputs of the last good run untouched.
    rows, _ = gather_results(expected_metrics_files(params))
    missing = [path for path in expected_inputs(params) if not path.is_file()]
    shift, shift_policies, baselines, baseline_n = shift_inputs(params)
    reading = reading_inputs(params)
    lams = lam_statistics(params)
    # The per-seed figures show the seeds of seeds (one panel or curve each), the tables every seed.
    counts = {seed: by_env[FIGURE_ENV] for seed, by_env in code_counts_by_seed(params, replicates=(out.BASE,)).items()}
    curves = {seed: metrics["curves"] for seed, metrics in _by_seed(
        params, lambda seed, each: out.lam_metrics(seed, replicates=each), "curves", (out.BASE,)).items()}
    for path in missing:
        print(f"warning: {path} is missing; its cells in {TABLES} show —", file=sys.stderr)
    write_text(RESULTS, to_csv(rows))
    # Everything below is rendered from results.csv as written, so the file is their one source.
    rows = read_csv(RESULTS.read_text())
    # One list for the glance table, the details and the figure.
    families = claim_families(rows, params) + shift_families(shift, shift_policies, params.claims)
    write_text(TABLES, render_tables(rows, params, missing, lams, families) + "\n"
               + render_shift(shift, shift_policies, baselines, baseline_n, params.prompt_shift.episodes)
               + "\n" + render_reading_study(reading))
    claims_figure(families, CLAIMS_FIGURE)
    write_json(HEADLINE, headline_metrics(rows, params.policies.table5_n_labelled, max(params.policies.n_unlabelled),
                                          min(params.labelled.n_trajectories)))
    series = figure2_series(table5_values(rows, params.policies.table5_n_labelled))
    write_text(FIGURE2_POINTS, series_csv(series))
    figure2(series, FIGURE2)
    if counts:
        latent_actions_figure(counts, FIGURE_ENV, Paths.figures / "latent_actions.png")
    if curves:
        lam_curves_figure(curves, Paths.figures / "lam_curves.png")
    print(f"report: {len(rows)} result rows ({len(missing)} expected files missing) -> {RESULTS}, {TABLES}, "
          f"{HEADLINE}, {FIGURE2}, {CLAIMS_FIGURE} ({len(families)} claims), figures for {len(curves)} LAM seeds")


if __name__ == "__main__":
    main()
