"""``dtla.load_policy`` and ``python -m dtla.play`` on a tiny trained grid.

In a copy of the shared tiny pipeline, BC (trained longer) and the LA policy and Prompt-DTLA
(scored on more final episodes) run again. Through the API each reproduces the returns its
stage's evaluation reported on the same episodes, and Prompt-DTLA acts as the evaluation's
batched rollouts do, step for step; ``python -m dtla.play`` runs, writes a GIF, and stops with
one line on each kind of bad input.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from conftest import deep_update, run

pytestmark = pytest.mark.slow

from dtla import api, play  # noqa: E402
from dtla.config import load_params  # noqa: E402
from dtla.data.trajectories import TrajectoryStore  # noqa: E402
from dtla.envs import ENV_NAMES  # noqa: E402
from dtla.training import outputs as out  # noqa: E402
from dtla.stages.prompt_dtla import label_store, segments  # noqa: E402
from dtla.training.evaluation import assign_prompts, evaluation_plan, prompt_seed  # noqa: E402
from dtla.training.loading import load_decoder, load_lam  # noqa: E402
from dtla.training.policies import MLPPolicy  # noqa: E402
from dtla.training.prompt_dtla import PromptDTLAPolicy  # noqa: E402
from dtla.training.rollout import run_episodes, score_episodes  # noqa: E402
from reliability_pipeline import PIPELINE_PARAMS, built_pipeline, copy_repo  # noqa: E402

torch.set_num_threads(1)  # as the stages: the machine's cores are shared
N = 16
# BC trains longer and every policy is scored on 32 final episodes; the rest is the shared tiny
# pipeline's (one seed, Table 5's L = 4).
API_PARAMS = deep_update(PIPELINE_PARAMS, {"policies": {"final_eval_episodes": 32},
                                           "policy_mlp": {"train_steps": 300, "min_train_steps": 300}})
# (method, L of its decoder) of the policies built.
BUILT = [("bc", None), ("la_policy", 4), ("prompt_dtla", 4)]


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    repo = copy_repo(built_pipeline(tmp_path_factory), tmp_path_factory.mktemp("api") / "repo")
    (repo / "params.yaml").write_text(yaml.safe_dump(API_PARAMS, sort_keys=False))
    # The LA policy is trained by la_policy@N and scored, per L, by la_policy_eval@L-N.
    run(["dvc", "repro", *(f"{method}@{N}" if l is None or method != "la_policy" else f"la_policy_eval@{l}-{N}"
                           for method, l in BUILT)], repo)
    return repo


@pytest.fixture
def in_repo(built, monkeypatch) -> Path:
    monkeypatch.chdir(built)
    return built


def prompts_for(env: str, specs) -> list[np.ndarray]:
    """The evaluation's prompt for each episode (its choice, by trajectory index), observations only."""
    store = TrajectoryStore.load(out.prompt_trajectories(env, 0))
    chosen = assign_prompts(env, specs, list(range(len(store))), store, prompt_seed(load_params(), 0))
    return [store.trajectory(k).observations for k in chosen]


@pytest.mark.parametrize("method, n_labelled", BUILT)
def test_load_policy_reproduces_the_stage_evaluation(in_repo, method, n_labelled):
    params = load_params()
    plan = evaluation_plan(params, 1, 0)
    policy = api.load_policy(method, N, seed=0)
    assert (policy.n_labelled, policy.prompted) == (n_labelled, method == "prompt_dtla")
    metrics = out.policy_metrics(method, N, n_labelled if method == "la_policy" else None)
    reported = json.loads(metrics.read_text())["seeds"]["0"]["evaluations"][str(n_labelled)]
    for env in ENV_NAMES:
        specs = plan.final_specs[env]
        prompts = prompts_for(env, specs) if policy.prompted else None
        scores = score_episodes(api.play_episodes(policy, specs, prompts, params.env.max_steps)[0])
        final = reported["envs"][env]
        assert scores.episodes == 32
        assert (scores.return_mean, scores.return_stderr, scores.success_rate) == pytest.approx(
            (final["final_return"], final["final_return_stderr"], final["final_success_rate"]), abs=1e-9)


