"""``params-paper.yaml``: the paper's budgets, valid, and runnable.

It must hold the step counts and evaluation schedule of paper Table 2 and appendix A.2 for
every stage, differ from ``params.yaml`` in nothing else, validate, and run: its tiny twin
(the same file with every step count, episode count and data size shrunk by
:func:`tiny_twin`, its recipe kept) goes through ``dvc repro`` end to end.
"""

from __future__ import annotations

from typing import Any

import pytest
import yaml

from conftest import REPO_ROOT, TINY_OVERRIDES, deep_update, downstream, run, stages_run
from dtla.config import load_params, parse_params
from dtla.training.evaluation import checkpoint_steps
from reliability_pipeline import PIPELINE_OVERRIDES, built_pipeline, copy_repo, pipeline_stages

PAPER_FILE = REPO_ROOT / "params-paper.yaml"

# Paper Table 2 and appendix A.2, key by key.
PAPER_VALUES: dict[str, Any] = {
    "expert.total_env_steps": 20_000_000,  # the authors' PPO: 20M frames
    "lam.train_steps": 50_000,  # Table 2: 50k LAM updates ...
    "lam.warmup_steps": 10_000,  # ... with 10k warm-up
    "labelled.max_steps": 10_000,  # Table 2: 10k decoder updates
    "labelled.patience": 200,  # = max_steps / eval_every: no early stop before 10k
    "policy_mlp.train_steps": 25_000,  # A.2: 25k policy updates, for every N
    "policy_mlp.min_train_steps": 25_000,
    "policy_mlp.steps_per_trajectory": 1000.0,
    "prompt_dtla.train_steps": 50_000,  # A.2: 50k transformer updates, for every N
    "prompt_dtla.min_train_steps": 50_000,
    "prompt_dtla.steps_per_trajectory": 1000.0,
    "policies.eval_checkpoints": 20,  # A.2: 20 evaluations ...
    "policies.eval_episodes": 50,  # ... of 50 rollouts
    "policy_mlp.augmentation.colour_permutation": False,  # the paper trains without augmentation
    "policy_mlp.augmentation.rotation": False,
    "prompt_dtla.augmentation.colour_permutation": False,
    "prompt_dtla.augmentation.rotation": False,
    "prompt_dtla.stitch_across_tasks": False,  # Algorithm 1: trajectories of one task
    "prompt_dtla.learning_rate": 3.0e-4,  # Table 2
    "prompt_dtla.n_heads": 4,  # Table 2 says 3, which does not divide the width 128
    "prompt_dtla.embedding_dim": 128,
}


