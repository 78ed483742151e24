"""The two seed lists: ``seeds`` over the whole grid, ``claims.seeds`` in the claims' cells (every
Table 1, 3 and 4 stage trains both side by side; Prompt-DTLA's claim cells have their own stages),
and ``num_workers: auto``. Paths, the report's list of files and the worker counts, against values
worked out by hand; the pipeline end to end is tests/test_pipeline.py's."""

from __future__ import annotations

from pathlib import Path

import pytest

from dtla.config import Params, ParamsError, parse_params
from dtla.training import outputs as out
from dtla.training.parallel import resolve_workers, threads_per_job
from conftest import tiny_params


@pytest.mark.parametrize("n_jobs, cores, workers", [
    (3, 2, 3),    # the committed run's three seeds on two cores: three at once, as measured best
    (3, 16, 3),   # never more processes than seeds
    (1, 2, 1),    # a lone seed: one process (one thread, below)
    (2, 2, 2),
    (7, 2, 4),    # three would leave the seventh alone on two threads: four, then three
    (7, 16, 7),   # a workstation: all seven at once
    (10, 2, 5),   # three and four both leave a short round with spare threads: two rounds of five
    (10, 16, 10),
])
def test_auto_workers_follow_the_machine_and_keep_one_thread_per_seed(n_jobs, cores, workers):
    assert resolve_workers("auto", n_jobs, cores) == workers
    assert threads_per_job(n_jobs, workers, cores) == [1] * n_jobs


def test_a_worker_count_is_taken_as_it_is():
    assert resolve_workers(2, 7, cores=16) == 2 and resolve_workers(1, 3, cores=2) == 1


def test_default_params_train_ten_seeds_in_the_claims_cells():
    params = Params()
    assert params.seeds + params.claims.seeds == list(range(10))
    assert params.claims.n_unlabelled == [min(params.policies.n_unlabelled), max(params.policies.n_unlabelled)]
    assert all(section.num_workers == "auto" for section in (params.expert, params.lam, params.labelled,
                                                             params.policies))


def test_claims_paths_mirror_the_layout():
    claims, k60 = out.CLAIMS, out.no_prior(60)
    assert out.expert_model(3, claims) == Path("data/claims/expert/seed_3/model.pt")
    assert out.expert_metrics(claims) == Path("reports/metrics/claims/expert.json")
    assert out.expert_live_dir(3, claims) == Path("reports/claims/expert/seed_3")
    assert out.train_trajectories(3, claims) == Path("data/claims/dataset/seed_3/train.npz")
    assert out.control_prompts("GoToDoorNew", 3, claims) == Path("data/claims/control_prompts/seed_3/GoToDoorNew.npz")
    assert out.lam_model(3, k60, claims) == Path("data/claims/lam_no_prior/k60/seed_3/model.pt")
    assert out.lam_live_dir(3, k60, claims) == Path("reports/claims/lam_no_prior/k60/seed_3")
    assert out.lam_metrics(3, replicates=claims) == Path("reports/metrics/claims/lam/seed_3.json")
    assert out.action_model("decoder", 3, 20, k60, claims) == Path("data/claims/decoder_no_prior/k60/n20/seed_3.pt")
    assert out.table1_metrics("idm", 3, 20, out.no_prior(), claims) == Path(
        "reports/metrics/claims/table1/idm_no_prior_n20/seed_3.json")
    assert out.policy_metrics("la_policy", 1000, 20, k60, claims) == Path(
        "reports/metrics/claims/policies/la_policy_no_prior_k60_l20_n1000.json")
    assert out.la_policy_checkpoints(50, 3, replicates=claims) == Path(
        "data/claims/policies/la_policy_n50/seed_3_checkpoints.pt")
    assert out.shift_metrics("prompt_dtla", 1000, claims) == Path("reports/metrics/claims/prompt_shift/prompt_dtla_n1000.json")
    # The seeds' own paths are those of before: their files, their stages' outs.
    assert out.expert_model(0) == Path("data/expert/seed_0/model.pt")
    assert out.policy_metrics("bc", 50) == Path("reports/metrics/policies/bc_n50.json")


