"""The whole pipeline end to end in a throwaway DVC repository: the LAM, decoder and IDM stages
(Table 1), the policy stages (Tables 3-5) and the report.

The shared tiny pipeline (tests/reliability_pipeline.py) gets a second L on the policy grid
(L in {2, 4}) and `dvc repro report` builds only the new stages and the report (each stage tracks
only its own grid point); a second N (8) must leave every built stage up to date too (`dvc status`
names only the new N's stages, the report and the params gate); then which stages a params change
would rerun (`dvc status` and the DAG); the claims' seeds (`claims.seeds`: every Table 1, 3 and 4
stage trains them beside `seeds`, Prompt-DTLA's claim cells in stages `<stage>_claims`) in every cell
the claims are decided in, and a claim seed more reruns only the stages that train them and the report.
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest
import yaml

from dtla.config import parse_params
from dtla.data.subsets import policy_subset
from dtla.data.trajectories import TrajectoryStore

from conftest import dag_edges, deep_update, downstream, run, stages_run, tiny_params
from reliability_pipeline import PIPELINE_PARAMS, built_pipeline, copy_repo, file_hashes

pytestmark = pytest.mark.slow

# Two L, built (Table 1's two labelled sizes are the shared pipeline's own); a second N is only
# checked by `dvc status` (test_a_new_n_leaves_every_built_stage_up_to_date), not built.
GRID = {"policies": {"n_labelled": [2, 4]}}
GRID_PARAMS = deep_update(PIPELINE_PARAMS, GRID)
NEW_N = {"policies": {"n_unlabelled": [8, 16]}, "prompt_dtla": {"n_unlabelled": [8, 16]}}
NO_PRIOR_K = GRID_PARAMS["no_prior"]["policy_num_codes"][0]  # the vanilla LAM under the policies
CLAIM_SEED = GRID_PARAMS["claims"]["seeds"][0]
TABLE5_L = GRID_PARAMS["policies"]["table5_n_labelled"]


# The params gate (if the pipeline has one) reruns on any params change, but its output is
# a constant stamp, so nothing reruns because of it.
GATE = "validate_params"


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    repo = copy_repo(built_pipeline(tmp_path_factory), tmp_path_factory.mktemp("grid") / "repo")
    (repo / "params.yaml").write_text(yaml.safe_dump(GRID_PARAMS, sort_keys=False))
    before = set(yaml.safe_load((repo / "dvc.lock").read_text())["stages"])
    ran = stages_run(run(["dvc", "repro", "report"], repo).stdout)
    # A new grid point adds its stages and reruns no other (each tracks its own N and L, not the
    # lists): only the new ones run, and the report and the params gate, which read every list.
    new = set(yaml.safe_load((repo / "dvc.lock").read_text())["stages"]) - before
    assert new and ran == new | {GATE, "report"}, sorted(ran ^ (new | {GATE, "report"}))
    return repo


_EDGES: dict[Path, list[tuple[str, str]]] = {}


def would_run(repo: Path) -> set[str]:
    """The stages `dvc repro report` would run: those whose own deps or params changed
    (`dvc status`), and everything downstream of them in the DAG (read once per repository: the
    params these tests change are values, not grids, so the stages and their edges stay)."""
    status = run(["dvc", "status", "--json", "--with-deps", "report"], repo).stdout
    edges = _EDGES.setdefault(repo, dag_edges(repo, "report"))
    return downstream(set(json.loads(status)) - {GATE}, repo, edges=edges)


@contextmanager
def changed_params(repo: Path, overrides: dict) -> Iterator[None]:
    """``params.yaml`` with ``overrides`` merged in, section by section, inside the block; then restored."""
    path = repo / "params.yaml"
    original = path.read_text()
    path.write_text(yaml.safe_dump(deep_update(yaml.safe_load(original), overrides), sort_keys=False))
    try:
        yield
    finally:
        path.write_text(original)


def changed_param(repo: Path, section: str, key: str, value):
    """``params.yaml``'s ``section.key`` set to ``value`` inside the block, then restored."""
    return changed_params(repo, {section: {key: value}})


