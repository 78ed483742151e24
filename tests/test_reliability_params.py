"""Bad input stops a stage before any work, with one clear line (issue 4, "Bad input").

Each case of the issue's list is checked twice: by :func:`parse_params` (fast, every case and
its variants) and by running real stage commands in a tiny repository whose every output
already exists, which must come out of the failed run byte for byte untouched.
"""

from __future__ import annotations

import subprocess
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
from dtla.config import Params, ParamsError, load_params, parse_params
from dtla.data.trajectories import FORMAT_VERSION, DataError, TrajectoryStore
from dtla.envs import ENV_NAMES, all_tasks
from dtla.training.checkpoints import CHECKPOINT_FORMAT_VERSION, load_checkpoint
from reliability_pipeline import PIPELINE_PARAMS, built_pipeline, copy_repo, dvc_stages, file_hashes

needs_lam = pytest.mark.skipif("lam" not in Params.model_fields, reason="no lam section in config.py yet")

# (id, override of the valid tiny params, what the one-line error must contain:
#  the key, the value and what is allowed).
BAD_PARAMS: list[tuple[str, dict[str, Any], list[str]]] = [
    ("expert-learning-rate-zero", {"expert": {"learning_rate": 0.0}},
     ["expert.learning_rate = 0.0", "greater than 0"]),
    ("expert-learning-rate-negative", {"expert": {"learning_rate": -1e-3}},
     ["expert.learning_rate = -0.001", "greater than 0"]),
    ("empty-seed-list", {"seeds": []}, ["seeds = []", "at least 1 item"]),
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
]
LAM_BAD_PARAMS: list[tuple[str, dict[str, Any], list[str]]] = [
    ("lam-num-codes-zero", {"lam": {"num_codes": 0}}, ["lam.num_codes = 0", "greater than or equal to 1"]),
    ("lam-num-codes-negative", {"lam": {"num_codes": -4}}, ["lam.num_codes = -4", "greater than or equal to 1"]),
    ("lam-num-codes-float", {"lam": {"num_codes": 2.5}}, ["lam.num_codes = 2.5", "valid integer"]),
    ("lam-num-codes-string", {"lam": {"num_codes": "60"}}, ["lam.num_codes = '60'", "valid integer"]),
    ("lam-num-codes-bool", {"lam": {"num_codes": True}}, ["lam.num_codes = True", "valid integer"]),
    ("lam-code-dim-zero", {"lam": {"code_dim": 0}}, ["lam.code_dim = 0", "greater than or equal to 1"]),
    ("lam-learning-rate-zero", {"lam": {"learning_rate": 0.0}}, ["lam.learning_rate = 0.0", "greater than 0"]),
    ("lam-unknown-key", {"lam": {"typo": 1}}, ["unknown key 'lam.typo' = 1", "allowed in lam:", "num_codes"]),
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


@needs_lam
@pytest.mark.parametrize("override, expected", [c[1:] for c in LAM_BAD_PARAMS], ids=[c[0] for c in LAM_BAD_PARAMS])
def test_parse_params_rejects_lam(override, expected):
    with pytest.raises(ParamsError) as error:
        parse_params(bad_params(override))
    assert_one_clear_line(str(error.value), expected)


LEARNING_RATE_SECTIONS = [name for name, field in Params.model_fields.items()
                          if isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel)
                          and "learning_rate" in field.annotation.model_fields]


def test_learning_rates_are_found():
    assert "expert" in LEARNING_RATE_SECTIONS  # else the test below would check nothing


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
    else:
        np.savez(path, something=np.zeros(3))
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


@pytest.fixture(scope="module")
def stage_repo(tmp_path_factory) -> Path:
    return copy_repo(built_pipeline(tmp_path_factory), tmp_path_factory.mktemp("bad-input") / "repo")


def outputs(repo: Path) -> dict[str, str]:
    return file_hashes(repo, "data", "reports")


