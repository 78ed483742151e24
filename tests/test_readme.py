"""The README quotes no result by hand: each number it gives as a result of the default run is
read here from the file the DAG writes (``reports/metrics/*.json``, ``reports/results.csv``,
``reports/tables.md``) or the benchmark writes (``reports/metrics/benchmark.json``), and must be
the same (one source per number); so must each verdict it states.

The README marks each such block with an HTML comment naming its source file, so a reader of
the rendered page sees nothing, and a number that drifts from its file fails this test. The same
holds for the blocks that docs/deviations.md (the expert, the dataset, the shift study),
docs/performance.md (the benchmark), docs/pipeline.md (the params it quotes, the dataset's load
time) and docs/replicates.md (the verdicts that moved) quote. A number outside every marked block
is a param value, a fact of the paper or the code, or a one-off measurement that the text says
where it was made; a result of the run belongs in a block, or only in ``reports/``.
"""

from __future__ import annotations

import json
import re
from typing import NamedTuple

import yaml

from conftest import REPO_ROOT, load_script
from dtla.config import N_RANDOM_TASKS
from dtla.report import claims
from dtla.report.paper import PAPER_TABLE1, PAPER_TABLE5
from dtla.report.results import (
    HEADLINE_METHODS, HEADLINE_N_UNLABELLED, PROMPT_CONTROLS, TABLE5_METHODS, aggregate, mean_and_standard_error,
    mean_or_none, read_csv, table1_values, table5_values,
)
from dtla.report import shift
from dtla.report.shift import condition_values
from dtla.report.tables import METHOD_LABELS, table1_bar

README = (REPO_ROOT / "README.md").read_text()
DEVIATIONS = (REPO_ROOT / "docs" / "deviations.md").read_text()
PERFORMANCE = (REPO_ROOT / "docs" / "performance.md").read_text()
PIPELINE = (REPO_ROOT / "docs" / "pipeline.md").read_text()
REPLICATES = (REPO_ROOT / "docs" / "replicates.md").read_text()
PARAMS = yaml.safe_load((REPO_ROOT / "params.yaml").read_text())
METRICS = REPO_ROOT / "reports" / "metrics"
HEADLINE = json.loads((METRICS / "headline.json").read_text())
BENCHMARK = json.loads((METRICS / "benchmark.json").read_text())
RESULTS = read_csv((REPO_ROOT / "reports/results.csv").read_text())
TABLES = (REPO_ROOT / "reports/tables.md").read_text()
ENVS = ("GoToDoorRandom", "GoToDoorNew")
ROWS = {"BC": "bc", "VPT-BC (L = 20)": "vpt_bc", "LA policy (L = 20)": "la_policy", "Prompt-DTLA": "prompt_dtla",
        "Prompt-DTLA, paper's recipe": "prompt_dtla_paper"}


def block(source: str, document: str = README) -> str:
    """The document's lines after the marker ``<!-- from <source> -->``, up to the next blank line,
    marker or the document's end."""
    match = re.search(rf"<!-- from {re.escape(source)} -->\n(.*?)\n(?:\s*\n|\s*<!-- from |\Z)", document, re.DOTALL)
    assert match, f"no block marked <!-- from {source} -->"
    return match.group(1)


def words(source: str, document: str = README) -> str:
    """The block as one line (the documents wrap their sentences anywhere)."""
    return " ".join(block(source, document).split())


def two(value: float) -> str:
    return f"{value:.2f}"


TABLE5 = table5_values(RESULTS, yaml.safe_load((REPO_ROOT / "params.yaml").read_text())["policies"]["table5_n_labelled"])


def table5_mean(method: str, env: str, metric: str, n: int = HEADLINE_N_UNLABELLED) -> float:
    """Table 5's mean over seeds at N = ``n`` (1,000) from results.csv, as the report computes it.
    headline.json holds only the final returns of the four methods at N = 1,000 (the columns of
    `dvc exp show`), so the rest of the README's Table 5 numbers are read here; those it holds must agree."""
    value = round(mean_or_none(TABLE5.get((method, env, n, metric))), 4)
    short = {v: k for k, v in HEADLINE_METHODS.items()}.get(method)
    if metric == "final_return" and short and n == HEADLINE_N_UNLABELLED:
        assert HEADLINE[f"{'new' if env == 'GoToDoorNew' else 'random'}/{short}"] == value, (method, env)
    return value


def test_the_results_table_is_the_headline_metrics():
    lines = [line for line in block("reports/metrics/headline.json").splitlines() if line.strip().startswith("|")]
    rows = {cells[0]: cells[1:] for cells in ([c.strip() for c in line.strip().strip("|").split("|")]
                                              for line in lines[2:])}
    assert set(rows) == set(ROWS)
    for label, method in ROWS.items():
        random_cell, random_paper, new_cell, new_paper = rows[label]
        for env, cell in zip(ENVS, (random_cell, new_cell)):
            best, final = (table5_mean(method, env, metric) for metric in ("best_return", "final_return"))
            assert cell == f"{two(best)} / {two(final)}", (label, env)
        paper = PAPER_TABLE5[1000].get(method)
        assert (random_paper, new_paper) == ((two(paper[0][0]), two(paper[1][0])) if paper else ("", ""))


def test_the_prompt_controls_are_the_headline_metrics():
    text = block("reports/metrics/headline.json (prompts)")
    for method in ("prompt_dtla", "prompt_dtla_paper"):
        values = " / ".join(two(table5_mean(method, "GoToDoorNew", metric)) for metric in PROMPT_CONTROLS.values())
        assert values in text, method