def test_the_report_lists_every_seed_of_every_cell():
    params = Params()
    policy_files = out.policy_metrics_files(params)
    claims_files = [path for path in policy_files if path.parts[2] == "claims"]
    # Every cell of Tables 3-4 and BC: BC at 4 N, VPT-BC with and without the prior at 2 L x 4 N, the
    # LA policy with the prior and at K = 60 at 2 L x 4 N (4 + 16 + 16 = 36), and Prompt-DTLA at
    # N = 50 and 1,000: 38 files, each every claim seed's rows.
    assert len(claims_files) == 4 + 2 * 8 + 2 * 8 + 2
    assert Path("reports/metrics/claims/policies/vpt_bc_no_prior_l10_n100.json") in claims_files
    assert Path("reports/metrics/claims/policies/prompt_dtla_n50.json") in claims_files
    assert Path("reports/metrics/claims/policies/prompt_dtla_n100.json") not in claims_files
    assert len(policy_files) - len(claims_files) == len(out.policy_grid(params))
    table1 = out.table1_metrics_files(params)
    claims_table1 = [path for path in table1 if path.parts[2] == "claims"]
    # Decoder, IDM, the decoders of the K = 60 and K = 6 LAMs and the plain IDM at every n of 5:
    # seeds 0-2 and seeds 3-9 alike.
    assert len(claims_table1) == (2 + 2 + 1) * 7 * 5
    assert len(table1) - len(claims_table1) == (2 + 2 + 1) * 3 * 5
    assert {path.name for path in claims_table1} == {f"seed_{s}.json" for s in range(3, 10)}
    assert {path.parent.name for path in claims_table1} == {
        f"{kind}_n{n}" for n in (10, 15, 20, 50, 75)
        for kind in ("decoder", "idm", "decoder_no_prior_k60", "decoder_no_prior_k6", "idm_no_prior")}


def test_a_stage_of_both_lists_trains_every_seed_and_writes_each_under_its_root():
    params = Params()
    assert out.ALL.seeds(params) == list(range(10)) and out.SEEDS.seeds(params) == [0, 1, 2]
    stage = out.replicate_params(params, out.ALL)
    assert stage.seeds == list(range(10)) and stage.claims.seeds == params.claims.seeds
    layouts = out.ALL.layouts(stage)
    assert [layouts[s] for s in range(10)] == [out.BASE] * 3 + [out.CLAIMS] * 7
    assert out.CLAIMS_ONLY.layouts(out.replicate_params(params, out.CLAIMS_ONLY)) == {s: out.CLAIMS for s in range(3, 10)}
    groups = out.by_list(out.ALL, layouts, [9, 0, 4, 2], int)
    assert groups == [(out.BASE, [0, 2]), (out.CLAIMS, [9, 4])]
    # No claim seeds: a stage of both lists trains seeds and writes an empty claims list.
    quick = parse_params(tiny_params({"claims": {"seeds": []}}))
    assert out.ALL.seeds(quick) == quick.seeds
    assert out.by_list(out.ALL, out.ALL.layouts(quick), quick.seeds, int) == [(out.BASE, quick.seeds), (out.CLAIMS, [])]
    assert out.ALL.stage_suffix() == "" and out.CLAIMS_ONLY.stage_suffix() == "_claims"


@pytest.mark.parametrize("override, expected", [
    ({"claims": {"seeds": [1, 3]}}, "claims.seeds = [1, 3] repeats seeds [1]"),
    ({"expert": {"num_workers": "3"}}, "expert.num_workers = '3': allowed: auto"),
])
def test_bad_seed_lists_and_worker_counts_are_refused(override, expected):
    with pytest.raises(ParamsError, match=expected.replace("[", r"\[").replace("]", r"\]")):
        parse_params(tiny_params(override))