def test_repro_through_report_writes_table1(built):
    with open(built / "reports" / "results.csv") as handle:
        rows = [row for row in csv.DictReader(handle) if row["table"] == "1" and row["variant"] == ""
                and row["seed"] == "0"]
    # 2 methods x 2 envs x 2 labelled sizes x 1 seed.
    assert len(rows) == 8
    assert {r["method"] for r in rows} == {"lam_decoder", "vpt_idm"}
    assert {(r["table"], r["metric"], r["seed"]) for r in rows} == {("1", "accuracy", "0")}
    assert all(0.0 <= float(r["value"]) <= 1.0 for r in rows)
    assert {r["n_unlabelled"] for r in rows if r["method"] == "vpt_idm"} == {""}
    assert {r["n_unlabelled"] for r in rows if r["method"] == "lam_decoder"} == {"48"}
    tables = (built / "reports" / "tables.md").read_text()
    assert "## Table 1" in tables and "### GoToDoorNew" in tables and "### Claim: Insight #1" in tables
    for figure in ("latent_actions.png", "lam_curves.png", "claims.png", "destination_shares.png"):
        assert (built / "reports" / "figures" / figure).stat().st_size > 1000
    assert (built / "data" / "lam" / "seed_0" / "model.pt").is_file()
    # Which held-out codes the decoder never saw a label for, per env: a sorted subset of the codes
    # it counts, and their share of the held-out transitions.
    metrics = json.loads((built / "reports" / "metrics" / "table1" / "decoder_n4" / "seed_0.json").read_text())
    for env, unlabelled in metrics["codes_without_labels"].items():
        counts = metrics["code_action_counts"][env]
        assert set(map(str, unlabelled["codes"])) <= set(counts) and unlabelled["codes"] == sorted(unlabelled["codes"])
        held_out = sum(sum(counts[str(c)]) for c in unlabelled["codes"])
        assert unlabelled["share"] == pytest.approx(held_out / metrics["test_transitions"][env])
    assert would_run(built) == set()  # everything up to date


def test_repro_through_report_fills_tables_3_to_5(built):
    with open(built / "reports" / "results.csv") as handle:
        rows = [row for row in csv.DictReader(handle) if row["table"] != "1" and row["variant"] == ""
                and row["seed"] == "0"]
    cells = {(r["table"], r["method"], r["n_labelled"], r["n_unlabelled"]) for r in rows}
    # N = 16; L in {2, 4}; Table 5's L (and Prompt-DTLA's decoder) is 4.
    assert cells == ({("3", "vpt_bc", l, "16") for l in ("2", "4")}
                     | {("4", "la_policy", l, "16") for l in ("2", "4")}
                     | {("5", "bc", "", "16"), ("5", "prompt_dtla", "4", "16"), ("5", "prompt_dtla_paper", "4", "16")})
    metrics = {r["metric"] for r in rows if r["method"] == "prompt_dtla"}
    assert {"final_return_wrong_prompt", "final_return_no_prompt", "best_return", "final_return"} <= metrics
    assert all(0.0 <= float(r["value"]) <= 1.0 for r in rows if r["metric"].endswith("return"))
    summary = json.loads((built / "reports/metrics/policies/prompt_dtla_n16.json").read_text())
    # 16 of the 48 trajectories over 16 // min_trajectories_per_task (2) = 8 of the 12 tasks; their
    # transitions counted from the dataset's own trajectory lengths, not from the stage's arrays.
    params = parse_params(yaml.safe_load((built / "params.yaml").read_text()))
    store = TrajectoryStore.load(built / "data/dataset/seed_0/train.npz")
    picked = policy_subset(store.task_index, 16, 0, params.policies.min_trajectories_per_task)
    assert len(picked) == 16 and len(np.unique(store.task_index[picked])) == 8
    transitions = int(store.lengths[picked].sum())
    assert 16 <= transitions <= 16 * params.env.max_steps
    assert summary["seeds"]["0"]["subset"] == {"trajectories": 16, "tasks": 8, "transitions": transitions}
    curve = summary["seeds"]["0"]["evaluations"]["4"]["curve"]
    assert curve["step"] == [10, 20]  # 2 checkpoints over clip(6 x 16, 10, 20) = 20 updates
    tables = (built / "reports" / "tables.md").read_text()
    assert "## Table 5" in tables and "## Table 3" in tables and "missing" not in tables.split("## Table 1")[0]
    assert (built / "reports" / "figures" / "figure2.png").stat().st_size > 1000


