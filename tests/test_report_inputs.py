"""The report stage refuses incomplete inputs: from params.yaml it knows every metrics file, each
file's seeds, the shift study's conditions and episodes, and a missing, empty, truncated or short
input stops it before it writes anything, naming the file and what it lacks; ``--draft`` renders
such a run, saying what each cell and claim lacks and giving no verdict where a seed is lacking."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest
import yaml

from dtla.config import load_params
from dtla.stages import report as report_stage
from dtla.training import outputs as out
from dtla.training.shift import CONDITIONS

REPO_ROOT = Path(__file__).resolve().parents[1]
ENVS = ("GoToDoorRandom", "GoToDoorNew")
OUTPUTS = (Path("reports/results.csv"), Path("reports/tables.md"), Path("reports/metrics/headline.json"),
           Path("reports/plots/figure2.csv"), Path("reports/figures/figure2.png"), Path("reports/figures/claims.png"),
           Path("reports/figures/destination_shares.png"))
POLICY_METRICS = ("best_return", "best_test_return", "final_return")
PROMPT_METRICS = POLICY_METRICS + ("final_return_wrong_prompt", "final_return_no_prompt")


def tiny_params(tmp_path: Path) -> None:
    """params.yaml's grid cut to one N, one L, one n, one K: seeds 0, 1 and the claims' seed 2."""
    params = yaml.safe_load((REPO_ROOT / "params.yaml").read_text())
    params["seeds"], params["claims"]["seeds"] = [0, 1], [2]
    params["labelled"]["n_trajectories"] = [20]
    params["policies"]["n_unlabelled"], params["policies"]["n_labelled"] = [1000], [20]
    params["claims"]["n_unlabelled"] = params["claims"]["prompt_shift_n_unlabelled"] = [1000]
    params["no_prior"]["lam_num_codes"] = params["no_prior"]["policy_num_codes"] = [60]
    params["no_prior"]["prompt_dtla_n_unlabelled"] = [1000]
    for key in ("n_unlabelled", "paper_recipe_n_unlabelled", "turned_recipe_n_unlabelled"):
        params["prompt_dtla"][key] = [1000]
    params["prompt_shift"]["prompt_dtla_n_unlabelled"] = [1000]
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))


def write(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload))


def value(seed: int, env: str, metric: str) -> float:
    """A return that differs by seed, env and metric (the right prompt above the controls)."""
    return round(0.5 + 0.01 * seed + 0.02 * ENVS.index(env) - 0.1 * ("prompt" in metric), 4)


def write_complete_inputs(params) -> None:
    """Every metrics file the tiny grid makes, each with every seed, metric, condition and episode."""
    counts = {"code_action_counts": {env: {"0": [5, 0, 0, 0, 0, 0], "3": [0, 4, 0, 0, 0, 0]} for env in ENVS}}
    for file in report_stage.results_files(params):
        kind, stage = file.group[0], file.group[1]
        if kind == "table1":
            _, _, variant, n = file.group
            method = "lam_decoder" if stage == "decoder" else "vpt_idm"
            (seed,) = file.seeds
            rows = [{"table": 1, "method": method, "env": env, "n_labelled": n, "n_unlabelled": 10000, "seed": seed,
                     "metric": "accuracy", "value": 0.9 + 0.01 * seed, "variant": variant} for env in ENVS]
            write(file.path, {"results": rows, **(counts if stage == "decoder" else {})})
            continue
        if kind == "policy":
            _, stage, n, l, variant = file.group
            method, table = out.POLICY_STAGES[stage]
        else:  # the turned recipe's own file
            stage, n, l, variant, method, table = "prompt_dtla_turned", 1000, None, "", "prompt_dtla_turned", 5
        labelled = l if l is not None else (None if stage == "bc" else params.policies.table5_n_labelled)
        metrics = PROMPT_METRICS if stage.startswith("prompt_dtla") else POLICY_METRICS
        rows = [{"table": table, "method": method, "env": env, "n_labelled": labelled, "n_unlabelled": n,
                 "seed": seed, "metric": metric, "value": value(seed, env, metric), "variant": variant}
                for seed in file.seeds for env in ENVS for metric in metrics]
        write(file.path, {"results": rows, "seeds": {}})
    curve = [{"step": 20, "reconstruction_loss": 5.0, "perplexity": 2.0, "codes_in_use": 4}]
    for path in report_stage.lam_metrics_files(params):
        write(path, {"final": {"codes_in_use": 4, "reconstruction_loss": 5.0}, "curves": curve})
    episodes = params.prompt_shift.episodes
    for key, each in report_stage._shift_files(params):
        scores = {condition: {"return": 0.6 - 0.05 * i, "episodes": episodes, "target": 0.5, "prompt_colour": 0.1,
                              "prompt_position": 0.2, "other_door": 0.1, "no_door": 0.1}
                  for i, condition in enumerate(CONDITIONS)}
        write(out.shift_metrics(*key, each), {"episodes": episodes, "conditions": list(CONDITIONS),
                                              "seeds": {str(seed): {env: scores for env in ENVS}
                                                        for seed in each.seeds(params)}})


@pytest.fixture
def inputs(tmp_path, monkeypatch):
    """A folder with the tiny grid's params and every input it needs."""
    tiny_params(tmp_path)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["report"])
    params = load_params()
    write_complete_inputs(params)
    return params