def test_prompt_dtla_on_all_the_data_is_its_results():
    text = words("reports/results.csv (prompt_dtla, N = 10,000)")

    def mean(env: str, metric: str) -> str:
        return two(table5_mean("prompt_dtla", env, metric, n=10000))

    assert (f"GoToDoorNew {mean('GoToDoorNew', 'final_return')} "
            f"({mean('GoToDoorNew', 'final_fraction_of_optimal')} of the oracle's optimum") in text
    assert (f"same-room wrong prompt {mean('GoToDoorNew', 'final_return_wrong_prompt')}, "
            f"no prompt {mean('GoToDoorNew', 'final_return_no_prompt')}; on GoToDoorRandom "
            f"{mean('GoToDoorRandom', 'final_return')}") in text
    assert f"from {table5_mean('prompt_dtla', 'GoToDoorNew', 'final_return'):.2f} to " \
           f"{mean('GoToDoorNew', 'final_return')}" in text
    assert len(TABLE5[("prompt_dtla", "GoToDoorNew", 10000, "final_return")]) == 3  # "3 seeds"
    # Every task of the dataset, at the updates that N = 1,000 gets too (the budget's cap).
    from dtla.config import load_params

    params = load_params(REPO_ROOT / "params.yaml")
    tasks = N_RANDOM_TASKS - params.env.heldout_tasks
    assert tasks * params.dataset.trajectories_per_task == params.dataset.n_trajectories == 10000
    steps = params.prompt_dtla.steps_for(10000)
    assert steps == params.prompt_dtla.steps_for(HEADLINE_N_UNLABELLED)
    assert (f"Every task of the dataset ({tasks:,} x {params.dataset.trajectories_per_task}) at the same "
            f"{steps:,} updates as N = 1,000") in text


def test_the_sweep_example_is_the_benchmarks_capture():
    # scripts/benchmark.py writes reports/sweep_example.md (its provenance line, then the console
    # block) when it times the sweep point, and only then; docs/performance.md quotes the whole file
    # after its marker, and the output fits 200 columns. A run without the sweep point has no
    # capture, and nothing quotes one.
    path = REPO_ROOT / "reports/sweep_example.md"
    marker = "<!-- from reports/sweep_example.md -->\n"
    assert path.is_file() == (BENCHMARK["lam_sweep_wall_s"] is not None) == (marker in PERFORMANCE)
    if not path.is_file():
        assert "`python scripts/benchmark.py --sweep-in <clone>`" in README
        return
    capture = path.read_text()
    quoted = PERFORMANCE.split(marker, 1)[1]
    assert quoted.startswith(capture), "docs/performance.md's sweep example is not reports/sweep_example.md"
    block = capture.split("```console\n", 1)[1].split("```", 1)[0]
    assert max(map(len, block.splitlines())) <= 200
    for command in ("$ dvc exp show --only-changed --drop '^(data|reports)/'", "$ dvc metrics diff", "$ dvc params diff"):
        assert command in block and command.removeprefix("$ ") in README, command


def test_the_readmes_sweep_times_are_the_benchmarks_for_its_commands():
    # The quick look and the full sweep point: the commands the README gives are the ones the
    # benchmark timed, and their minutes are its; a run without them says they are not timed.
    text = words("reports/metrics/benchmark.json (sweeps)")
    if BENCHMARK["lam_sweep_wall_s"] is None:
        assert "not timed" in text
        return
    sweep, look = BENCHMARK["sweep"], BENCHMARK["quick_look"]
    for command, seconds in ((look["command"], look["wall_s"]), (f"dvc exp run -S {sweep['params']}", sweep["wall_s"])):
        assert f"`{command}`" in text and f"**{seconds / 60:.0f} minutes**" in text, command
    assert look["command"] in README.split("<!-- from reports/metrics/benchmark.json (sweeps) -->")[0]
    # docs/performance.md: the same stages' time in the full run beside the sweep's, and the
    # reading study's share of it (what the earlier estimate left out).
    text = words("reports/metrics/benchmark.json (sweeps)", PERFORMANCE)
    stages = {stage["name"]: stage["wall_s"] for stage in BENCHMARK["repro"]["stages"]}
    in_full_run = sum(stages[name] for name in sweep["stages_run"]) / 60
    reading = sum(stages[name] for name in sweep["stages_run"] if "reading" in name) / 60
    assert f"ran {len(sweep['stages_run'])} stages" in text and f"ran {len(look['stages_run'])} stages" in text
    assert f"the same stages took {in_full_run:.1f} minutes in the full run" in text
    assert f"reading study's eight stages ({reading:.1f} minutes" in text
    assert sum("reading" in name for name in sweep["stages_run"]) == 8
    assert set(look["stages_run"]) == set(sweep["stages_run"]) - {"validate_params"}  # "the same on seeds 0-2 but"


def test_the_wall_clock_lines_are_the_benchmark():
    text = block("reports/metrics/benchmark.json", PERFORMANCE)
    assert f"**{BENCHMARK['dvc_repro_wall_s'] / 60:.1f} minutes**" in text
    assert f"mean busy cores {BENCHMARK['mean_busy_cores']:.2f}" in text
    if BENCHMARK["lam_sweep_wall_s"] is None:  # a run with --no-sweep says so
        assert "The sweep point `dvc exp run -S lam.num_codes=30` was not timed in this run" in text
    else:
        assert f"**{BENCHMARK['lam_sweep_wall_s'] / 60:.1f} minutes**" in text
        assert f"**{BENCHMARK['lam_quick_look_wall_s'] / 60:.1f} minutes**" in text
    names = [stage["name"] for stage in BENCHMARK["repro"]["stages"]]
    no_prior = sum("no_prior" in name for name in names)
    assert f"({len(names)} stages: {len(names) - no_prior} of the default pipeline, {no_prior} without the prior)" \
        in " ".join(text.split())
    assert f"{BENCHMARK['prompt_dtla_update_core_ms']:.1f} core-ms" in text


def test_the_update_breakdown_quoted_is_the_benchmark():
    text = words("reports/metrics/benchmark.json (update)", PERFORMANCE)
    by_code = {label.split()[0]: times for label, times in BENCHMARK["update_breakdown_ms"].items()}
    before, after = by_code["before"]["total"], by_code["after"]["total"]
    assert f"from {before:.1f} to {after:.1f} ms" in text
    parts = {name: ms for name, ms in by_code["after"].items() if name != "total" and not name.startswith("forward:")}
    forward = {name: ms for name, ms in by_code["after"].items() if name.startswith("forward:")}
    assert max(parts, key=parts.get) == "backward" and max(forward, key=forward.get) == "forward: attention"
    assert "The backward is its largest part, and the attention the forward's" in text
    # "evaluation is a small part of a stage": a seed's checkpoint evaluations and its final one take
    # under a tenth of its updates' time at the measured update.
    evaluation = BENCHMARK["evaluation_breakdown_s"]
    evaluations = (PARAMS["policies"]["eval_checkpoints"] * evaluation["checkpoint evaluation (s)"]
                   + evaluation["final evaluation (s)"])
    steps = next(stage["training_steps"] for stage in BENCHMARK["repro"]["stages"] if stage["name"] == "prompt_dtla@1000")
    assert evaluations < 0.1 * steps / len(SEEDS) * after / 1000 and "evaluation is a small part of a stage" in text