def test_the_claims_cells_hold_the_claim_seeds_too(built):
    """results.csv: every cell the claims are decided in (Table 1 at every n, the policies of Tables
    3-4 and BC at every L and N, Prompt-DTLA in our recipe at claims.n_unlabelled) over seeds 0 and 3;
    every other cell (the paper's and turned recipe, Prompt-DTLA without the prior) over seed 0 alone."""
    seeds = defaultdict(set)
    with open(built / "reports" / "results.csv") as handle:
        for row in csv.DictReader(handle):
            seeds[(row["method"], row["variant"], row["n_labelled"], row["n_unlabelled"])].add(int(row["seed"]))
    both, alone = {0, CLAIM_SEED}, {0}
    k = f"no_prior_k{NO_PRIOR_K}"
    expected = {
        ("lam_decoder", "", "4", "48"): both, ("lam_decoder", "", "2", "48"): both,
        ("lam_decoder", k, "4", "48"): both, ("lam_decoder", k, "2", "48"): both,
        ("vpt_idm", "", "4", ""): both, ("vpt_idm", "", "2", ""): both,
        ("vpt_idm", "no_prior", "4", ""): both, ("vpt_idm", "no_prior", "2", ""): both,
        ("bc", "", "", "16"): both,
        ("vpt_bc", "", "4", "16"): both, ("vpt_bc", "", "2", "16"): both,
        ("vpt_bc", "no_prior", "4", "16"): both, ("vpt_bc", "no_prior", "2", "16"): both,
        ("la_policy", "", "4", "16"): both, ("la_policy", "", "2", "16"): both,
        ("la_policy", k, "4", "16"): both, ("la_policy", k, "2", "16"): both,
        ("prompt_dtla", "", "4", "16"): both, ("prompt_dtla_paper", "", "4", "16"): alone,
        ("prompt_dtla", k, "4", "16"): alone, ("prompt_dtla_paper", k, "4", "16"): alone,
    }
    assert dict(seeds) == expected
    claims = built / "reports/metrics/claims"
    assert set(json.loads((claims / "policies/prompt_dtla_n16.json").read_text())["seeds"]) == {str(CLAIM_SEED)}
    assert set(json.loads((claims / "prompt_shift/prompt_dtla_n16.json").read_text())["seeds"]) == {str(CLAIM_SEED)}
    assert (built / "data/claims/expert" / f"seed_{CLAIM_SEED}" / "model.pt").is_file()
    assert (claims / "lam" / f"seed_{CLAIM_SEED}.json").is_file()
    # A stage of both lists writes each list's seeds under its own root, and only those.
    assert set(json.loads((claims / "policies/vpt_bc_l2_n16.json").read_text())["seeds"]) == {str(CLAIM_SEED)}
    assert set(json.loads((built / "reports/metrics/policies/vpt_bc_l2_n16.json").read_text())["seeds"]) == {"0"}
    assert sorted(path.name for path in (built / "data/claims/decoder/n2").iterdir()) == [f"seed_{CLAIM_SEED}.pt"]
    # The shift study reads both files of our recipe's model: two seeds in its rows, one in the others'.
    tables = (built / "reports" / "tables.md").read_text()
    shift = tables.split("## Distribution shift")[1]
    ours = next(line for line in shift.splitlines() if line.startswith("| Prompt-DTLA, N = 16 |"))
    turned = next(line for line in shift.splitlines() if line.startswith("| Prompt-DTLA, turned recipe, N = 16 |"))
    assert "(2)" in ours and "(1)" in turned and "(2)" not in turned


def test_a_claim_seed_more_reruns_only_the_claims_stages_and_the_report(built):
    """claims.seeds is tracked by the stages that train it alone: a seed more reruns every Table 1, 3
    and 4 cell (and the expert, data and LAMs under them), Prompt-DTLA's claim cells and the report,
    and no Prompt-DTLA stage of seeds alone (nor the figures, which show seed 0, nor the Minari export)."""
    stages = set(run(["dvc", "stage", "list", "--name-only"], built).stdout.split())
    commands = yaml.safe_load((built / "dvc.yaml").read_text())["stages"]
    claims = {name for name in stages if "--replicates" in commands[name.split("@")[0]]["cmd"]}
    assert {"expert", "lam", "decoder@2", "idm_no_prior@4", "vpt_bc@2-16", "la_policy_eval@4-16",
            "prompt_dtla_claims@16", "prompt_shift_claims@16"} <= claims
    assert not claims & {"prompt_dtla@16", "prompt_dtla_paper@16", "prompt_shift@16", "minari_export", "rollout_figure"}
    with changed_params(built, {"claims": {"seeds": [CLAIM_SEED, CLAIM_SEED + 1]}}):
        status = set(json.loads(run(["dvc", "status", "--json"], built).stdout)) - {GATE}
        assert status == claims | {"report"}, sorted(status ^ (claims | {"report"}))


