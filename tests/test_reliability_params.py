"""Bad input stops a stage before any work, with one clear line.

Each case of the list below is checked twice: by :func:`parse_params` (fast, every case and
its variants) and by running real stage commands in a tiny repository whose every output
already exists, which must come out of the failed run byte for byte untouched.
"""

from __future__ import annotations

import shlex
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml
from pydantic import BaseModel

import dtla  # noqa: F401  (registers the env ids)
from conftest import deep_update, run
from dtla.config import Params, ParamsError, Paths, load_params, parse_params
from dtla.data.trajectories import FORMAT_VERSION, DataError, TrajectoryStore
from dtla.envs import ENV_NAMES, all_tasks
from dtla.training.checkpoints import CHECKPOINT_FORMAT_VERSION, load_checkpoint
from stage_runner import run_module
from reliability_pipeline import (
    PIPELINE_PARAMS, StageSpec, built_pipeline, copy_repo, file_hashes, one_stage_per_group, stage,
)

# (id, override of the valid tiny params, what the one-line error must contain:
#  the key, the value and what is allowed).
BAD_PARAMS: list[tuple[str, dict[str, Any], list[str]]] = [
    ("expert-learning-rate-zero", {"expert": {"learning_rate": 0.0}},
     ["expert.learning_rate = 0.0", "greater than 0"]),
    ("expert-learning-rate-negative", {"expert": {"learning_rate": -1e-3}},
     ["expert.learning_rate = -0.001", "greater than 0"]),
    ("empty-seed-list", {"seeds": []}, ["seeds = []", "at least 1 item"]),
    ("expert-entropy-negative", {"expert": {"entropy_coef": -0.05}},
     ["expert.entropy_coef = -0.05", "greater than or equal to 0"]),
    ("expert-bar-above-one", {"expert": {"min_success_rate": 1.5}},
     ["expert.min_success_rate = 1.5", "less than or equal to 1"]),
    ("expert-bar-negative", {"expert": {"min_fraction_of_optimal": -0.1}},
     ["expert.min_fraction_of_optimal = -0.1", "greater than or equal to 0"]),
    ("expert-attempts-zero", {"expert": {"max_attempts": 0}},
     ["expert.max_attempts = 0", "greater than or equal to 1"]),
    ("expert-workers-zero", {"expert": {"num_workers": 0}},
     ["expert.num_workers = 0", "allowed: auto", "or an integer in 1..64"]),
    ("lam-workers-word", {"lam": {"num_workers": "all"}},
     ["lam.num_workers = 'all'", "allowed: auto", "or an integer in 1..64"]),
    ("labelled-workers-too-many", {"labelled": {"num_workers": 65}},
     ["labelled.num_workers = 65", "or an integer in 1..64"]),
    ("policies-workers-bool", {"policies": {"num_workers": True}},
     ["policies.num_workers = True", "or an integer in 1..64"]),
    ("expert-workers-float", {"expert": {"num_workers": 2.0}},
     ["expert.num_workers = 2.0", "or an integer in 1..64"]),
    ("claims-seed-negative", {"claims": {"seeds": [3, -1]}},
     ["claims.seeds.1 = -1", "greater than or equal to 0"]),
    ("claims-seed-repeated", {"claims": {"seeds": [3, 3]}}, ["claims.seeds = [3, 3] must not repeat a value"]),
    ("claims-seed-in-seeds", {"claims": {"seeds": [0, 3]}},
     ["claims.seeds = [0, 3] repeats seeds [0] of seeds = [0]", "allowed: seeds not in seeds"]),
    ("claims-n-not-in-grid", {"claims": {"n_unlabelled": [8]}},
     ["claims.n_unlabelled = [8] has N = [8]", "allowed: values of policies.n_unlabelled [16]"]),
    ("claims-shift-n-untrained", {"claims": {"prompt_shift_n_unlabelled": [8]}},
     ["claims.prompt_shift_n_unlabelled = [8] has N = [8]",
      "allowed: values in both claims.n_unlabelled and prompt_shift.prompt_dtla_n_unlabelled ([16])"]),
    ("shift-episodes-zero", {"prompt_shift": {"episodes": 0}},
     ["prompt_shift.episodes = 0", "greater than or equal to 1"]),
    ("claims-alpha-above-half", {"claims": {"alpha": 0.5}}, ["claims.alpha = 0.5", "less than 0.5"]),
    ("claims-margin-zero", {"claims": {"margin_return": 0.0}}, ["claims.margin_return = 0.0", "greater than 0"]),
    ("claims-seeds-cap-one", {"claims": {"max_seeds_needed": 1}},
     ["claims.max_seeds_needed = 1", "greater than or equal to 2"]),
    ("shift-n-not-trained", {"prompt_shift": {"prompt_dtla_n_unlabelled": [8]}},
     ["prompt_shift.prompt_dtla_n_unlabelled has [8]", "allowed: values of prompt_dtla.n_unlabelled [16]"]),
    ("reading-hidden-ball-share-above-one", {"prompt_dtla_reading": {"hidden_ball_share": 1.5}},
     ["prompt_dtla_reading.hidden_ball_share = 1.5", "less than or equal to 1"]),
    ("reading-ball-shares-above-one", {"prompt_dtla_reading": {"hidden_ball_share": 0.75, "conflicting_ball_share": 0.5}},
     ["prompt_dtla_reading.hidden_ball_share + conflicting_ball_share = 0.75 + 0.5 exceeds 1", "allowed: a sum in 0..1"]),
    ("reading-conflicting-ball-share-negative", {"prompt_dtla_reading": {"conflicting_ball_share": -0.1}},
     ["prompt_dtla_reading.conflicting_ball_share = -0.1", "greater than or equal to 0"]),
    ("reading-colour-head-weight-negative", {"prompt_dtla_reading": {"colour_head_weight": -1.0}},
     ["prompt_dtla_reading.colour_head_weight = -1.0", "greater than or equal to 0"]),
    ("reading-selection-weight-negative", {"prompt_dtla_reading": {"selection_conflict_weight": -0.5}},
     ["prompt_dtla_reading.selection_conflict_weight = -0.5", "greater than or equal to 0"]),
    ("reading-weight-decay-too-large", {"prompt_dtla_reading": {"weight_decay": 11}},
     ["prompt_dtla_reading.weight_decay = 11", "less than or equal to 10"]),
    ("reading-learning-rate-zero", {"prompt_dtla_reading": {"learning_rate": 0}},
     ["prompt_dtla_reading.learning_rate = 0", "greater than 0"]),
    ("reading-colour-pairs-not-bool", {"prompt_dtla_reading": {"colour_pairs": "maybe"}},
     ["prompt_dtla_reading.colour_pairs = 'maybe'", "valid boolean"]),
    ("reading-prompted-loss-not-bool", {"prompt_dtla_reading": {"prompted_loss": "sometimes"}},
     ["prompt_dtla_reading.prompted_loss = 'sometimes'", "valid boolean"]),
    ("reading-unknown-variant", {"prompt_dtla_reading": {"leave_one_out": ["ballz"]}},
     ["prompt_dtla_reading.leave_one_out.0 = 'ballz'", "'ball', 'door_pairs', 'full_loss', 'no_colour_head' or "
      "'return_selection'"]),
    ("reading-variant-repeated", {"prompt_dtla_reading": {"leave_one_out": ["ball", "ball"]}},
     ["prompt_dtla_reading.leave_one_out = ['ball', 'ball'] must not repeat a variant", "allowed: each of ball"]),
    ("reading-n-beyond-dataset", {"prompt_dtla_reading": {"n_unlabelled": [100]}},
     ["prompt_dtla_reading.n_unlabelled = [100]", "allowed: each value in 2..48"]),
    ("reading-hidden-ball-with-pair-idm", {"lam": {"idm_input": "pair"}},
     ["prompt_dtla_reading.hidden_ball_share = 0.5 needs lam.idm_input = difference",
      "allowed: hidden_ball_share 0, or idm_input difference"]),
    ("turn-probability-above-one", {"prompt_dtla": {"turned_recipe_turn_probability": 1.5}},
     ["prompt_dtla.turned_recipe_turn_probability = 1.5", "less than or equal to 1"]),
    ("zero-evaluation-rollouts", {"expert": {"eval_episodes": 0}},
     ["expert.eval_episodes = 0", "greater than or equal to 1"]),
    ("one-trajectory-per-task", {"dataset": {"trajectories_per_task": 1, "n_trajectories": 12}},
     ["dataset.trajectories_per_task = 1", "greater than or equal to 2"]),
    ("more-labelled-than-dataset", {"labelled": {"n_trajectories": [4, 60]}},
     ["labelled.n_trajectories = [4, 60]", "dataset.n_trajectories = 48", "each value in 2..48"]),
    ("unknown-expert-key", {"expert": {"typo": 1}},
     ["unknown key 'expert.typo' = 1", "allowed in expert:", "eval_episodes"]),
    ("unknown-top-level-key", {"typo": 1}, ["unknown key 'typo' = 1", "allowed in params.yaml:", "seeds"]),
    ("wrong-type", {"expert": {"num_envs": "4"}}, ["expert.num_envs = '4'", "valid integer"]),
    ("unknown-device", {"device": "tpu"}, ["device = 'tpu'", "'auto', 'cpu' or 'cuda'"]),
    ("lam-num-codes-zero", {"lam": {"num_codes": 0}}, ["lam.num_codes = 0", "greater than or equal to 1"]),
    ("lam-num-codes-negative", {"lam": {"num_codes": -4}}, ["lam.num_codes = -4", "greater than or equal to 1"]),
    ("lam-num-codes-float", {"lam": {"num_codes": 2.5}}, ["lam.num_codes = 2.5", "valid integer"]),
    ("lam-num-codes-string", {"lam": {"num_codes": "60"}}, ["lam.num_codes = '60'", "valid integer"]),
    ("lam-num-codes-bool", {"lam": {"num_codes": True}}, ["lam.num_codes = True", "valid integer"]),
    ("lam-code-dim-zero", {"lam": {"code_dim": 0}}, ["lam.code_dim = 0", "greater than or equal to 1"]),
    ("lam-learning-rate-zero", {"lam": {"learning_rate": 0.0}}, ["lam.learning_rate = 0.0", "greater than 0"]),
    ("lam-unknown-key", {"lam": {"typo": 1}}, ["unknown key 'lam.typo' = 1", "allowed in lam:", "num_codes"]),
    ("policy-mlp-learning-rate-zero", {"policy_mlp": {"learning_rate": 0.0}},
     ["policy_mlp.learning_rate = 0.0", "greater than 0"]),
    ("heads-do-not-divide-width", {"prompt_dtla": {"n_heads": 3}},
     ["prompt_dtla.n_heads = 3 must divide prompt_dtla.embedding_dim = 128"]),
    ("policy-l-without-decoder", {"policies": {"n_labelled": [3], "table5_n_labelled": 3}},
     ["L = 3", "labelled.n_trajectories = [2, 4]", "allowed: one of those"]),
    ("figure-n-not-in-grid", {"policies": {"figure_n_unlabelled": 7}},
     ["policies.figure_n_unlabelled = 7 must be one of policies.n_unlabelled = [16]"]),
    ("one-final-evaluation-episode", {"policies": {"final_eval_episodes": 1}},
     ["policies.final_eval_episodes = 1", "greater than or equal to 2"]),
    ("min-steps-above-max", {"prompt_dtla": {"min_train_steps": 50}},
     ["min_train_steps = 50 must be <= train_steps = 20"]),
    ("prompt-dtla-without-a-baseline-n", {"prompt_dtla": {"n_unlabelled": [8]}},
     ["prompt_dtla.n_unlabelled = [8] lacks N = [16] of policies.n_unlabelled = [16]",
      "allowed: a list that holds every N of policies.n_unlabelled"]),
    ("more-unlabelled-than-dataset", {"policies": {"n_unlabelled": [16, 100]}},
     ["policies.n_unlabelled = [16, 100]", "dataset.n_trajectories = 48", "each value in 2..48"]),
    ("one-trajectory-per-task-for-the-paper-recipe", {"policies": {"min_trajectories_per_task": 1}},
     ["policies.min_trajectories_per_task = 1", "prompt_dtla.stitched_trajectories = 2",
      "paper_recipe_n_unlabelled", "no_prior.prompt_dtla_n_unlabelled", "allowed: min_trajectories_per_task >= 2"]),
    ("no-prior-policy-k-without-its-lam", {"no_prior": {"lam_num_codes": [6], "policy_num_codes": [60]}},
     ["no_prior.policy_num_codes = [60]", "K = [60]", "no_prior.lam_num_codes = [6]",
      "allowed: values of no_prior.lam_num_codes"]),
    ("no-prior-codes-zero", {"no_prior": {"lam_num_codes": [0]}}, ["no_prior.lam_num_codes", "0"]),
    ("no-prior-without-a-lam", {"no_prior": {"lam_num_codes": [], "policy_num_codes": []}},
     ["no_prior.lam_num_codes", "at least 1"]),
    ("no-prior-n-above-dataset", {"no_prior": {"prompt_dtla_n_unlabelled": [100]}},
     ["no_prior.prompt_dtla_n_unlabelled = [100]", "dataset.n_trajectories = 48", "each value in 2..48"]),
    ("validation-fraction-zero", {"env": {"validation_fraction": 0.0}},
     ["env.validation_fraction = 0.0", "greater than 0"]),
    ("validation-fraction-one", {"env": {"validation_fraction": 1.0}},
     ["env.validation_fraction = 1.0", "less than 1"]),
    ("validation-fraction-an-integer", {"env": {"validation_fraction": 0}}, ["env.validation_fraction = 0"]),
    ("validation-seed-negative", {"env": {"validation_seed": -1}},
     ["env.validation_seed = -1", "greater than or equal to 0"]),
    # The tiny params' 6 GoToDoorNew tasks: 0.05 of them rounds to no validation task, 0.95 to no test task.
    ("no-validation-task", {"env": {"validation_fraction": 0.05}},
     ["env.validation_fraction = 0.05 of dataset.new_tasks = 6 tasks gives 0 validation and 6 test tasks",
      "allowed: a fraction leaving at least one of each"]),
    ("no-test-task", {"env": {"validation_fraction": 0.95}},
     ["env.validation_fraction = 0.95 of env.heldout_tasks = 10 tasks gives 10 validation and 0 test tasks"]),
]
INVALID_YAML = "seeds: [0, 1\nexpert:\n  seed: 0\n"