def refused(capsys) -> str:
    """Run the report, which must refuse (exit code 2): its message."""
    with pytest.raises(SystemExit) as stop:
        report_stage.main()
    assert stop.value.code == 2
    return capsys.readouterr().err


def edit(path: Path, change) -> None:
    payload = json.loads(path.read_text())
    change(payload)
    path.write_text(json.dumps(payload))


def test_a_complete_run_renders_and_reads_only_the_grid(inputs):
    params = inputs
    report_stage.main()
    first = {path: path.read_bytes() for path in OUTPUTS}
    tables = first[Path("reports/tables.md")].decode()
    assert "**Draft**" not in tables and "expected seed" not in tables and "no verdict" not in tables
    # The claims' seed 2 joins seeds 0, 1 in the claims' cells: BC at N = 1000 over 3 seeds.
    assert "| 1000 | BC | 0.510 ± 0.006 (3) |" in tables
    expected = {str(path) for path in report_stage.expected_inputs(params)}
    assert {"reports/metrics/claims/table1/idm_no_prior_n20/seed_2.json", "reports/metrics/claims/lam/seed_2.json",
            "reports/metrics/claims/policies/prompt_dtla_n1000.json", "reports/metrics/policies/prompt_dtla_turned_n1000.json",
            "reports/metrics/claims/prompt_shift/prompt_dtla_n1000.json"} <= expected
    # Stale files of another grid (n = 75, seed 5, N = 500) in the same folders are never read: the
    # inputs checked and the rows gathered are the same.
    rows = report_stage.gather_results(report_stage.expected_metrics_files(params))[0]
    write(out.table1_metrics("decoder", 0, 75), {"results": [], "code_action_counts": {}})
    write(out.policy_metrics("bc", 500), {"results": []})
    write(out.policy_metrics("bc", 1000).with_name("bc_n1000_old.json"), {"results": []})
    write(out.lam_metrics(5), {"final": {}, "curves": []})
    assert report_stage.check_inputs(params) == ([], [])
    assert report_stage.gather_results(report_stage.expected_metrics_files(params))[0] == rows