def test_a_claim_seed_more_leaves_the_seeds_files_and_their_prompt_dtla_as_they_were(built, tmp_path):
    """The DAG puts the Prompt-DTLA stages of seeds below the LAM, which trains both lists: rerun
    with a claim seed more, the LAM rewrites the seeds' files byte for byte (under data/, apart from
    the claims' data/claims/), so DVC finds those stages' deps unchanged and leaves them."""
    repo = copy_repo(built, tmp_path / "repo")
    seeds_files = file_hashes(repo, "data/expert", "data/dataset", "data/lam")
    with changed_params(repo, {"claims": {"seeds": [CLAIM_SEED, CLAIM_SEED + 1]}}):
        ran = stages_run(run(["dvc", "repro", "lam"], repo).stdout)
        assert ran == {GATE, "expert", "dataset", "lam"}, sorted(ran)
        assert file_hashes(repo, "data/expert", "data/dataset", "data/lam") == seeds_files
        assert (repo / "data/claims/lam" / f"seed_{CLAIM_SEED + 1}" / "model.pt").is_file()
        status = json.loads(run(["dvc", "status", "--json", "prompt_dtla@16", "prompt_dtla_paper@16"], repo).stdout)
        assert status == {}, status


def test_the_la_policy_keeps_each_checkpoint_as_it_was(built):
    """Its checkpoints are scored after training: each must be the model at its own step."""
    import torch

    kept = torch.load(built / "data/policies/la_policy_n16/seed_0_checkpoints.pt", weights_only=True)["state_dict"]
    assert list(kept) == ["10", "20"]  # 2 checkpoints over clip(6 x 16, 10, 20) = 20 updates
    first, last = kept["10"]["head.5.weight"], kept["20"]["head.5.weight"]
    assert not torch.equal(first, last)


def test_subsets_are_the_same_for_every_method(built):
    subsets = {path.stem: json.loads(path.read_text())["seeds"]["0"]["subset"]
               for path in (built / "reports/metrics/policies").glob("*_n16.json")}
    # BC, VPT-BC at 2 L, the LA policy scored at 2 L, Prompt-DTLA in its three recipes; and without
    # the prior VPT-BC at 2 L, the LA policy at 2 L and Prompt-DTLA in both recipes; the reading recipe
    # and its one tiny leave-one-out variant.
    assert len(subsets) == 16 and len({json.dumps(s, sort_keys=True) for s in subsets.values()}) == 1


# The stages downstream of a decoder at Table 5's L, prior and vanilla: Prompt-DTLA (every recipe)
# and the shift conditions played by its models.
PROMPT_DTLA = {"prompt_dtla@16", "prompt_dtla_paper@16", "prompt_dtla_turned@16",
               f"prompt_dtla_no_prior@{NO_PRIOR_K}-16", f"prompt_dtla_paper_no_prior@{NO_PRIOR_K}-16",
               "prompt_shift@16", "prompt_shift_paper@16", "prompt_shift_turned@16",
               "prompt_dtla_claims@16", "prompt_shift_claims@16",
               "prompt_dtla_reading@16", "prompt_shift_reading@16",  # the reading study (tiny: one variant)
               "prompt_dtla_reading_study@ball-16", "prompt_shift_reading_study@ball-16"}