def test_the_stage_shares_quoted_are_the_benchmark():
    text = words("reports/metrics/benchmark.json (stages)", PERFORMANCE)
    stages = BENCHMARK["repro"]["stages"]
    prompt_dtla = [stage for stage in stages if stage["name"].startswith("prompt_dtla")]
    share = sum(stage["wall_s"] for stage in prompt_dtla) / sum(stage["wall_s"] for stage in stages)
    number = {11: "eleven", 12: "twelve", 13: "thirteen", 14: "fourteen", 15: "fifteen", 16: "sixteen"}
    assert f"The {number.get(len(prompt_dtla), len(prompt_dtla))} Prompt-DTLA stages" in text
    assert f"take {100 * share:.0f}% of the stages' sum" in text
    # The peaks quoted are the benchmark's, whatever the machine (no bound pinned).
    peak = max(stages, key=lambda stage: stage["peak_rss_mib"])
    assert f"the largest peak of resident memory is {peak['peak_rss_mib'] / 1024:.2f} GiB" in text
    assert ("_claims" in peak["name"]) == ("(a claims' stage:" in text)
    others = [stage for stage in stages if "_claims" not in stage["name"]]
    assert f"and of the other stages {max(stage['peak_rss_mib'] for stage in others) / 1024:.2f} GiB" in text


def test_the_claims_stages_cost_quoted_is_the_benchmark():
    text = words("reports/metrics/benchmark.json (claims)", PERFORMANCE)
    stages = {stage["name"]: stage["wall_s"] / 60 for stage in BENCHMARK["repro"]["stages"]}
    claims = sum(minutes for name, minutes in stages.items() if "_claims" in name)
    others = sum(minutes for name, minutes in stages.items() if "_claims" not in name)
    count = sum("_claims" in name for name in stages)
    assert (f"In the benchmark the {count} stages took {claims:.1f} of its {BENCHMARK['dvc_repro_wall_s'] / 60:.1f} "
            f"minutes ({100 * claims / (claims + others):.0f}%), the other {len(stages) - count} stages {others:.1f}") in text
    # The claims' seeds of the expert, data, LAM and baselines train in the stages of `seeds` (one stage
    # per cell), so the only `_claims` stages left are the Prompt-DTLA twins; the largest is named.
    largest = max((name for name in stages if "_claims" in name), key=stages.get)
    assert f"largest is `{largest}` ({stages[largest]:.1f} minutes)" in text


def test_the_params_that_docs_pipeline_quotes_are_params_yaml():
    stages = words("params.yaml", PIPELINE)
    dataset, policies = PARAMS["dataset"], PARAMS["policies"]
    assert (f"{dataset['n_trajectories']:,} trajectories of that seed's expert on training tasks "
            f"({dataset['trajectories_per_task']} per task)") in stages
    assert (f"{policies['eval_checkpoints']} checkpoints x {policies['eval_episodes']} episodes per env, "
            f"the final one on {policies['final_eval_episodes']}") in stages
    assert f"keeps its {policies['eval_checkpoints']} evaluation checkpoints" in stages
    assert f"over {PARAMS['prompt_dtla']['stitched_trajectories']} stitched latent-labelled trajectories" in stages
    papers, genies = PARAMS["no_prior"]["lam_num_codes"]
    assert f"({papers}, the paper's; {genies} = \\|A\\|, Genie's)" in stages
    assert f"`prompt_dtla_paper@{PARAMS['prompt_dtla']['paper_recipe_n_unlabelled'][0]}`" in stages
    from dtla.envs import all_tasks

    env = words("params.yaml (env)", PIPELINE)
    heldout = PARAMS["env"]["heldout_tasks"]
    assert (f"GoToDoorRandom's {N_RANDOM_TASKS:,} tasks are split by a seeded permutation into "
            f"{N_RANDOM_TASKS - heldout:,} training tasks and {heldout} held-out tasks") in env
    assert f"GoToDoorNew's {len(all_tasks('GoToDoorNew'))} tasks" in env
    max_steps = PARAMS["env"]["max_steps"]
    assert f"reward `1 - 0.9 t / {max_steps}`, truncation at {max_steps} steps" in env
    assert N_RANDOM_TASKS == len(all_tasks("GoToDoorRandom"))


def test_the_paper_budgets_quoted_are_params_paper_yaml():
    text = words("params-paper.yaml")
    paper = yaml.safe_load((REPO_ROOT / "params-paper.yaml").read_text())

    def thousands(steps: int) -> str:
        assert steps % 1000 == 0, steps
        return f"{steps // 1000}k"

    budgets = (f"{thousands(paper['lam']['train_steps'])} LAM, {thousands(paper['labelled']['max_steps'])} decoder, "
               f"{thousands(paper['policy_mlp']['train_steps'])} policy and "
               f"{thousands(paper['prompt_dtla']['train_steps'])} transformer updates, "
               f"{paper['policies']['eval_checkpoints']} evaluations x {paper['policies']['eval_episodes']} rollouts")
    assert budgets in text


def test_the_dataset_load_time_is_the_benchmark():
    text = words("reports/metrics/benchmark.json (dataset load)", PIPELINE)
    assert f"load in {BENCHMARK['throughput']['dataset_load_s']:.3f} s" in text


SEEDS = PARAMS["seeds"]
# Table 5 over seeds only (the replicates page compares the seeds both of its runs have).
SEEDS_TABLE5 = table5_values([row for row in RESULTS if row["seed"] in SEEDS], PARAMS["policies"]["table5_n_labelled"])


def per_seed(values: list[float]) -> str:
    """Three decimals per seed, in seed order, as the deviations page lists them."""
    return " / ".join(f"{value:.3f}" for value in values)


def test_the_expert_lines_are_its_metrics():
    expert = json.loads((METRICS / "expert.json").read_text())
    assert sorted(expert) == sorted(f"seed_{seed}" for seed in SEEDS)  # one expert per seed
    text = words("reports/metrics/expert.json", DEVIATIONS)
    assert {expert[f"seed_{s}"][env]["episodes"] for s in SEEDS for env in ENVS} == {200} and "200 episodes" in text
    (success,) = {f"{expert[f'seed_{s}'][env]['success_rate']:.3f}" for s in SEEDS for env in ENVS}
    assert f"success {success} for every seed on both envs" in text
    seeds = " / ".join(str(seed) for seed in SEEDS)
    for env in ENVS:
        fractions = per_seed([expert[f"seed_{s}"][env]["fraction_of_optimal"] for s in SEEDS])
        assert f"{fractions} ({env}, seeds {seeds}) of the BFS optimum" in text