def bad_params(override: dict[str, Any]) -> dict[str, Any]:
    return deep_update(PIPELINE_PARAMS, override)


def assert_one_clear_line(message: str, expected: list[str]) -> None:
    assert "\n" not in message.strip(), message
    assert "Traceback" not in message
    for part in expected:
        assert part in message, f"{part!r} not in {message!r}"


# --- parse_params: every case, fast ---------------------------------------------------------
def test_tiny_params_are_valid():
    parse_params(PIPELINE_PARAMS)  # else every case below would fail for the wrong reason


@pytest.mark.parametrize("override, expected", [c[1:] for c in BAD_PARAMS], ids=[c[0] for c in BAD_PARAMS])
def test_parse_params_rejects(override, expected):
    with pytest.raises(ParamsError) as error:
        parse_params(bad_params(override))
    assert_one_clear_line(str(error.value), expected)


LEARNING_RATE_SECTIONS = [name for name, field in Params.model_fields.items()
                          if isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel)
                          and "learning_rate" in field.annotation.model_fields]


def test_learning_rates_are_found():
    assert {"expert", "lam", "decoder", "idm"} <= set(LEARNING_RATE_SECTIONS)  # else the test below checks less


@pytest.mark.parametrize("section", LEARNING_RATE_SECTIONS)
def test_every_learning_rate_at_or_below_zero_is_rejected(section):
    for rate in (0.0, -0.1):
        with pytest.raises(ParamsError, match=rf"{section}\.learning_rate = {rate}"):
            parse_params(bad_params({section: {"learning_rate": rate}}))