def flatten(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            flat.update(flatten(value, f"{prefix}{key}."))
        else:
            flat[prefix + key] = value
    return flat


def paper_params() -> dict[str, Any]:
    return yaml.safe_load(PAPER_FILE.read_text())


def tiny_twin(params: dict[str, Any]) -> dict[str, Any]:
    """``params`` with every step count, episode count and data size shrunk to seconds (the shared
    tiny pipeline's budgets: tests/reliability_pipeline.py), and the rest (the recipe:
    augmentation, widths, heads) kept. The paper's "every N trains for train_steps" and "no early
    stop" survive the shrinking."""
    twin = deep_update(deep_update(params, TINY_OVERRIDES), PIPELINE_OVERRIDES)
    for section in ("policy_mlp", "prompt_dtla"):
        twin[section]["min_train_steps"] = twin[section]["train_steps"]
    twin["labelled"]["patience"] = twin["labelled"]["max_steps"] // twin["labelled"]["eval_every"]
    return twin


def test_paper_params_validate():
    params = load_params(PAPER_FILE)
    assert params.lam.train_steps == 50_000


def test_paper_params_hold_the_papers_budgets():
    flat = flatten(paper_params())
    assert {key: flat[key] for key in PAPER_VALUES} == PAPER_VALUES
    params = load_params(PAPER_FILE)
    for config, steps in ((params.policy_mlp, 25_000), (params.prompt_dtla, 50_000)):
        assert {n: config.steps_for(n) for n in params.policies.n_unlabelled} == {
            n: steps for n in params.policies.n_unlabelled}
    # 20 evaluations spread over training, the last at the end (paper A.2).
    for steps in (params.policy_mlp.train_steps, params.prompt_dtla.train_steps):
        schedule = checkpoint_steps(steps, params.policies.eval_checkpoints)
        assert len(schedule) == 20 and schedule[-1] == steps and schedule[0] == steps // 20


def test_paper_params_differ_from_the_defaults_only_in_budgets():
    paper, default = flatten(paper_params()), flatten(yaml.safe_load((REPO_ROOT / "params.yaml").read_text()))
    assert paper.keys() == default.keys()
    differing = {key for key in paper if paper[key] != default[key]}
    assert differing <= set(PAPER_VALUES), sorted(differing - set(PAPER_VALUES))


def test_tiny_twin_keeps_the_recipe_and_shrinks_the_budgets():
    twin = tiny_twin(paper_params())
    parse_params(twin)
    flat, paper = flatten(twin), flatten(paper_params())
    for key, value in PAPER_VALUES.items():
        if isinstance(value, bool) or key.endswith(("n_heads", "embedding_dim")):
            assert flat[key] == value, key
    assert flat["lam.train_steps"] < 100 and flat["policy_mlp.train_steps"] < 100
    assert flat["prompt_dtla.min_train_steps"] == flat["prompt_dtla.train_steps"]
    assert flat["policy_mlp.min_train_steps"] == flat["policy_mlp.train_steps"]
    assert {key for key in paper if paper[key] != flat[key]} >= {"lam.train_steps", "expert.total_env_steps"}


# The stages whose params the paper's file changes beyond its budgets: the policies' recipes
# (no augmentation, stitching within tasks, Table 2's learning rate, a fixed number of updates).
POLICY_GROUPS = {"bc", "vpt_bc", "la_policy", "la_policy_eval", "prompt_dtla", "prompt_dtla_paper", "prompt_dtla_turned",
                 "vpt_bc_no_prior",
                 "la_policy_no_prior", "la_policy_eval_no_prior", "prompt_dtla_no_prior", "prompt_dtla_paper_no_prior",
                 "prompt_dtla_reading", "prompt_dtla_reading_study"}  # ours with the reading levers: its recipe too
# Their twins on the claims' seeds (claims.seeds), at the claims' cells: the same recipes.
POLICY_GROUPS |= {f"{group}_claims" for group in ("bc", "vpt_bc", "vpt_bc_no_prior", "la_policy", "la_policy_eval",
                                                  "la_policy_no_prior", "la_policy_eval_no_prior", "prompt_dtla")}


@pytest.mark.slow
def test_tiny_twin_of_the_paper_params_runs_end_to_end(tmp_path_factory):
    """In a copy of the shared tiny pipeline, whose budgets the twin has: the stages that the
    paper's recipe changes run on the twin's params, and DVC finds the others (the expert, the
    dataset, the LAMs, IDMs and decoders: the same params) up to date; then every stage of the
    DAG is in the lock and nothing is left to run."""
    repo = copy_repo(built_pipeline(tmp_path_factory), tmp_path_factory.mktemp("paper") / "repo")
    (repo / "params.yaml").write_text(yaml.safe_dump(tiny_twin(paper_params()), sort_keys=False))
    ran = stages_run(run(["dvc", "repro"], repo).stdout)
    policies = {spec.name for spec in pipeline_stages() if spec.group in POLICY_GROUPS}
    # Their dependants may be up to date where a model came out unchanged (the paper's recipe is
    # prompt_dtla_paper's already), so the shift stage that reads only it need not run.
    assert policies | {"validate_params", "report"} <= ran <= {"validate_params"} | downstream(policies, repo), sorted(ran)
    lock = yaml.safe_load((repo / "dvc.lock").read_text())
    assert set(lock["stages"]) == {spec.name for spec in pipeline_stages()}
    assert "Data and pipelines are up to date." in run(["dvc", "status"], repo).stdout