def test_the_dataset_lines_are_its_metrics():
    dataset = json.loads((METRICS / "dataset.json").read_text())
    assert sorted(dataset) == sorted(f"seed_{seed}" for seed in SEEDS)  # one dataset per seed
    trains = [dataset[f"seed_{s}"]["train"] for s in SEEDS]
    text = words("reports/metrics/dataset.json", DEVIATIONS)
    ((trajectories, tasks),) = {(train["trajectories"], train["tasks"]) for train in trains}
    assert f"{trajectories:,} trajectories on {tasks:,} training tasks per seed" in text
    lengths = " / ".join(f"{train['mean_length']:.2f}" for train in trains)
    fractions = per_seed([train["mean_fraction_of_optimal"] for train in trains])
    assert f"mean length {lengths}, {fractions} of optimal" in text
    assert all(train["success_rate"] == 1.0 for train in trains) and "every one a success" in text
    prompts = {(dataset[f"seed_{s}"][f"prompts_{env}"]["tasks"], dataset[f"seed_{s}"][f"prompts_{env}"]["trajectories"])
               for s in SEEDS for env in ENVS}
    random_tasks = dataset[f"seed_{SEEDS[0]}"]["prompts_GoToDoorRandom"]["tasks"]
    new_tasks = dataset[f"seed_{SEEDS[0]}"]["prompts_GoToDoorNew"]["tasks"]
    (per_task,) = {count / task_count for task_count, count in prompts}
    assert (f"the {random_tasks} held-out GoToDoorRandom tasks and all {new_tasks} GoToDoorNew tasks "
            f"({per_task:.0f} each, per seed)") in text


def test_the_table1_line_is_results_csv():
    text = words("reports/results.csv (table 1)")
    values = {(method, env, n): seeds for (table, method, env, n, _, metric), seeds in aggregate(RESULTS).items()
              if table == 1}
    ns = sorted({n for _, _, n in values})
    assert {env for _, env, _ in values} == set(ENVS)
    means = {key: sum(v) / len(v) for key, v in values.items()}

    def span(env: str) -> str:
        decoded = sorted(f"{value:.3f}" for (method, e, _), value in means.items() if method == "lam_decoder" and e == env)
        return decoded[0] if decoded[0] == decoded[-1] else f"{decoded[0]}-{decoded[-1]}"

    assert (f"decodes {span('GoToDoorRandom')} (GoToDoorRandom) and {span('GoToDoorNew')} (GoToDoorNew) of "
            f"held-out true actions over n in {{{', '.join(map(str, ns))}}}") in text
    # "At or above the paper's values at every n to two decimals" is Table 1's bar, met on both envs.
    paper = [by_method["lam_decoder"][0] for by_method in PAPER_TABLE1.values()]
    met = all(table1_bar(table1_values(RESULTS), env) == ["Bar (decoder ≥ the paper's value to two decimals at every n): "
                                                          "met."] for env in ENVS)
    assert (f"at or above the paper's {min(paper):.2f}-{max(paper):.2f} at every n to two decimals" in text) == met
    # The IDM's mean is the decoder's to within the gap quoted, at every env and n.
    gap = max(abs(means[("vpt_idm", env, n)] - means[("lam_decoder", env, n)]) for _, env, n in values)
    assert f"comes within {gap:.3f} of it at every n" in text
    # "on most seeds to the last digit": over every (env, n), the seeds whose two accuracies are equal.
    settings = {(env, n) for _, env, n in values}
    same = sum(a == b for env, n in settings for a, b in zip(values[("vpt_idm", env, n)], values[("lam_decoder", env, n)]))
    assert same > len(settings) * len(SEEDS) / 2 and "on most seeds to the last digit" in text
    codes = [json.loads(path.read_text())["final"]["codes_in_use"] for path in sorted((METRICS / "lam").glob("seed_*.json"))]
    num_codes = yaml.safe_load((REPO_ROOT / "params.yaml").read_text())["lam"]["num_codes"]
    assert f"Each LAM uses {min(codes)}-{max(codes)} of its {num_codes} codes" in text


def test_the_idm_label_accuracy_quoted_is_the_policies_metrics():
    def label_accuracies(pattern: str) -> list[float]:
        values = [seed["idm_label_accuracy"] for path in sorted((METRICS / "policies").glob(pattern))
                  for seed in json.loads(path.read_text())["seeds"].values()]
        assert values, pattern
        return values

    text = words("reports/metrics/policies (idm_label_accuracy)")
    accuracies = label_accuracies("vpt_bc_l*_n*.json")
    assert f"labels the subsets {100 * min(accuracies):.1f}-{100 * max(accuracies):.0f}% right" in text
    plain = label_accuracies("vpt_bc_no_prior_l*_n*.json")
    assert f"the plain IDM's labels are {100 * min(plain):.0f}-{100 * max(plain):.0f}% right" in text
    # The LA policy against VPT-BC on GoToDoorRandom, both L and checkpoints: within 0.05 ("about") at
    # N <= 100, more than 0.05 below at N >= 500; whether at N = 1,000 its lowest seed is under half its highest.
    values = aggregate(RESULTS)
    below: dict[int, list[float]] = {500: [], 1000: []}
    wanders: list[bool] = []
    for (table, method, env, l, n, metric), la in values.items():
        if (table, method, env) != (4, "la_policy", "GoToDoorRandom") or metric not in ("best_return", "final_return"):
            continue
        gap = sum(la) / len(la) - mean_or_none(values[(3, "vpt_bc", env, l, n, metric)])
        if n <= 100:
            assert abs(gap) <= 0.05, (l, n, metric, gap)
        else:
            below[n].append(-gap)
        if n == HEADLINE_N_UNLABELLED:
            wanders.append(min(la) < max(la) / 2)
    spans = {n: f"{min(gaps):.2f}-{max(gaps):.2f}" for n, gaps in below.items()}
    quoted = f"VPT-BC's at N <= 100, {spans[500]} below it at N = 500 and {spans[1000]} below at N = 1,000 on GoToDoorRandom"
    assert quoted in text
    # "some of its seeds wander" (the lowest seed under half the highest) only where every L and checkpoint has it.
    assert (f"{quoted}, where some of its seeds wander" in text) == all(wanders)
    assert f"at {table1_span('lam_decoder', 'no_prior_k60')} (Table 1)" in text