def test_several_problems_are_all_named_on_one_line():
    with pytest.raises(ParamsError) as error:
        parse_params(bad_params({"expert": {"eval_episodes": 0, "typo": 1}}))
    assert_one_clear_line(str(error.value), ["expert.eval_episodes = 0", "unknown key 'expert.typo'"])


def test_load_params_rejects_invalid_yaml(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(INVALID_YAML)
    with pytest.raises(ParamsError) as error:
        load_params(path)
    assert_one_clear_line(str(error.value), [f"{path} is not valid YAML", "line 2"])


@pytest.mark.parametrize("text, expected", [("", "got NoneType"), ("- 1\n- 2\n", "got list")])
def test_load_params_rejects_a_file_that_is_not_a_mapping(tmp_path, text, expected):
    path = tmp_path / "params.yaml"
    path.write_text(text)
    with pytest.raises(ParamsError, match=expected):
        load_params(path)


# --- unknown env ids: no param names one, so check where an id or env name is accepted --------
def test_unknown_env_name_names_the_allowed_ones():
    with pytest.raises(ValueError) as error:
        all_tasks("GoToDoorBogus")
    assert_one_clear_line(str(error.value), ["'GoToDoorBogus'", "allowed: GoToDoorRandom, GoToDoorNew"])


@pytest.mark.parametrize("env_id", ["dtla/GoToDoorBogus-v0", "dtla/GoToDoorRandom-v9"])
def test_unknown_env_id_is_refused_by_gymnasium(env_id):
    with pytest.raises(gym.error.UnregisteredEnv) as error:
        gym.make(env_id)
    assert_one_clear_line(str(error.value), ["GoToDoor"])


def test_every_env_name_is_known():
    assert {name: len(all_tasks(name)) for name in ENV_NAMES} == {"GoToDoorRandom": 1440, "GoToDoorNew": 480}


# --- bad input files, at the loader level ----------------------------------------------------
def small_store() -> TrajectoryStore:
    observations = np.zeros((5, 9, 9, 3), dtype=np.uint8)  # two trajectories of 1 and 2 steps
    return TrajectoryStore(
        observations=observations, actions=np.array([0, 1, 2], np.int8), rewards=np.zeros(3, np.float32),
        lengths=np.array([1, 2], np.int32), door_colours=np.zeros((2, 4), np.int8),
        target_door=np.zeros(2, np.int8), task_index=np.zeros(2, np.int32),
        optimal_return=np.ones(2, np.float32), reset_seed=np.arange(2, dtype=np.int64),
    )


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def rewrite_npz_version(path: Path, version: int) -> None:
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["format_version"] = np.int64(version)
    with open(path, "wb") as handle:
        np.savez(handle, **arrays)


def rewrite_checkpoint_version(path: Path, version: int) -> None:
    payload = torch.load(path, weights_only=True)
    payload["format_version"] = version
    torch.save(payload, path)


def test_trajectory_store_round_trips(tmp_path):
    small_store().save(tmp_path / "t.npz")
    loaded = TrajectoryStore.load(tmp_path / "t.npz")
    assert loaded.lengths.tolist() == [1, 2] and loaded.trajectory(1).actions.tolist() == [1, 2]


@pytest.mark.parametrize("damage, expected", [
    ("missing", "is missing"),
    ("truncated", "truncated or corrupt"),
    ("wrong-version", f"format version {FORMAT_VERSION + 1}, this code reads {FORMAT_VERSION}"),
    ("not-a-trajectory-file", "not a trajectory file"),
    ("inconsistent-arrays", "inconsistent lengths"),
])
def test_bad_dataset_file_is_refused(tmp_path, damage, expected):
    path = tmp_path / "train.npz"
    small_store().save(path)
    if damage == "missing":
        path.unlink()
    elif damage == "truncated":
        truncate(path)
    elif damage == "wrong-version":
        rewrite_npz_version(path, FORMAT_VERSION + 1)
    elif damage == "not-a-trajectory-file":
        np.savez(path, something=np.zeros(3))
    else:
        with np.load(path) as archive:
            arrays = {name: archive[name] for name in archive.files}
        np.savez(path, **{**arrays, "lengths": arrays["lengths"] + 1})
    with pytest.raises(DataError) as error:
        TrajectoryStore.load(path)
    assert_one_clear_line(str(error.value), [str(path), expected])


@pytest.mark.parametrize("damage, expected", [
    ("missing", "is missing"),
    ("truncated", "truncated or corrupt"),
    ("wrong-version", f"format version {CHECKPOINT_FORMAT_VERSION + 1}, this code reads {CHECKPOINT_FORMAT_VERSION}"),
    ("wrong-kind", "holds a 'lam' model, expected 'expert'"),
])
def test_bad_model_file_is_refused(tmp_path, damage, expected):
    from dtla.training.checkpoints import save_checkpoint

    path = tmp_path / "model.pt"
    save_checkpoint(path, kind="lam" if damage == "wrong-kind" else "expert", config={},
                    state_dict={"w": torch.ones(1000)})
    if damage == "missing":
        path.unlink()
    elif damage == "truncated":
        truncate(path)
    elif damage == "wrong-version":
        rewrite_checkpoint_version(path, CHECKPOINT_FORMAT_VERSION + 1)
    with pytest.raises(DataError) as error:
        load_checkpoint(path, kind="expert")
    assert_one_clear_line(str(error.value), [str(path), expected])


# --- real stage commands in a tiny repository whose outputs all exist -------------------------
STAGE_TIMEOUT_S = 60  # a stage that ignored a bad input would train on; stop it, and fail
WITHIN_SECONDS = 20  # python + torch start-up on a busy 2-core machine is 2-5 s

# The bad inputs, one case each, spread over the stages in turn: each stage meets a bad
# value in a section it does not read, which shows that it validates the whole file.
STAGE_CASES = ["lam-num-codes-zero", "lam-code-dim-zero", "expert-learning-rate-zero",
               "more-labelled-than-dataset", "one-trajectory-per-task", "empty-seed-list",
               "zero-evaluation-rollouts", "unknown-top-level-key", "invalid-yaml",
               "policy-mlp-learning-rate-zero", "heads-do-not-divide-width", "policy-l-without-decoder",
               "figure-n-not-in-grid", "one-final-evaluation-episode", "min-steps-above-max",
               "more-unlabelled-than-dataset", "one-trajectory-per-task-for-the-paper-recipe",
               "expert-learning-rate-negative", "no-prior-policy-k-without-its-lam", "no-prior-codes-zero",
               "no-prior-n-above-dataset", "lam-num-codes-negative", "lam-learning-rate-zero", "unknown-expert-key",
               "wrong-type", "unknown-device", "prompt-dtla-without-a-baseline-n", "shift-episodes-zero",
               "shift-n-not-trained", "turn-probability-above-one", "expert-bar-above-one",
               # The claims' stages (one group each) meet the new keys' cases and the rest.
               "claims-seed-negative", "claims-seed-repeated", "claims-seed-in-seeds", "claims-n-not-in-grid",
               "claims-shift-n-untrained", "expert-workers-zero", "lam-workers-word", "labelled-workers-too-many",
               "policies-workers-bool", "expert-workers-float", "expert-bar-negative", "lam-num-codes-float",
               "lam-num-codes-string", "lam-num-codes-bool", "lam-unknown-key", "no-prior-without-a-lam",
               "one-trajectory-per-task", "expert-attempts-zero",
               # The reading recipe's stages (four groups) meet its keys' cases among the rest.
               "reading-hidden-ball-share-above-one", "reading-variant-repeated", "reading-hidden-ball-with-pair-idm"]
CASES = {name: (override, expected) for name, override, expected in BAD_PARAMS}
CASES["invalid-yaml"] = (None, ["params.yaml is not valid YAML at line 2"])


@pytest.fixture(scope="module")
def stage_repo(tmp_path_factory) -> Path:
    return copy_repo(built_pipeline(tmp_path_factory), tmp_path_factory.mktemp("bad-input") / "repo")


def outputs(repo: Path) -> dict[str, tuple[int, int, int]]:
    """Each file under data/ and reports/ as a stage that stops before any work leaves it: not
    rewritten, even with the same bytes (inode, size, modification time; an md5 of the tiny
    pipeline's 50 MB would cost more than the stage's run)."""
    states = {}
    for folder in ("data", "reports"):
        for path in sorted((repo / folder).rglob("*")):
            if path.is_file():
                info = path.stat()
                states[str(path.relative_to(repo))] = (info.st_ino, info.st_size, info.st_mtime_ns)
    return states


def run_stage_cmd(repo: Path, spec: StageSpec):
    """The stage's ``python -m`` command, forked from a process that has its libraries imported
    (tests/stage_runner.py): the seconds counted are the stage's own."""
    words = shlex.split(spec.cmd)
    assert words[:2] == ["python", "-m"], spec.cmd
    started = time.perf_counter()
    result = run_module(words[2:], repo, STAGE_TIMEOUT_S)
    return result, time.perf_counter() - started


def assert_stopped_cleanly(result, seconds: float, expected: list[str]) -> None:
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("error: ")
    assert_one_clear_line(result.stderr, expected)
    assert seconds < WITHIN_SECONDS


@pytest.fixture
def params_file(stage_repo):
    """The shared repo's params.yaml, put back as it was after the test."""
    path = stage_repo / "params.yaml"
    good = path.read_text()
    yield path
    path.write_text(good)


def stage_params_cases():
    stages = one_stage_per_group()
    return [pytest.param(name, stages[i % len(stages)], id=f"{name}@{stages[i % len(stages)].name}")
            for i, name in enumerate(STAGE_CASES)]


@pytest.mark.slow
@pytest.mark.parametrize("case, spec", stage_params_cases())
def test_stage_stops_on_bad_params_before_any_work(stage_repo, params_file, case, spec):
    override, expected = CASES[case]
    before = outputs(stage_repo)
    params_file.write_text(INVALID_YAML if override is None else yaml.safe_dump(bad_params(override), sort_keys=False))
    result, seconds = run_stage_cmd(stage_repo, spec)
    assert_stopped_cleanly(result, seconds, expected)
    assert outputs(stage_repo) == before


def test_every_stage_meets_a_bad_params_case():
    covered = {param.values[1].name for param in stage_params_cases()}
    assert covered == {spec.name for spec in one_stage_per_group()}


DAMAGES = {"missing": "is missing", "truncated": "truncated or corrupt", "wrong-version": "format version 2"}


def damaged_input_cases():
    """Each input folder under data/ in each damage, handed in turn to the stages that read it."""
    readers: dict[str, list[StageSpec]] = {}
    for spec in one_stage_per_group():
        for dep in spec.deps:
            # The gate's stamp orders the stages but no stage reads it.
            if dep.startswith("data/") and dep != str(Paths.params_stamp):
                readers.setdefault(dep, []).append(spec)
    return [pytest.param(specs[i % len(specs)], dep, damage, id=f"{damage}-{dep}@{specs[i % len(specs)].name}")
            for dep, specs in readers.items() for i, damage in enumerate(DAMAGES)]


def damage_input(folder: Path, damage: str) -> None:
    for path in sorted(p for p in folder.rglob("*") if p.is_file()):  # a folder may hold folders (data/lam)
        if damage == "missing":
            path.unlink()
        elif damage == "truncated":
            truncate(path)
        elif path.suffix == ".npz":
            rewrite_npz_version(path, FORMAT_VERSION + 1)
        elif path.suffix == ".pt":
            rewrite_checkpoint_version(path, CHECKPOINT_FORMAT_VERSION + 1)


@pytest.mark.slow
@pytest.mark.parametrize("spec, dep, damage", damaged_input_cases())
def test_stage_refuses_a_bad_input_file(stage_repo, spec, dep, damage):
    folder = stage_repo / dep
    saved = {path: path.read_bytes() for path in folder.rglob("*") if path.is_file()}
    assert saved, f"{dep} holds no file"
    damage_input(folder, damage)
    before = outputs(stage_repo)
    try:
        result, seconds = run_stage_cmd(stage_repo, spec)
        assert_stopped_cleanly(result, seconds, [dep, DAMAGES[damage]])
        assert outputs(stage_repo) == before
    finally:
        for path, content in saved.items():
            path.write_bytes(content)


# --- through DVC -------------------------------------------------------------------------------
@pytest.fixture
def dvc_repo(stage_repo, tmp_path) -> Path:
    """A copy that DVC may change (``dvc repro`` deletes a stage's outputs before running it)."""
    return copy_repo(stage_repo, tmp_path / "repo")


GATE = "validate_params"


def other_outputs(repo: Path, spec: StageSpec) -> dict[str, str]:
    """Hashes of every file in data/ and reports/ that is not one of ``spec``'s outputs."""
    def own(path: str) -> bool:
        return any(path == out or path.startswith(out + "/") for out in spec.outs)

    return {path: md5 for path, md5 in file_hashes(repo, "data", "reports").items() if not own(path)}


def assert_dvc_stopped(result, spec: StageSpec, expected: list[str]) -> None:
    assert result.returncode != 0
    assert f"failed to reproduce '{spec.name}'" in result.stderr and "exited with 2" in result.stderr
    assert "Traceback" not in result.stdout + result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, result.stderr
    assert_one_clear_line(errors[0], expected)


@pytest.mark.slow
def test_dvc_repro_stops_at_the_first_stage_with_a_bad_param(dvc_repo):
    # The validate_params gate tracks all of params.yaml and runs first, so DVC stops there.
    before = other_outputs(dvc_repo, stage(GATE))
    (dvc_repo / "params.yaml").write_text(
        yaml.safe_dump(bad_params({"expert": {"eval_episodes": 0}}), sort_keys=False))
    result = run(["dvc", "repro"], dvc_repo, check=False)
    assert_dvc_stopped(result, stage(GATE), ["expert.eval_episodes = 0", "greater than or equal to 1"])
    assert "Running stage 'expert'" not in result.stdout
    assert other_outputs(dvc_repo, stage(GATE)) == before


@pytest.mark.slow
@pytest.mark.parametrize("section", ["expert", "lam"])
def test_dvc_exp_run_with_an_unknown_key_stops(dvc_repo, section):
    before = other_outputs(dvc_repo, stage(GATE))
    run(["git", "add", "-A"], dvc_repo)
    run(["git", "commit", "-qm", "pipeline ran"], dvc_repo)
    result = run(["dvc", "exp", "run", "-S", f"+{section}.typo=1"], dvc_repo, check=False)
    assert_dvc_stopped(result, stage(GATE), [f"unknown key '{section}.typo' = 1", f"allowed in {section}:"])
    assert other_outputs(dvc_repo, stage(GATE)) == before


@pytest.mark.slow
def test_dvc_exp_run_with_an_unknown_top_level_key_stops(dvc_repo):
    run(["git", "add", "-A"], dvc_repo)
    run(["git", "commit", "-qm", "pipeline ran"], dvc_repo)
    result = run(["dvc", "exp", "run", "-S", "+typo=1"], dvc_repo, check=False)
    assert result.returncode != 0 and "unknown key 'typo' = 1" in result.stderr


@pytest.mark.slow
def test_dvc_repro_keeps_the_outputs_of_the_stage_whose_param_is_bad(dvc_repo):
    # DVC deletes a stage's outs before running it; the gate fails first, so only its own
    # stamp goes and the expert's model and metrics stay.
    before = other_outputs(dvc_repo, stage(GATE))
    (dvc_repo / "params.yaml").write_text(
        yaml.safe_dump(bad_params({"expert": {"eval_episodes": 0}}), sort_keys=False))
    run(["dvc", "repro"], dvc_repo, check=False)
    after = file_hashes(dvc_repo, "data", "reports")
    assert {path: after.get(path) for path in before} == before
    assert "data/expert/seed_0/model.pt" in before and "reports/metrics/expert.json" in before