def test_lam_param_change_reruns_the_lam_and_downstream_only(built):
    codes = GRID_PARAMS["lam"]["num_codes"]
    with changed_param(built, "lam", "num_codes", codes // 2):
        # The vanilla LAMs take their K from no_prior.lam_num_codes, not from lam.num_codes.
        assert would_run(built) == {"lam", "decoder@2", "decoder@4", "la_policy@16",
                                    "la_policy_eval@2-16", "la_policy_eval@4-16", "report"} | PROMPT_DTLA - {
                                    f"prompt_dtla_no_prior@{NO_PRIOR_K}-16", f"prompt_dtla_paper_no_prior@{NO_PRIOR_K}-16"}


def test_an_expert_or_dataset_param_reruns_every_seeds_replicate(built):
    """Every model of every seed reads its seed's expert's data: a change of either reruns all."""
    report_dag = {stage for edge in _EDGES.setdefault(built, dag_edges(built, "report")) for stage in edge} - {GATE}
    assert {"expert", "dataset", "lam", "control_prompts", "prompt_dtla_claims@16"} <= report_dag
    with changed_param(built, "expert", "entropy_coef", 0.02):
        assert would_run(built) == report_dag
    # The wrong-prompt controls are played by the expert on the evaluation's own episodes
    # (policies.eval_seed), so the dataset's seed leaves them; every model of every seed reruns.
    with changed_param(built, "dataset", "seed", 1):
        assert would_run(built) == report_dag - {"expert", "control_prompts"}


def test_prompt_dtla_param_reruns_only_prompt_dtla_and_the_report(built):
    with changed_param(built, "prompt_dtla", "dropout", 0.2):
        assert would_run(built) == PROMPT_DTLA | {"report"}


def test_decoder_param_change_reruns_no_lam(built):
    with changed_param(built, "decoder", "learning_rate", 1.0e-3):
        # The LA policy trains on the LAM's latents; only its evaluation reads a decoder.
        k = NO_PRIOR_K
        assert would_run(built) == {"decoder@2", "decoder@4", f"decoder_no_prior@{k}-2", f"decoder_no_prior@{k}-4",
                                    "la_policy_eval@2-16", "la_policy_eval@4-16", f"la_policy_eval_no_prior@{k}-2-16",
                                    f"la_policy_eval_no_prior@{k}-4-16", "report"} | PROMPT_DTLA


def test_table5_labelled_size_reruns_only_what_reads_it(built):
    # Every L of Tables 1, 3 and 4 holds both seed lists: only Prompt-DTLA (its decoder's L) reruns.
    with changed_param(built, "policies", "table5_n_labelled", 2):
        assert would_run(built) == PROMPT_DTLA | {"report"}


def test_a_new_n_leaves_every_built_stage_up_to_date(built):
    """A second N on the policy grid: DVC names as out of date only the new N's stages (they have
    no lock entry yet), the report and the params gate, which read every list; every built stage
    tracks only its own N (what `dvc repro` would run is what `dvc status` names)."""
    before = set(yaml.safe_load((built / "dvc.lock").read_text())["stages"])
    with changed_params(built, NEW_N):
        stages = set(run(["dvc", "stage", "list", "--all", "--name-only"], built).stdout.split())
        new = stages - before
        assert {"bc@8", "prompt_dtla@8", "la_policy@8", "vpt_bc@2-8", "vpt_bc@4-8", "la_policy_eval@4-8",
                f"la_policy_no_prior@{NO_PRIOR_K}-8"} <= new
        assert all(name.endswith("-8") or name.endswith("@8") for name in new), sorted(new)
        status = set(json.loads(run(["dvc", "status", "--json", "--with-deps", "report"], built).stdout))
        assert status == new | {GATE, "report"}, sorted(status ^ (new | {GATE, "report"}))


def test_a_new_table1_grid_point_reruns_only_the_report(built, tmp_path):
    """A labelled size that no policy uses: once its new decoder and IDM stages are built, only
    the report is out of date (``dvc status`` sees a changed folder only once it exists)."""
    repo = copy_repo(built, tmp_path / "repo")
    run(["dvc", "repro"], repo)  # the stages outside report's DAG too (the figures, the Minari export)
    with changed_param(repo, "labelled", "n_trajectories", [2, 4, 6]):
        run(["dvc", "repro", "-s", "decoder@6", "idm@6", f"decoder_no_prior@{NO_PRIOR_K}-6", "idm_no_prior@6"], repo)
        status = json.loads(run(["dvc", "status", "--json"], repo).stdout)
        assert set(status) - {GATE} == {"report"}, status


def test_decoder_without_its_lam_stops_with_one_line(tmp_path):
    """A missing LAM model is refused before any work: one line, exit code 2."""
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(tiny_params(), sort_keys=False))
    result = run(["python", "-m", "dtla.stages.decoder", "--n-labelled", "2"], tmp_path, check=False)
    assert result.returncode == 2
    assert result.stderr.strip() == ("error: model file data/lam/seed_0/model.pt is missing: "
                                     "run the stage that makes it (`dvc repro`)")
    bad_grid = run(["python", "-m", "dtla.stages.idm", "--n-labelled", "3"], tmp_path, check=False)
    assert bad_grid.returncode == 2 and "--n-labelled 3 is not in params.yaml's list [2, 4]" in bad_grid.stderr