def table1_span(method: str, variant: str, env: str = "GoToDoorRandom") -> str:
    """``lo-hi`` of Table 1's means over n (one value if they agree to 3 decimals)."""
    means = [f"{sum(v) / len(v):.3f}" for (table, m, e, _, _, _), v in aggregate(RESULTS, variant).items()
             if (table, m, e) == (1, method, env)]
    assert means, (method, variant)
    low, high = min(means), max(means)
    return low if low == high else f"{low}-{high}"


def test_the_no_prior_table1_line_is_results_csv():
    text = words("reports/results.csv (table 1, no prior)")
    assert f"plain VPT IDM decodes {table1_span('vpt_idm', 'no_prior')} of GoToDoorRandom's held-out actions" in text
    assert (f"vanilla LAM + decoder {table1_span('lam_decoder', 'no_prior_k60')} at K = 60 and "
            f"{table1_span('lam_decoder', 'no_prior_k6')} at K = 6") in text
    for k in (60, 6):
        codes = [json.loads(path.read_text())["final"]["codes_in_use"]
                 for path in sorted((METRICS / "lam_no_prior" / f"k{k}").glob("seed_*.json"))]
        assert len(codes) == 3 and f"{min(codes)}-{max(codes)} of {k}" in text, (k, codes)
    paper = [by_method["vpt_idm"][0] for by_method in PAPER_TABLE1.values()]
    assert f"(the paper's VPT: {min(paper):.2f}-{max(paper):.2f})" in text


def test_the_no_prior_prompt_dtla_line_is_results_csv():
    text = words("reports/results.csv (table 5, no prior)")
    n_labelled = yaml.safe_load((REPO_ROOT / "params.yaml").read_text())["policies"]["table5_n_labelled"]
    vanilla = table5_values(RESULTS, n_labelled, "no_prior_k60")

    def mean(method: str, metric: str) -> str:
        return two(round(mean_or_none(vanilla[(method, "GoToDoorNew", HEADLINE_N_UNLABELLED, metric)]), 4))

    assert (f"scores {mean('prompt_dtla', 'final_return')} on GoToDoorNew at N = 1,000 with our recipe and "
            f"{mean('prompt_dtla_paper', 'final_return')} with the paper's") in text
    assert (f"against {two(table5_mean('prompt_dtla', 'GoToDoorNew', 'final_return'))} and "
            f"{two(table5_mean('prompt_dtla_paper', 'GoToDoorNew', 'final_return'))} on the LAM with the prior") in text
    assert f"predicts the vanilla LAM's code on {mean('prompt_dtla', 'teacher_forced_code_accuracy')}" in text
    assert f"true action on only {mean('prompt_dtla', 'teacher_forced_action_accuracy')}" in text
    decoder = [row["value"] for row in RESULTS if (row["table"], row["method"], row["variant"], row["env"],
                                                   row["n_labelled"]) == (1, "lam_decoder", "no_prior_k60",
                                                                          "GoToDoorNew", n_labelled)]
    assert f"as it does the LAM's own codes ({two(sum(decoder) / len(decoder))}, Table 1 at L = {n_labelled})" in text
    # "One wrong action in three, over a 7-step episode": 1 - the action accuracy, and the expert's
    # mean trajectory length (every seed's dataset) to the nearest step.
    accuracy = mean_or_none(vanilla[("prompt_dtla", "GoToDoorNew", HEADLINE_N_UNLABELLED, "teacher_forced_action_accuracy")])
    assert round(1 / (1 - accuracy)) == 3
    dataset = json.loads((METRICS / "dataset.json").read_text())
    assert {round(dataset[f"seed_{s}"]["train"]["mean_length"]) for s in SEEDS} == {7}
    assert "One wrong action in three, over a 7-step episode" in text


VERDICT = re.compile(r"\*\*(reproduces|contradicted|no difference that matters|not resolved)\*\*")


class ClaimRow(NamedTuple):
    family: str  # the key of its family (the anchor above its table)
    wording: str
    where: dict[str, str]
    estimate: float
    interval: tuple[float, float] | None  # None: no interval
    verdict: str
    seeds: int  # the seeds the contrast rests on


def claim_table_rows() -> list[ClaimRow]:
    """Every row of tables.md's claim tables: each under a heading ``### Claim: <wording>`` below its
    family's anchor, its columns the setting's (and, for a claim of several contrasts, the one that
    binds), then the quantity, its interval, its seeds, the verdict after the family's correction and the
    seeds needed (each checked: an interval, a seed count, one of the four verdicts, and a number of
    seeds exactly where not resolved)."""
    def number(text: str) -> float:
        return float(text.rstrip("×"))

    found, family, wording, header = [], None, None, None
    for line in TABLES.splitlines():
        if anchor := re.fullmatch(r'<a id="([a-z0-9-]+)"></a>', line):
            family = anchor.group(1)
        elif line.startswith("#"):
            wording, header = (line.removeprefix("### Claim: "), None) if line.startswith("### Claim: ") else (None, None)
        elif wording and line.startswith("| "):
            cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
            if header is None:
                header = cells
                continue
            column = {name: i for i, name in enumerate(header)}
            # The interval's column ("95% CI", or "CI at the verdict's level" with its level), the verdict's
            # ("verdict (Holm)" or "verdict (Bonferroni)"): the report's words for its correction.
            ci = next(i for i, name in enumerate(header) if name.endswith("CI") or name.startswith("CI "))
            verdict = cells[next(i for i, name in enumerate(header) if name.startswith("verdict"))]
            needed = cells[column["seeds needed (80% power)"]]
            match = VERDICT.fullmatch(verdict)
            interval_cell = re.sub(r"^[\d.]+%( / [\d.]+% one-sided)? ", "", cells[ci])
            assert match and re.fullmatch(r"\[.*\].*|no interval \(.*\)", interval_cell), line
            assert re.fullmatch(r"\d+( .*)?", cells[column["seeds"]]), line
            assert bool(needed) == (match.group(1) == "not resolved"), line
            bounds = re.match(r"\[(\S+), (\S+)\]", interval_cell)
            interval = (number(bounds.group(1)), number(bounds.group(2))) if bounds else None
            where = {name.replace("against (shown)", "against (binding)"): cell
                     for name, cell in zip(header[:ci - 1], cells)}
            found.append(ClaimRow(family, wording, where, number(cells[ci - 1]), interval, match.group(1),
                                  int(cells[column["seeds"]].split()[0])))
    return found