def run_stage_cmd(repo: Path, stage: str):
    started = time.perf_counter()
    result = subprocess.run(dvc_stages()[stage]["cmd"].split(), cwd=repo, capture_output=True, text=True,
                            timeout=STAGE_TIMEOUT_S)
    return result, time.perf_counter() - started


def assert_stopped_cleanly(result, seconds: float, expected: list[str]) -> None:
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("error: ")
    assert_one_clear_line(result.stderr, expected)
    assert seconds < WITHIN_SECONDS


@pytest.fixture
def params_file(stage_repo):
    """Write a bad params.yaml into the shared repo for one test, then put the good one back."""
    path = stage_repo / "params.yaml"
    good = path.read_text()
    yield path
    path.write_text(good)


def stage_cases():
    cases = [pytest.param(override, expected, id=name) for name, override, expected in BAD_PARAMS]
    cases += [pytest.param(override, expected, id=name, marks=needs_lam) for name, override, expected in LAM_BAD_PARAMS
              if name in ("lam-num-codes-zero", "lam-code-dim-zero", "lam-unknown-key")]
    return cases


@pytest.mark.slow
@pytest.mark.parametrize("override, expected", stage_cases())
def test_expert_stage_stops_on_bad_param(stage_repo, params_file, override, expected):
    before = outputs(stage_repo)
    params_file.write_text(yaml.safe_dump(bad_params(override), sort_keys=False))
    result, seconds = run_stage_cmd(stage_repo, "expert")
    assert_stopped_cleanly(result, seconds, expected)
    assert outputs(stage_repo) == before


@pytest.mark.slow
def test_expert_stage_stops_on_invalid_yaml(stage_repo, params_file):
    before = outputs(stage_repo)
    params_file.write_text(INVALID_YAML)
    result, seconds = run_stage_cmd(stage_repo, "expert")
    assert_stopped_cleanly(result, seconds, ["params.yaml is not valid YAML at line 2"])
    assert outputs(stage_repo) == before


@pytest.mark.slow
@pytest.mark.parametrize("stage", list(dvc_stages()))
def test_every_stage_validates_the_whole_params_file(stage_repo, params_file, stage):
    # seeds is a top-level key that no current stage lists in dvc.yaml: it still stops each one.
    before = outputs(stage_repo)
    params_file.write_text(yaml.safe_dump(bad_params({"seeds": [], "typo": 1}), sort_keys=False))
    result, seconds = run_stage_cmd(stage_repo, stage)
    assert_stopped_cleanly(result, seconds, ["seeds = []", "unknown key 'typo'"])
    assert outputs(stage_repo) == before


def data_deps() -> list[tuple[str, str]]:
    """(stage, dep) for every stage input that another stage writes under data/."""
    return [(name, dep) for name, stage in dvc_stages().items() for dep in stage.get("deps", [])
            if dep.startswith("data/")]


def damage_input(folder: Path, damage: str) -> None:
    for path in sorted(folder.rglob("*")):
        if damage == "missing":
            path.unlink()
        elif damage == "truncated":
            truncate(path)
        elif path.suffix == ".npz":
            rewrite_npz_version(path, FORMAT_VERSION + 1)
        elif path.suffix == ".pt":
            rewrite_checkpoint_version(path, CHECKPOINT_FORMAT_VERSION + 1)


@pytest.mark.slow
@pytest.mark.parametrize("stage, dep", data_deps(), ids=[f"{s}<-{d}" for s, d in data_deps()])
@pytest.mark.parametrize("damage, expected", [
    ("missing", "is missing"), ("truncated", "truncated or corrupt"), ("wrong-version", "format version 2")])
def test_stage_refuses_a_bad_input_file(stage_repo, stage, dep, damage, expected):
    folder = stage_repo / dep
    saved = {path: path.read_bytes() for path in folder.rglob("*") if path.is_file()}
    damage_input(folder, damage)
    before = outputs(stage_repo)
    try:
        result, seconds = run_stage_cmd(stage_repo, stage)
        assert_stopped_cleanly(result, seconds, [dep, expected])
        assert outputs(stage_repo) == before
    finally:
        for path, content in saved.items():
            path.write_bytes(content)