def test_bc_acts_as_the_evaluation_step_for_step(in_repo):
    """Not only the same mean return (the tiny experts' data rarely succeeds, so the returns may
    all be 0): the same actions, episode by episode, as the stage's batched rollouts, and not
    one action repeated."""
    params = load_params()
    specs = evaluation_plan(params, 1, 0).final_specs["GoToDoorRandom"]
    policy = api.load_policy("bc", N)
    # The tiny expert's data is mostly one action, and so is BC trained on it: random weights make
    # the policy act on what it sees, so a step out of line shows.
    torch.manual_seed(0)
    with torch.no_grad():
        for parameter in policy.model.parameters():
            parameter.normal_()
    expected = run_episodes(MLPPolicy(policy.model), specs, batch_size=len(specs), max_steps=params.env.max_steps)
    played, _ = api.play_episodes(policy, specs, None, params.env.max_steps)
    for ours, theirs in zip(played, expected, strict=True):
        np.testing.assert_array_equal(ours.actions, theirs.actions)
    assert len({int(a) for episode in played for a in episode.actions}) > 1


def test_prompt_dtla_acts_as_the_evaluation_step_for_step(in_repo):
    """The API labels a prompt given as observations; the stage labels its whole prompt file."""
    params = load_params()
    env = "GoToDoorRandom"
    specs = evaluation_plan(params, 1, 0).final_specs[env]
    store = TrajectoryStore.load(out.prompt_trajectories(env, 0))
    lam = load_lam(0)
    pool = segments(store, label_store(lam, store, params.decoder.latent))
    policy = api.load_policy("prompt_dtla", N)
    reference = PromptDTLAPolicy(policy.model, load_decoder(0, 4),
                                 assign_prompts(env, specs, pool, store, prompt_seed(params, 0)))
    expected = run_episodes(reference, specs, batch_size=len(specs), max_steps=params.env.max_steps)
    played, _ = api.play_episodes(policy, specs, prompts_for(env, specs), params.env.max_steps)
    for ours, theirs in zip(played, expected, strict=True):
        np.testing.assert_array_equal(ours.actions, theirs.actions)
        np.testing.assert_array_equal(ours.observations, theirs.observations)
        assert ours.optimal_return == theirs.optimal_return


def test_a_policy_is_prompted_with_its_own_seeds_demonstrations(in_repo):
    """Each seed is a replicate with its own expert: the default prompts of seed s's policy are
    drawn from seed s's prompt file, by the API and by ``python -m dtla.play --seed s``."""
    params = load_params()
    env = "GoToDoorRandom"
    specs = evaluation_plan(params, 1, 1).final_specs[env]  # seed 1's own episodes, as play --seed 1 draws them
    # Seed 1's replicate, made here from seed 0's demonstrations in reverse order: another draw.
    store = TrajectoryStore.load(out.prompt_trajectories(env, 0))
    other = store.select(np.arange(len(store))[::-1])
    out.dataset_dir(1).mkdir(parents=True)
    try:
        other.save(out.prompt_trajectories(env, 1))
        chosen = assign_prompts(env, specs, list(range(len(other))), other, prompt_seed(params, 1))
        expected = [other.trajectory(k).observations for k in chosen]
        own = api.evaluation_prompts(1, env, specs, params)
        assert all(np.array_equal(a, b) for a, b in zip(own, expected, strict=True))
        assert not all(np.array_equal(a, b) for a, b in zip(own, api.evaluation_prompts(0, env, specs, params)))
        args = play.parse_args(["--method", "prompt_dtla", "--n-unlabelled", str(N), "--env", env, "--seed", "1",
                                "--episodes", str(len(specs))])
        played = play.episode_prompts(args, params, play.episode_specs(args, params))
        assert all(np.array_equal(a, b) for a, b in zip(played, expected, strict=True))
    finally:
        shutil.rmtree(out.dataset_dir(1))  # the shared repository copy keeps DVC's outputs


def test_policy_acts_on_one_observation_or_a_batch(in_repo):
    policy = api.load_policy("bc", N)
    observation = TrajectoryStore.load(out.prompt_trajectories("GoToDoorNew", 0)).observations[0]
    policy.reset(n_episodes=1)
    action = policy.act(observation)
    assert isinstance(action, int) and 0 <= action < 6
    policy.reset(n_episodes=3)
    assert policy.act(np.stack([observation] * 3)).tolist() == [action] * 3
    with pytest.raises(api.PromptError, match="2 observations for 3 episodes"):
        policy.act(np.stack([observation] * 2))
    with pytest.raises(api.PromptError, match="bc takes no prompt"):
        policy.reset(prompts=[observation[None]])


def test_importing_dtla_stays_light():
    code = "import sys, dtla; assert 'torch' not in sys.modules; dtla.load_policy; assert 'torch' in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