def claim_rows() -> list[tuple[str, dict[str, str], str]]:
    """(claim wording, setting, verdict) of every row of :func:`claim_table_rows`."""
    return [(row.wording, row.where, row.verdict) for row in claim_table_rows()]


def claim_verdicts(topic: str, **setting: str) -> list[str]:
    """The verdicts of the claim rows whose wording holds ``topic`` and whose setting has ``setting``."""
    verdicts = [verdict for wording, where, verdict in claim_rows()
                if topic in wording and all(where.get(name) == value for name, value in setting.items())]
    assert verdicts, (topic, setting)
    return verdicts


def test_every_claim_of_tables_md_is_a_table_row_with_an_interval_and_a_verdict():
    assert "- Claim (" not in TABLES and "Claim (" not in TABLES  # no claim sentence left
    # The glance table links each family's detail table and counts its rows.
    counted = [int(n) for n in re.findall(r"\[(\d+) settings?\]\(#[a-z0-9-]+\)", TABLES)]
    assert counted and sum(counted) == len(claim_rows())


def test_the_verdict_counts_quoted_are_those_of_tables_md():
    verdicts = [verdict for _, _, verdict in claim_rows()]
    counts = {name: sum(verdict == name for verdict in verdicts)
              for name in ("reproduces", "contradicted", "no difference that matters", "not resolved")}
    assert sum(counts.values()) == len(verdicts)
    decided = len(verdicts) - counts["not resolved"]
    assert (f"Of its {len(verdicts)} claim settings, {decided} are decided after the correction within each claim's "
            f"family ({counts['reproduces']} reproduce, {counts['contradicted']} contradicted, "
            f"{counts['no difference that matters']} no difference that matters) and {counts['not resolved']} "
            "are not resolved") in words("reports/tables.md (glance)")


def family_rows(key: str) -> list[ClaimRow]:
    """The claim rows of the family whose detail table has the anchor ``key``."""
    rows = [row for row in claim_table_rows() if row.family == key]
    assert rows, key
    return rows


def decided(rows: list[ClaimRow]) -> set[str]:
    return {row.verdict for row in rows} - {"not resolved"}


def n_span(values: set[str]) -> str:
    ordered = sorted(values, key=float)
    return ordered[0] if len(ordered) == 1 else f"{ordered[0]}-{ordered[-1]}"