# --- through DVC -------------------------------------------------------------------------------
@pytest.fixture
def dvc_repo(stage_repo, tmp_path) -> Path:
    """A copy that DVC may change (``dvc repro`` deletes a stage's outputs before running it)."""
    return copy_repo(stage_repo, tmp_path / "repo")


def stage_outputs(repo: Path, stage: str) -> set[str]:
    """Files that belong to ``stage``'s declared outs, metrics and plots."""
    spec = dvc_stages()[stage]
    declared = [next(iter(p)) if isinstance(p, dict) else p
                for kind in ("outs", "metrics", "plots") for p in spec.get(kind, [])]
    return {path for path in outputs(repo) if any(path == d or path.startswith(d + "/") for d in declared)}


def other_outputs(repo: Path, stage: str) -> dict[str, str]:
    own = stage_outputs(repo, stage)
    return {path: md5 for path, md5 in outputs(repo).items() if path not in own}


def assert_dvc_stopped(result, stage: str, expected: list[str]) -> None:
    assert result.returncode != 0
    assert f"failed to reproduce '{stage}'" in result.stderr and "exited with 2" in result.stderr
    assert "Traceback" not in result.stdout + result.stderr
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, result.stderr
    assert_one_clear_line(errors[0], expected)


@pytest.mark.slow
def test_dvc_repro_stops_at_the_first_stage_with_a_bad_param(dvc_repo):
    before = other_outputs(dvc_repo, "expert")
    (dvc_repo / "params.yaml").write_text(
        yaml.safe_dump(bad_params({"expert": {"eval_episodes": 0}}), sort_keys=False))
    result = run(["dvc", "repro"], dvc_repo, check=False)
    assert_dvc_stopped(result, "expert", ["expert.eval_episodes = 0", "greater than or equal to 1"])
    assert "Running stage 'dataset'" not in result.stdout
    assert other_outputs(dvc_repo, "expert") == before


@pytest.mark.slow
def test_dvc_exp_run_with_an_unknown_key_stops(dvc_repo):
    before = other_outputs(dvc_repo, "expert")
    run(["git", "add", "-A"], dvc_repo)
    run(["git", "commit", "-qm", "pipeline ran"], dvc_repo)
    result = run(["dvc", "exp", "run", "-S", "+expert.typo=1"], dvc_repo, check=False)
    assert_dvc_stopped(result, "expert", ["unknown key 'expert.typo' = 1", "allowed in expert:"])
    assert other_outputs(dvc_repo, "expert") == before


@pytest.mark.slow
@needs_lam
def test_dvc_exp_run_with_an_unknown_lam_key_stops(dvc_repo):
    if "lam" not in dvc_stages():
        pytest.skip("no lam stage in dvc.yaml yet")
    before = other_outputs(dvc_repo, "lam")
    run(["git", "add", "-A"], dvc_repo)
    run(["git", "commit", "-qm", "pipeline ran"], dvc_repo)
    result = run(["dvc", "exp", "run", "-S", "+lam.typo=1"], dvc_repo, check=False)
    assert_dvc_stopped(result, "lam", ["unknown key 'lam.typo' = 1", "allowed in lam:"])
    assert other_outputs(dvc_repo, "lam") == before


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "DVC deletes a stage's outs before it runs the stage's cmd, so `dvc repro` loses the failing "
    "stage's own outputs (cached ones come back with `dvc checkout`, cache: false metrics do not); "
    "keeping them needs a dvc.yaml change: see the reliability report"))
def test_dvc_repro_keeps_the_failing_stages_own_outputs(dvc_repo):
    before = outputs(dvc_repo)
    (dvc_repo / "params.yaml").write_text(
        yaml.safe_dump(bad_params({"expert": {"eval_episodes": 0}}), sort_keys=False))
    run(["dvc", "repro"], dvc_repo, check=False)
    assert outputs(dvc_repo) == before