@pytest.mark.parametrize("case, path_of, spoil, lacking", [
    ("missing", lambda p: out.policy_metrics("bc", 1000), None, "missing (its seeds 0, 1)"),
    ("missing claims' file", lambda p: out.policy_metrics("bc", 1000, replicates=out.CLAIMS), None,
     "missing (its seeds 2)"),
    ("missing LAM", lambda p: out.lam_metrics(1), None, "missing"),
    ("missing shift", lambda p: out.shift_metrics("prompt_dtla", 1000, out.CLAIMS), None, "missing (its seeds 2)"),
    ("empty", lambda p: out.table1_metrics("idm", 1, 20), "", "not JSON"),
    ("truncated", lambda p: out.policy_metrics("vpt_bc", 1000, 20), "truncate", "not JSON"),
    ("a seed removed", lambda p: out.policy_metrics("prompt_dtla", 1000), "seed 1", "no rows of seed 1"),
    ("a metric of a seed removed", lambda p: out.policy_metrics("la_policy", 1000, 20), "metric",
     "seed 0 lacks final_return on GoToDoorNew, which its other seeds have"),
    ("a shift seed removed", lambda p: out.shift_metrics("prompt_dtla", 1000), "shift seed", "no scores of seed 0"),
    ("a condition removed", lambda p: out.shift_metrics("prompt_dtla_paper", 1000), "condition",
     "seed 1 lacks cue_conflict on GoToDoorNew"),
    ("fewer episodes", lambda p: out.shift_metrics("prompt_dtla", 1000, out.CLAIMS), "episodes",
     "250 episodes per env and condition, not prompt_shift.episodes = 500"),
    # A file that lacks what its reader takes: a defect of its stage.
    ("no final", lambda p: out.lam_metrics(0), {"curves": []}, "lacks 'final'"),
    ("no curves", lambda p: out.lam_metrics(0), {"final": {"codes_in_use": 4, "reconstruction_loss": 5.0}},
     "lacks 'curves'"),
    ("no counts", lambda p: out.table1_metrics("decoder", 0, 20), lambda m: m.pop("code_action_counts"),
     "lacks 'code_action_counts'"),
    ("no shift seeds", lambda p: out.shift_metrics("prompt_dtla_paper", 1000), {"returns": {}}, "lacks 'seeds'"),
    ("no results", lambda p: out.policy_metrics("bc", 1000), {"summary": {}}, "lacks 'results'"),
    ("not an object", lambda p: out.policy_metrics("bc", 1000), [], "holds a list, not a JSON object"),
])
def test_an_incomplete_input_stops_the_report_before_it_writes(inputs, capsys, case, path_of, spoil, lacking):
    params = inputs
    for path in OUTPUTS:  # the last good run's outputs, which the refusal must leave as they are
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(b"last good run")
    path = path_of(params)
    if spoil is None:
        path.unlink()
    elif callable(spoil):
        edit(path, spoil)
    elif not isinstance(spoil, str):
        path.write_text(json.dumps(spoil))
    elif spoil == "":
        path.write_text("")
    elif spoil == "truncate":
        path.write_text(path.read_text()[: len(path.read_text()) // 2])
    elif spoil == "seed 1":
        edit(path, lambda m: m.update(results=[r for r in m["results"] if r["seed"] != 1]))
    elif spoil == "metric":
        edit(path, lambda m: m.update(results=[r for r in m["results"] if (r["seed"], r["env"], r["metric"])
                                               != (0, "GoToDoorNew", "final_return")]))
    elif spoil == "shift seed":
        edit(path, lambda m: m["seeds"].pop("0"))
    elif spoil == "condition":
        edit(path, lambda m: m["seeds"]["1"]["GoToDoorNew"].pop("cue_conflict"))
    else:
        edit(path, lambda m: m.update(episodes=250))
    err = refused(capsys)
    assert f"{path}: {lacking}" in err, err
    # A malformed file is a defect of its stage (no draft reads it); a shortfall offers the draft.
    assert lacking.startswith(("lacks", "holds", "not JSON")) or (
        "nothing was written" in err and "--draft" in err)
    assert all(p.read_bytes() == b"last good run" for p in OUTPUTS)


def test_a_draft_says_what_each_cell_and_claim_lacks(inputs, monkeypatch, capsys):
    # BC's file over seeds 0, 1 gone: its N = 1000 cells hold the claims' seed 2 alone.
    out.policy_metrics("bc", 1000).unlink()
    refused(capsys)
    monkeypatch.setattr(sys, "argv", ["report", "--draft"])
    report_stage.main()
    tables = Path("reports/tables.md").read_text()
    assert "**Draft** (`python -m dtla.stages.report --draft`)" in tables
    assert "- `reports/metrics/policies/bc_n1000.json: missing (its seeds 0, 1)`" in tables
    # BC's cell: seed 2's 0.52 alone, and the two seeds lacking said in words.
    assert "| 1000 | BC | 0.520 (1 seed) (2 expected seeds missing) |" in tables
    # The bars that read BC are not evaluated; Insight #2 against every baseline has no verdict.
    assert "Bar (BC's best return, re-scored, on GoToDoorRandom at N=1000 ≥ 0.64): not evaluated" in tables
    ratio = tables.split('<a id="insight-2-ratio"></a>')[1].split("<a id=")[0]
    rows = [line for line in ratio.splitlines() if line.startswith("| 1000 |")]
    assert rows and all("**no verdict (seeds missing)**" in line and "expected seed(s) missing" in line
                        for line in rows)
    glance = next(line for line in tables.splitlines() if line.startswith("| Insight #2 (Table 5): Prompt-DTLA over"))
    assert "| no verdict (seeds missing) everywhere (2 of 2) |" in glance
    # A claim that reads no BC keeps its verdict: the prompt's controls on every seed.
    prompt = tables.split('<a id="prompt-is-used"></a>')[1].split("<a id=")[0]
    assert "no verdict" not in prompt
    assert json.loads(Path("reports/metrics/headline.json").read_text())["new/bc"] is None
    assert not math.isnan(json.loads(Path("reports/metrics/headline.json").read_text())["new/dtla"])