def test_the_verdicts_quoted_are_those_of_tables_md():
    # Each verdict sentence of the README is what the claim tables give, whatever they give: a sentence
    # that no longer holds must go (or change), and one the files support must be the files' words.
    table1 = words("reports/results.csv (table 1)")
    fair = family_rows("insight-1-fair-prior")
    assert ("Insight #1 shows no difference that matters under a fair baseline" in table1) == (
        {row.verdict for row in fair} == {"no difference that matters"})
    margin = PARAMS["claims"]["margin_accuracy"]
    inside = all(row.interval and -margin < row.interval[0] and row.interval[1] < margin for row in fair)
    assert (f"every interval lies within the claim's margin of {margin:.2f}" in table1) == inside
    # Downstream: the decided verdicts with the prior and without it, and where.
    downstream = [row for key in ("insight-1-downstream-prior", "insight-1-scaling-prior",
                                  "insight-1-downstream-no-prior", "insight-1-scaling-no-prior")
                  for row in family_rows(key)]
    with_prior, without = (decided([row for row in downstream if row.family.endswith(end)])
                           for end in ("-prior", "-no-prior"))
    if with_prior == without and len(with_prior) == 1 and any(row.verdict == "not resolved" for row in downstream):
        (word,) = with_prior
        ls = sorted({row.where["L"] for row in downstream if row.verdict == word}, key=int)
        phrase = (f"Insight #1 downstream is {word} where it is decided, at L = {', '.join(ls)}, with the prior or "
                  "without it, and not resolved elsewhere")
        assert phrase in words("reports/metrics/policies (idm_label_accuracy)"), phrase
    else:
        assert "Insight #1 downstream is" not in README, (with_prior, without)
    # Without the prior on either side: where it is decided, and never reproduced.
    no_prior = words("reports/results.csv (table 1, no prior)")
    unfair = family_rows("insight-1-fair-no-prior")
    if decided(unfair) == {"contradicted"}:
        ns = {row.where["n"] for row in unfair if row.verdict == "contradicted"}
        assert f"contradicted at n = {n_span(ns)} where decided, never reproduced" in no_prior
    else:
        assert "where decided, never reproduced" not in no_prior, decided(unfair)
    # The paper's likely pairing: where it reproduces (both envs at an n, or one env), else not resolved.
    likely = family_rows("insight-1-papers-pairing")
    if decided(likely) == {"reproduces"}:
        cells = {(row.where["env"], row.where["n"]): row for row in likely if row.verdict == "reproduces"}
        both = sorted({n for _, n in cells if all((env, n) in cells for env in ENVS)}, key=int)
        alone = sorted((env, n) for env, n in cells if n not in both)
        parts = [f"n = {n} ({cells[(ENVS[0], n)].seeds} seeds)" for n in both] + [
            f"on {env} at n = {n}" for env, n in alone]
        phrase = f"the paper's likely pairing reproduces at {' and '.join(parts)}, and is not resolved elsewhere"
        assert phrase in no_prior, phrase
    else:
        assert "the paper's likely pairing reproduces" not in no_prior, decided(likely)
    text = words("reports/tables.md (claims)")
    ratios = [row for row in family_rows("insight-2-ratio") if row.where["N"] == "1000"]
    reproduces = {row.verdict for row in ratios} == {"reproduces"}
    assert ("Insight #2's ratio reproduces in this run" in text) == reproduces
    assert [row.where["checkpoint"] for row in ratios] == ["best checkpoint, re-scored", "final checkpoint"]
    above = all(row.estimate > 0 and row.interval[0] > 0 for row in ratios)
    assert ("and so is the paired interval of Prompt-DTLA − 1.4 × baseline against every baseline at once, on the "
            "re-scored best checkpoint and on the final one" in text) == above
    # Every baseline's mean below Prompt-DTLA's / 1.4 on GoToDoorNew's final checkpoint.
    ours = table5_mean("prompt_dtla", "GoToDoorNew", "final_return", 1000)
    over = all(table5_mean(method, "GoToDoorNew", "final_return", 1000) * 1.4 < ours
               for method in ("bc", "vpt_bc", "la_policy"))
    assert ("Its mean is over 1.4x every baseline's on the final checkpoint" in text) == over
    scales = [row for row in family_rows("insight-2-scaling") if row.where["N"] == "50→1000"]
    assert ("the gain from N = 50 to 1,000 reproduces on the re-scored best checkpoint and the final one" in text) == (
        [row.verdict for row in scales] == ["reproduces", "reproduces"])
    # At the smallest N: no better than the best baseline (by more than 0.05, the seeds' noise), and
    # the prompt claim unresolved or no difference; N // min_trajectories_per_task tasks.
    small = [n for n in PARAMS["policies"]["n_unlabelled"] if n <= 100]
    no_better = all(table5_mean("prompt_dtla", env, metric, n) <= max(
        table5_mean(method, env, metric, n) for method in ("bc", "vpt_bc", "la_policy")) + 0.05
        for n in small for env in ENVS for metric in ("best_return", "final_return"))
    unshown = {row.verdict for row in family_rows("prompt-is-used") if int(row.where["N"]) <= 100} <= {
        "not resolved", "no difference that matters"}
    tasks = [n // PARAMS["policies"]["min_trajectories_per_task"] for n in small]
    assert (f"at N <= {max(small)} ({min(tasks)}-{max(tasks)} tasks) it is no better than the baselines and no "
            "effect of its prompt is shown (the prompt claim: no difference that matters or not resolved there)"
            in text) == (no_better and unshown)
    # "It goes where its prompt went": the cue-conflict claim is not reproduced for our recipe.
    reads = [row for row in family_rows("shift-reads-prompt") if row.where["model"].startswith("Prompt-DTLA, N = ")]
    if decided(reads) == {"contradicted"}:
        where = sorted({(row.where["model"], row.seeds) for row in reads if row.verdict == "contradicted"})
        ns = " and ".join(f"N = {int(model.split('N = ')[1]):,}, {seeds} seeds" for model, seeds in where)
        assert f"the claim that it reads its task from the prompt is contradicted where it is decided ({ns}), never " \
               "reproduced" in text, ns
    else:
        assert "the claim that it reads its task from the prompt is" not in text, decided(reads)
    assert "Prompt-DTLA reads its prompt" not in README


def test_the_baselines_share_of_the_optimum_is_results_csv():
    final = [table5_mean(method, "GoToDoorNew", "final_fraction_of_optimal") for method in ("bc", "vpt_bc", "la_policy")]
    assert f"Our baselines' final checkpoints reach {min(final):.2f}-{max(final):.2f} of the optimum on GoToDoorNew" in (
        " ".join(README.split()))


def test_params_paper_is_described_as_what_it_differs_in():
    # params-paper.yaml's differences from params.yaml, each named where the README and the file describe it.
    default, paper = (yaml.safe_load((REPO_ROOT / name).read_text()) for name in ("params.yaml", "params-paper.yaml"))
    readme = words("params-paper.yaml")
    header = " ".join(line.lstrip("# ") for line in (REPO_ROOT / "params-paper.yaml").read_text().splitlines()
                      if line.startswith("#"))
    named = {("prompt_dtla", "stitch_across_tasks"): "stitching within one task",
             ("prompt_dtla", "learning_rate"): "Table 2's transformer learning rate",
             ("prompt_dtla", "augmentation"): "no augmentation",
             ("expert", "total_env_steps"): f"{paper['expert']['total_env_steps'] // 1_000_000}M-step PPO expert"}
    for (section, key), phrase in named.items():
        assert paper[section][key] != default[section][key], (section, key)
        assert phrase in readme and phrase in header, phrase
    # Its workers follow the machine as the default's do: nothing there to describe.
    assert all(values.get("num_workers") == default[section].get("num_workers")
               for section, values in paper.items() if isinstance(values, dict))
    assert "the paper's whole recipe at its" in readme and "The paper's whole recipe at its" in header


def test_the_shift_paragraph_is_the_claim_tables():
    text = words("reports/tables.md (distribution shift)")
    rows = [(row.where, row.estimate, row.verdict) for row in claim_table_rows() if row.family == "shift-reads-task"]
    ours = [(where, verdict) for where, _, verdict in rows if where["model"].startswith("Prompt-DTLA, N = ")]
    assert {where["model"] for where, _ in ours} == {"Prompt-DTLA, N = 1000", "Prompt-DTLA, N = 10000"}
    assert {where["env"] for where, _ in ours} == set(ENVS)
    assert all(estimate < shift.READS_TASK_MARGIN for where, estimate, _ in rows
               if where["model"].startswith("Prompt-DTLA, N = "))
    assert ("contradicted at N = 1,000 and N = 10,000 on every setting after the correction" in text) == (
        {verdict for where, verdict in ours} == {"contradicted"})
    turned = [(where, estimate, verdict) for where, estimate, verdict in rows
              if where["model"].startswith("Prompt-DTLA, turned")]
    blind = bool(turned) and all(verdict == "not resolved" and where["against (binding)"] == "no prompt"
                                 for where, _, verdict in turned)
    assert (f"(not resolved: under shift it scores within {max(abs(estimate) for _, estimate, _ in turned):.2f} "
            "of its own no-prompt return)" in text) == blind


def test_the_replicates_page_moved_verdicts_are_tables_md():
    """docs/replicates.md's "Verdicts that moved": as many rows as it says, and each row's After is the
    verdict tables.md gives that setting (its Before is a committed run of the past, in git history)."""
    (moved, held), = re.findall(r"Verdicts that moved: (\d+) of the (\d+) claims both runs hold", REPLICATES)
    table = REPLICATES.split("Verdicts that moved:", 1)[1]
    rows = re.findall(r"^\| ([^|]+) \| ([^|]+) \| ([^|]+) \| ([^|]+) \|$", table, re.MULTILINE)[1:]  # after the header
    assert len(rows) == int(moved) <= int(held) <= len(claim_rows())
    # The glance table names each family by the title the page uses, and links its anchor.
    keys = dict(re.findall(r"^\| ([^|]+?) \| .*\]\(#([a-z0-9-]+)\) \|$", TABLES, re.MULTILINE))
    # A setting as the page names it: without the binding contrast, which is a result, not a setting.
    verdicts = {(row.family, ", ".join(f"{name} = {value}" for name, value in row.where.items()
                                       if name != "against (binding)")): row.verdict
                for row in claim_table_rows()}
    for family, setting, before, after in rows:
        assert before.strip() != after.strip(), (family, setting)
        assert verdicts.get((keys[family.strip()], setting.strip())) == after.strip(), (family, setting)


def test_the_papers_baselines_on_gotodoornew():
    baselines = [by_env[1][0] for by_method in PAPER_TABLE5.values()
                 for method, by_env in by_method.items() if method != "prompt_dtla"]
    assert f"the paper's baselines score {min(baselines):.2f}-{max(baselines):.2f} there" in " ".join(README.split())


def test_the_replicates_page_after_column_is_results_csv():
    """docs/replicates.md (scripts/compare_replicates.py): its After column is this checkout's
    results.csv, row by row (its Before column is a committed run of the past, in git history)."""
    page = (REPO_ROOT / "docs" / "replicates.md").read_text()
    label_to_method = {METHOD_LABELS[method]: method for method in TABLE5_METHODS}
    table_rows = re.findall(r"^\| ([^|]+) \| (GoToDoor\w+) \| ([a-z ]+) \| [^|]+ \| ([0-9.]+) ± ([0-9.]+) \|", page, re.MULTILINE)
    assert len(table_rows) == len(TABLE5_METHODS) * len(ENVS) * len(load_script("compare_replicates").COMPARED_METRICS)
    for label, env, quantity, mean, error in table_rows:
        values = SEEDS_TABLE5[(label_to_method[label], env, HEADLINE_N_UNLABELLED, quantity.replace(" ", "_"))]
        assert (mean, error) == tuple(f"{x:.3f}" for x in mean_and_standard_error(values)), (label, env, quantity)


def test_the_shift_lines_are_its_metrics():
    """docs/deviations.md's distribution-shift numbers: each recipe's mean return over seeds under
    (a), (c) and (d) at N = 1,000, GoToDoorRandom / GoToDoorNew, and where (c) went on GoToDoorNew."""
    text = words("reports/metrics/prompt_shift", DEVIATIONS)
    for recipe, label in (("prompt_dtla", "our recipe"), ("prompt_dtla_turned", "the turned recipe")):
        metrics = json.loads((METRICS / "prompt_shift" / f"{recipe}_n{HEADLINE_N_UNLABELLED}.json").read_text())

        def mean(env: str, condition: str, key: str = "return") -> str:
            values = condition_values(metrics, env, condition, key)
            assert len(values) == len(SEEDS), (recipe, env, condition, key)
            return two(sum(values) / len(values))

        returns = ", ".join(f"({letter}) {mean(ENVS[0], condition)} / {mean(ENVS[1], condition)}"
                            for letter, condition in (("a", "same_room"), ("c", "other_wall"), ("d", "turned")))
        went = " / ".join(mean("GoToDoorNew", "other_wall", key) for key in ("target", "prompt_position", "other_door"))
        assert f"{label}: {returns}; (c) on GoToDoorNew went to the target / the prompt's position / another door {went}" in text, label
    # The turned recipe against the goal set for it: (c) >= 0.60 on GoToDoorRandom and >= 0.50 on
    # GoToDoorNew, (a) on GoToDoorNew >= 0.70; by how much it misses each, and its claims' verdicts.
    turned = json.loads((METRICS / "prompt_shift" / f"prompt_dtla_turned_n{HEADLINE_N_UNLABELLED}.json").read_text())

    def turned_mean(env: str, condition: str) -> float:
        values = condition_values(turned, env, condition)
        return sum(values) / len(values)

    assert "((c) >= 0.60 on GoToDoorRandom and >= 0.50 on GoToDoorNew while the same-room GoToDoorNew return " \
           "stays >= 0.70)" in text
    assert turned_mean("GoToDoorRandom", "other_wall") >= 0.60 and turned_mean("GoToDoorNew", "other_wall") >= 0.50
    assert "the turned recipe meets (c) on both envs" in text
    assert f"gives up {0.70 - turned_mean('GoToDoorNew', 'same_room'):.2f} of the same-room return" in text
    # It meets it as a prompt-blind model would: its shift conditions bind against its no-prompt return.
    blind = [row for row in claim_table_rows()
             if row.family == "shift-reads-task" and row.where["model"] == "Prompt-DTLA, turned recipe, N = 1000"]
    assert {row.where["against (binding)"] for row in blind} == {"no prompt"}
    assert f"it scores within {max(abs(row.estimate) for row in blind):.2f} of its own no-prompt return" in text
    (keeps,) = [row for row in claim_table_rows() if row.family == "shift-turned-keeps"]
    assert (f"\"keeps our recipe's result\" is {keeps.verdict}: {keeps.estimate:+.3f} [{keeps.interval[0]:+.3f}, "
            f"{keeps.interval[1]:+.3f}], paired over the {keeps.seeds} seeds both recipes have") in text
    # One verdict is stated as it is; several, each with its count of settings.
    verdicts = sorted({row.verdict for row in blind})
    if len(verdicts) == 1:
        assert f"so its \"reads its task under shift\" is {verdicts[0]}" in text
    else:
        for verdict in verdicts:
            count = sum(row.verdict == verdict for row in blind)
            assert f"{count} {verdict}" in text, verdict
    ours = [row for row in claim_table_rows() if row.family == "shift-reads-task" and row.where["model"] == "Prompt-DTLA, N = 1000"]
    drops = [-row.estimate for row in ours]
    assert f"its means {min(drops):.2f}-{max(drops):.2f} below its same-room return at N = 1,000" in text
    ours_all = [row for row in claim_table_rows() if row.family == "shift-reads-task"
                and row.where["model"] in ("Prompt-DTLA, N = 1000", "Prompt-DTLA, N = 10000")]
    assert ("our recipe's \"reads its task\" is contradicted at N = 1,000 and N = 10,000" in text) == (
        {row.verdict for row in ours_all} == {"contradicted"})