# --- python -m dtla.play ------------------------------------------------------------------------
def test_play_runs_scores_and_writes_a_gif(built, tmp_path):
    from PIL import Image

    gif = tmp_path / "episodes.gif"
    result = run([sys.executable, "-m", "dtla.play", "--method", "prompt_dtla", "--n-unlabelled", str(N),
                  "--env", "GoToDoorNew", "--episodes", "3", "--gif", str(gif)], built)
    lines = result.stdout.splitlines()
    assert [line.split(":")[0] for line in lines[:3]] == ["episode 0", "episode 1", "episode 2"]
    assert "oracle's optimum" in lines[0] and "mean return" in lines[3] and "success rate" in lines[3]
    steps = [int(line.split(" in ")[1].split(" steps")[0]) for line in lines[:3]]
    with Image.open(gif) as image:
        assert image.n_frames == sum(steps) + 3  # T + 1 frames per episode


def test_play_reproduces_the_final_evaluation(built):
    # The default episodes and prompts are the final evaluation's (32 in the tiny params).
    result = run([sys.executable, "-m", "dtla.play", "--method", "bc", "--n-unlabelled", str(N),
                  "--env", "GoToDoorRandom", "--episodes", "32"], built)
    reported = json.loads((built / out.policy_metrics("bc", N)).read_text())["seeds"]["0"]["evaluations"]["None"]
    assert f"mean return {reported['envs']['GoToDoorRandom']['final_return']:.3f}" in result.stdout


def bad_prompt(path: Path, kind: str) -> Path:
    store = TrajectoryStore.load(out.prompt_trajectories("GoToDoorRandom", 0))
    prompt = store.trajectory(0).observations
    np.save(path, prompt[:, :5] if kind == "shape" else prompt)
    return path


BAD_INPUTS = {
    "method": (["--method", "gpt", "--n-unlabelled", "16"], ["method 'gpt'", "trained: bc N=16 (seeds 0)"]),
    "N": (["--method", "bc", "--n-unlabelled", "17"], ["no trained policy bc N=17 seed 0", "trained: bc N=16"]),
    "L": (["--method", "la_policy", "--n-unlabelled", "16", "--n-labelled", "2"],
          ["no trained policy la_policy N=16 L=2", "la_policy N=16 L=4 (seeds 0)"]),
    "seed": (["--method", "bc", "--n-unlabelled", "16", "--seed", "3"], ["bc N=16 seed 3", "trained:"]),
    "prompt-shape": (["--method", "prompt_dtla", "--n-unlabelled", "16", "--prompt", "shape"],
                     ["prompt 0 must be a demonstration's observations", "(T + 1, 9, 9, 3)"]),
    "prompt-env": (["--method", "prompt_dtla", "--n-unlabelled", "16", "--prompt", "env"],
                   ["prompt 0 is a GoToDoorRandom demonstration", "episode 0 is in GoToDoorNew"]),
}


def play_error(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as stopped:
        play.main([*argv, "--env", "GoToDoorNew", "--episodes", "2"])
    assert stopped.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1, err
    return err


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_play_names_what_is_wrong(in_repo, tmp_path, capsys, case):
    argv, expected = BAD_INPUTS[case]
    argv = [str(bad_prompt(tmp_path / "prompt.npy", word)) if word in ("shape", "env") else word for word in argv]
    err = play_error(argv, capsys)
    assert all(text in err for text in expected), err


@pytest.mark.parametrize("damage, expected", [("missing", "is missing: run the stage"),
                                              ("truncated", "is truncated or corrupt")])
def test_play_refuses_a_bad_model_file(in_repo, capsys, damage, expected):
    path = out.policy_model("bc", N, None, 0)
    saved = path.read_bytes()
    try:
        path.unlink() if damage == "missing" else path.write_bytes(saved[: len(saved) // 2])
        err = play_error(["--method", "bc", "--n-unlabelled", str(N)], capsys)
        assert f"model file {path} {expected}" in err
    finally:
        path.write_bytes(saved)


def test_play_before_any_training_says_to_run_dvc_repro(built, tmp_path, monkeypatch, capsys):
    (tmp_path / "params.yaml").write_text((built / "params.yaml").read_text())
    monkeypatch.chdir(tmp_path)
    err = play_error(["--method", "bc", "--n-unlabelled", "17"], capsys)
    assert "no trained policy bc N=17 seed 0, and none is trained yet: run `dvc repro`" in err