def _as_claims(value):
    """A base stage's field as its ``<stage>_claims`` twin must hold it: the claims' seed list, the
    paths under ``data/claims/``, ``reports/metrics/claims/`` and ``reports/claims/``."""
    if isinstance(value, list):
        return [_as_claims(item) for item in value]
    if isinstance(value, dict):
        return {_as_claims(key): _as_claims(item) for key, item in value.items()}
    if value == "seeds":
        return "claims.seeds"
    if value == "data/params_valid.txt":  # the one gate of params.yaml
        return value
    for base, claims in (("data/", "data/claims/"), ("reports/metrics/", "reports/metrics/claims/"),
                         ("reports/", "reports/claims/")):
        if isinstance(value, str) and value.startswith(base):
            return claims + value.removeprefix(base)
    return value


def test_every_claims_stage_is_its_twin_with_the_claims_seeds():
    """dvc.yaml spells each ``<stage>_claims`` out (DVC has no stage templates): it must stay its twin
    above, field by field, but for ``--replicates claims``, the paths and seed list of the claims and
    its matrix (the claims' cells only), so that a dependency added to one is never missing from the
    other."""
    stages = _dvc_stages()
    twins = [name for name in stages if name.endswith("_claims")]
    assert sorted(twins) == ["prompt_dtla_claims", "prompt_shift_claims"]  # Prompt-DTLA's claim cells
    for name in twins:
        base, claims = stages[name.removesuffix("_claims")], stages[name]
        assert claims["cmd"] == base["cmd"] + " --replicates claims", name
        for field in ("deps", "params", "outs", "plots", "metrics"):
            assert claims.get(field) == _as_claims(base.get(field)), (name, field)
        assert set(claims) - {"matrix"} == set(base) - {"matrix"}, name


# The stages that train both seed lists side by side: every Table 1, 3 and 4 cell, and what they read.
BOTH_LISTS = {"expert", "dataset", "control_prompts", "lam", "lam_no_prior", "decoder", "idm", "decoder_no_prior",
              "idm_no_prior", "bc", "vpt_bc", "vpt_bc_no_prior", "la_policy", "la_policy_eval", "la_policy_no_prior",
              "la_policy_eval_no_prior"}


def _dvc_stages() -> dict:
    import yaml

    return yaml.safe_load((Path(__file__).resolve().parents[1] / "dvc.yaml").read_text())["stages"]


def _paths(field) -> list[str]:
    return [next(iter(item)) if isinstance(item, dict) else item for item in field or []]


def test_a_stage_of_both_lists_tracks_both_and_has_each_lists_files():
    """``--replicates all``: the stage lists ``seeds`` and ``claims.seeds``, and every file of ``data/``
    it reads or writes, and every ``reports/`` out, beside its ``claims/`` twin (the claim seeds' files
    under their own root); no other stage names the claims' list or its files but the claims' own."""
    stages = _dvc_stages()
    both = {name for name, stage in stages.items() if stage["cmd"].endswith(" --replicates all")}
    assert both == BOTH_LISTS
    for name, stage in stages.items():
        claims_paths = [path for field in ("deps", "outs", "plots") for path in _paths(stage.get(field))
                        if "/claims/" in path or path.startswith("data/claims")]
        if name in both:
            assert {"seeds", "claims.seeds"} <= set(stage["params"]), name
            for field in ("deps", "outs", "plots"):
                paths = [p for p in _paths(stage.get(field)) if p != "data/params_valid.txt"
                         and p.startswith(("data/", "reports/"))]
                own = [p for p in paths if _as_claims(p) != p and "claims/" not in p]
                assert sorted(set(paths) - set(own)) == sorted(_as_claims(own)), (name, field)
        elif not name.endswith("_claims"):
            assert "claims.seeds" not in stage.get("params", []) and not claims_paths, name
