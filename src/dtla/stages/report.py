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
The inputs must be complete (:func:`check_inputs`): from ``params.yaml`` the report knows every
metrics file, each file's seeds, the shift study's conditions and episodes; a file that is missing,
empty, not JSON, lacks what its reader takes, lacks an expected seed (or a seed's metric that the
file's other seeds have), a condition, or holds fewer episodes than ``prompt_shift.episodes``
stops the report before it writes anything, exit code 2, naming each file and what it lacks (a
partial copy, ``dvc repro -s report`` or a direct run cannot pass for the whole). ``--draft``
renders such a run anyway: ``tables.md`` opens with what is lacking, each cell short of an expected
seed says how many, and a claim whose arms lack a seed gets no verdict.
Every file is read for each seed of ``seeds`` and of ``claims.seeds`` that trains it (the
claims' seeds in every cell of Tables 1, 3 and 4 and Prompt-DTLA's claim cells:
:func:`dtla.training.outputs.table1_metrics_files`, :func:`~dtla.training.outputs.policy_metrics_files`),
so a cell holds every seed it has and each results.csv row names its seed; the two per-seed
figures show the seeds of ``seeds``.
Writes
- ``reports/results.csv`` (tidy: one row per seed, see :mod:`dtla.report.results`);
- ``reports/tables.md`` (the paper's claims at a glance, then each claim's table of settings with
  its paired interval over seeds at the level of its verdict and the verdict after Bonferroni's correction within its family
  (:mod:`dtla.report.claims`, :mod:`dtla.report.families`, :mod:`dtla.report.statistics`),
  then Tables 1-5 and the prompt controls, the paper's values beside ours, each bar met or not;
  Table 2 from ``params.yaml``) and ``reports/figures/claims.png`` (each claim's number to remember
  with its interval);
- ``reports/metrics/headline.json`` (the numbers ``dvc exp show`` compares);
- ``reports/figures/figure2.png`` (ours and the paper's Table 5) and our points
  ``reports/plots/figure2.csv`` (``dvc plots``);
- ``reports/figures/latent_actions.png`` and ``reports/figures/lam_curves.png``;
- ``reports/figures/destination_shares.png``: where the shift episodes went, per model, env and
  condition, with chance (a door at random) marked.
All are deterministic (no stage writes wall-clock);
``scripts/benchmark.py`` measures every stage for ``reports/benchmarks.md``.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

from dtla.atomic import write_json, write_text
from dtla.config import ClaimsConfig, Params, Paths, load_params
from dtla.report.claims import MARGIN_SCALES, scaled_margins
from dtla.report.families import claim_families, without_tuning_seed
from dtla.report.figures import (
    claims_figure, destination_share_rows, destination_shares_figure, figure2, figure2_series, lam_curves_figure,
    latent_actions_figure, series_csv,
)
from dtla.report.reading import reading_families
from dtla.report.reading_study import render_reading_study
from dtla.report.shift import render_shift, shift_families
from dtla.report.results import (
    COLUMNS, ENVS, ResultsError, code_purity, gather_results, headline_metrics, lacking_row, read_csv, read_metrics,
    table5_values, to_csv,
)
from dtla.report.tables import render_tables
from dtla.stages import run_stage
from dtla.training import outputs as out
from dtla.training.shift import CONDITIONS

RESULTS = Paths.reports / "results.csv"
TABLES = Paths.reports / "tables.md"
HEADLINE = Paths.metrics / "headline.json"
FIGURE2 = Paths.figures / "figure2.png"
CLAIMS_FIGURE = Paths.figures / "claims.png"
DESTINATIONS_FIGURE = Paths.figures / "destination_shares.png"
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
    """Each LAM's metrics file: every variant, every seed of both lists."""
    return [out.lam_metrics(seed, variant, each) for each in out.REPLICATES
            for variant in out.lam_variants(params) for seed in each.seeds(params)]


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
    the counts are of the LAM's codes on the held-out transitions, whatever the decoder's n)."""
    def path_of(seed: int, each: out.Replicates) -> Path:
        return out.table1_metrics("decoder", seed, min(out.table1_sizes(params)), variant, each)

    return {seed: metrics["code_action_counts"]
            for seed, metrics in _by_seed(params, path_of, "code_action_counts", replicates).items()}


def lam_statistics(params: Params) -> dict[str, dict[str, list[float]]]:
    """Per LAM variant (results.csv's name), each statistic of Table 1's LAM table over seeds: codes
    in use and reconstruction loss at the end of training, the purity of its codes on each env."""
    statistics = {}
    for variant in lam_variants(params):
        stats: dict[str, list[float]] = defaultdict(list)
        for metrics in _by_seed(params, lambda seed, each: out.lam_metrics(seed, variant, each), "final").values():
            for key in ("codes_in_use", "reconstruction_loss"):
                stats[key].append(metrics["final"][key])
        for counts in code_counts_by_seed(params, variant).values():
            for env, env_counts in counts.items():
                stats[f"purity/{env}"].append(code_purity(env_counts))
        statistics[variant.name] = dict(stats)
    return statistics


def shift_inputs(params: Params, draft: bool = False) -> tuple[dict, dict, dict, int]:
    """The ``prompt_shift*`` metrics of every scored model, the same models' policy-stage metrics
    (their standard controls), and the baselines' at the turned recipe's first N (None: missing,
    or not a stage of the grid, so that a stale file of another grid is never read). In a ``draft``,
    each model's metrics carry the seeds it should have (``"expected_seeds"``)."""
    results = set(expected_metrics_files(params))

    def read(path_of: Callable[[out.Replicates], Path], claims: bool, key: str) -> dict[str, Any] | None:
        """The seeds' file, with the claims' seeds' file of the same model (``claims``: the claims
        train it) merged in: one model's metrics over every seed it has."""
        lists = out.REPLICATES if claims else (out.BASE,)
        found = [read_metrics(path, key) for each in lists if (path := path_of(each)).is_file()]
        if not found:
            return None
        merged = dict(found[0])
        if draft:  # the seeds the model should have: a draft's claims on it give no verdict where some lack
            merged["expected_seeds"] = [seed for each in lists for seed in each.seeds(params)]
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


# --- Complete inputs, or a draft that says what is lacking -------------------------------------

class IncompleteInputs(ResultsError):
    """The report's inputs lack a file, a seed, a metric, a condition or episodes that params.yaml
    says the run has."""


@dataclass(frozen=True)
class ResultsFile:
    """A metrics file whose ``"results"`` rows the report reads, the seeds it must hold, and its
    ``group``: the same stage in every seed list and seed (a draft takes a lacking seed's rows'
    keys from the group's other files)."""

    path: Path
    seeds: tuple[int, ...]
    group: tuple


def results_files(params: Params) -> list[ResultsFile]:
    """:func:`expected_metrics_files` with their seeds (Table 1's: one seed a file; a policy stage's:
    its seed list), then the turned recipe's own policy metrics (its controls, read by the shift
    section, not rows of results.csv)."""
    table1 = [ResultsFile(out.table1_metrics(kind, seed, n, variant, each), (seed,), ("table1", kind, variant.name, n))
              for each in out.REPLICATES for kind, variant in out.table1_models(params)
              for seed in each.seeds(params) for n in out.table1_sizes(params)]
    policies = [ResultsFile(out.policy_metrics(stage, n, l, variant, each), tuple(each.seeds(params)),
                            ("policy", stage, n, l, variant.name))
                for each in out.REPLICATES for stage, n, l, variant in out.policy_grid(params, each)]
    listed = {file.path for file in table1 + policies}
    own = [ResultsFile(path, tuple(params.seeds), ("own", path)) for key in out.shift_grid(params)
           if (path := out.policy_metrics(*key)) not in listed]
    return table1 + policies + own


def _row_keys(rows: list[dict[str, Any]]) -> dict[int, set[tuple]]:
    """{seed: its rows' keys without the seed and value}."""
    keys: dict[int, set[tuple]] = defaultdict(set)
    for row in rows:
        keys[row.get("seed")].add(tuple((column, row.get(column)) for column in COLUMNS if column not in ("seed", "value")))
    return keys


def _results_shortfalls(files: list[ResultsFile]) -> tuple[list[str], list[dict[str, Any]]]:
    """What the results files lack (``"path: what"``), and a draft's placeholder rows
    (:func:`dtla.report.results.lacking_row`) for each expected seed's row that its group's other
    seeds have."""
    problems, by_file, templates = [], {}, defaultdict(set)
    for file in files:
        if not file.path.is_file():
            problems.append(f"{file.path}: missing (its seeds {', '.join(map(str, file.seeds))})")
            continue
        rows = read_metrics(file.path, "results")["results"]
        if not isinstance(rows, list):
            raise ResultsError(f"{file.path}: \"results\" is a {type(rows).__name__}, not a list of rows")
        by_file[file.path] = keys = _row_keys(rows)
        for seed in file.seeds:
            templates[file.group] |= keys.get(seed, set())
    placeholders = []
    for file in files:
        keys = by_file.get(file.path)
        for seed in file.seeds:
            absent = templates[file.group] - (keys or {}).get(seed, set())
            if file.group[0] != "own":  # the turned recipe's file is read by the shift section, not results.csv
                placeholders += [lacking_row({**dict(key), "seed": seed}) for key in sorted(absent, key=str)]
            if keys is None:
                continue
            if seed not in keys:
                problems.append(f"{file.path}: no rows of seed {seed}")
            elif absent:
                what = sorted({f"{dict(key)['metric']} on {dict(key)['env']}" for key in absent})
                problems.append(f"{file.path}: seed {seed} lacks {', '.join(what)}, which its other seeds have")
    return problems, placeholders


def _shift_shortfalls(params: Params) -> list[str]:
    """What the ``prompt_shift*`` files lack: a file, a seed of its list, an env's condition
    (:data:`dtla.training.shift.CONDITIONS`), or the episodes of ``prompt_shift.episodes`` (the file's
    ``"episodes"``, what its stage played per env and condition; a condition whose prompt pool is
    too small plays fewer, by the stage's rule, and says so in its own ``"episodes"``)."""
    problems, episodes = [], params.prompt_shift.episodes
    for key, each in _shift_files(params):
        path = out.shift_metrics(*key, each)
        if not path.is_file():
            problems.append(f"{path}: missing (its seeds {', '.join(map(str, each.seeds(params)))})")
            continue
        payload = read_metrics(path, "seeds")
        if payload.get("episodes") != episodes:
            problems.append(f"{path}: {payload.get('episodes')} episodes per env and condition, not "
                            f"prompt_shift.episodes = {episodes}")
        by_seed = payload["seeds"]
        for seed in each.seeds(params):
            if str(seed) not in by_seed:
                problems.append(f"{path}: no scores of seed {seed}")
                continue
            for env in ENVS:
                absent = [condition for condition in CONDITIONS if condition not in by_seed[str(seed)].get(env, {})]
                if absent:
                    problems.append(f"{path}: seed {seed} lacks {', '.join(absent)} on {env}")
    return problems


def check_inputs(params: Params) -> tuple[list[str], list[dict[str, Any]]]:
    """Every shortfall of the report's inputs against params.yaml (``"path: what"``, in the order of
    :func:`expected_inputs`), and a draft's placeholder rows for the results rows lacking."""
    problems, placeholders = _results_shortfalls(results_files(params))
    problems += [f"{path}: missing" for path in lam_metrics_files(params) if not path.is_file()]
    return problems + _shift_shortfalls(params), placeholders


def refuse(problems: Sequence[str]) -> None:
    """Stop the report on incomplete inputs, naming each file and what it lacks."""
    raise IncompleteInputs(f"the report's inputs are incomplete ({len(problems)} shortfall(s)); nothing was "
                           "written:\n  " + "\n  ".join(problems) + "\nrun the stages that write them (dvc repro), "
                           "or pass --draft to render a draft that says what is lacking")


def reading_inputs(params: Params, shift: dict, shift_policies: dict) -> dict[tuple[str, int], tuple[dict | None, dict | None]]:
    """The reading study's models (``outputs.reading_study_stages``, models of the shift grid) at each
    N: (policy metrics, prompt_shift metrics), as :func:`shift_inputs` read them (None: missing,
    only in a draft; the study's table says which)."""
    return {(stage, n): (shift_policies.get((stage, n)), shift.get((stage, n)))
            for stage in out.reading_study_stages(params) for n in params.prompt_dtla_reading.n_unlabelled}


@run_stage
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draft", action="store_true",
                        help="render from incomplete inputs: tables.md opens with what is lacking, cells short of "
                             "seeds say so, claims that lack a seed get no verdict")
    draft = parser.parse_args(sys.argv[1:]).draft
    params = load_params()
    # Every input is read and checked before anything is written, so an incomplete or malformed
    # input stops the report with the outputs of the last good run untouched.
    problems, placeholders = check_inputs(params)
    if problems and not draft:
        refuse(problems)
    rows, _ = gather_results(expected_metrics_files(params))
    shift, shift_policies, baselines, baseline_n = shift_inputs(params, draft)
    reading = reading_inputs(params, shift, shift_policies)
    lams = lam_statistics(params)
    # The per-seed figures show the seeds of seeds (one panel or curve each), the tables every seed.
    counts = {seed: by_env[FIGURE_ENV] for seed, by_env in code_counts_by_seed(params, replicates=(out.BASE,)).items()}
    curves = {seed: metrics["curves"] for seed, metrics in _by_seed(
        params, lambda seed, each: out.lam_metrics(seed, replicates=each), "curves", (out.BASE,)).items()}
    for problem in problems:
        print(f"warning (draft): {problem}", file=sys.stderr)
    write_text(RESULTS, to_csv(rows))
    # Everything below is rendered from results.csv as written, so the file is their one source (and,
    # in a draft, the placeholders of the rows it lacks).
    rows = read_csv(RESULTS.read_text()) + placeholders
    def families_at(rules: ClaimsConfig) -> list:
        at = params.model_copy(update={"claims": rules})
        by_seed = table5_values(rows, params.policies.table5_n_labelled, by_seed=True)
        return (claim_families(rows, at) + without_tuning_seed(rows, at) + shift_families(shift, shift_policies, rules)
                + reading_families(shift, shift_policies, by_seed, rules))

    # One list for the glance table, the details and the figure; again at other margins beside it.
    families = families_at(params.claims)
    sensitivity = {1.0: families, **{scale: families_at(scaled_margins(params.claims, scale))
                                     for scale in MARGIN_SCALES}}
    write_text(TABLES, render_tables(rows, params, problems, lams, families, sensitivity) + "\n"
               + render_shift(shift, shift_policies, baselines, baseline_n, params.prompt_shift.episodes)
               + "\n" + render_reading_study(reading))
    claims_figure(families, CLAIMS_FIGURE)
    destination_shares_figure(destination_share_rows(shift), DESTINATIONS_FIGURE)
    write_json(HEADLINE, headline_metrics(rows, params.policies.table5_n_labelled, max(params.policies.n_unlabelled),
                                          min(params.labelled.n_trajectories)))
    series = figure2_series(table5_values(rows, params.policies.table5_n_labelled))
    write_text(FIGURE2_POINTS, series_csv(series))
    figure2(series, FIGURE2)
    if counts:
        latent_actions_figure(counts, FIGURE_ENV, Paths.figures / "latent_actions.png")
    if curves:
        lam_curves_figure(curves, Paths.figures / "lam_curves.png")
    print(f"report{' (draft)' * draft}: {len(rows) - len(placeholders)} result rows ({len(problems)} shortfalls) -> {RESULTS}, {TABLES}, "
          f"{HEADLINE}, {FIGURE2}, {CLAIMS_FIGURE} ({len(families)} claims), {DESTINATIONS_FIGURE}, figures for {len(curves)} LAM seeds")


if __name__ == "__main__":
    main()
