"""Condition (f), no cue: the policy sees the room without its ball (the env keeps it), a prompt
whose colour alone names the target (its position another door), its paired no-prompt twin, and
where its episodes went."""

from __future__ import annotations

import numpy as np
import pytest

from dtla.data.trajectories import TrajectoryStore
from dtla.envs import GoToDoorEnv, Task, all_tasks, split_tasks
from dtla.envs.colours import constants
from dtla.envs.gotodoor import CENTRE
from dtla.training.augmentation import EMPTY_CELL
from dtla.training.evaluation import first_poses, start_poses
from dtla.training.rollout import EpisodeSpec, OraclePolicy, cycled_specs, run_episodes
from dtla.training.shift import (
    CONDITIONS, PROMPTED, NO_DOOR, PromptPool, WithoutBall, choose_prompts, destination, destination_shares,
)

BALL = constants.OBJECT_TO_IDX["ball"]


def test_condition_f_is_placed_before_no_prompt_with_its_twin():
    assert CONDITIONS.index("no_cue") == CONDITIONS.index("no_prompt") - 1
    assert "no_cue" in PROMPTED and "no_cue_no_prompt" in CONDITIONS and "no_cue_no_prompt" not in PROMPTED
    # (a)-(e) keep their indices, so their prompt draws (seeded by the index) are today's.
    assert CONDITIONS[:5] == ("same_room", "same_wall", "other_wall", "turned", "cue_conflict")


class Seeing:
    """A policy that knows each episode's target (by its position in the episode list) and walks
    there as the BFS oracle does, recording every observation it is given. The oracle reads only
    the agent's cell and heading and assumes the ball at the centre, so its walk is optimal in the
    env's room whether or not it is shown the ball."""

    def __init__(self, targets, seen):
        self.targets, self.seen = np.asarray(targets), seen

    def reset(self, episode_ids):
        self.ids = episode_ids

    def act(self, observations):
        self.seen.append(observations.copy())
        return OraclePolicy().act(observations, self.targets[self.ids])


@pytest.mark.parametrize("variant, task", [("random", Task(("red", "green", "blue", "yellow"), 2)),
                                           ("new", Task(("red", "pink", "blue", "yellow"), 1))])
def test_without_ball_shows_the_room_with_an_empty_centre(variant, task):
    """The wrapped policy gets the env's observation with the centre cell empty and every other
    cell (doors, agent) as it is; its reset is the wrapped policy's."""
    plain, _ = GoToDoorEnv(variant=variant).reset(seed=3, options={"task": task})
    assert plain[CENTRE][0] == BALL and plain[CENTRE][1] == task.colour_indices()[task.target_door]
    seen = []
    policy = WithoutBall(Seeing([task.target_door], seen))
    policy.reset(np.array([0]))
    assert policy.policy.ids.tolist() == [0]
    action = policy.act(plain[None])
    shown = seen[0][0]
    assert (shown[CENTRE] == EMPTY_CELL).all()
    assert np.argwhere((shown != plain).any(axis=-1)).tolist() == [list(CENTRE)]  # only the ball's cell
    assert plain[CENTRE][0] == BALL  # the env's own observation keeps its ball
    assert action.tolist() == OraclePolicy().act(plain[None], np.array([task.target_door])).tolist()


@pytest.mark.parametrize("env", ["GoToDoorRandom", "GoToDoorNew"])
def test_f_hides_the_ball_from_the_policy_in_the_plain_room_s_episodes(env):
    """(f) and its twin: every observation the policy gets has an empty centre, while the env plays
    the plain room's episodes (the given specs, the oracle's return and destinations unchanged, the
    ball, of the target's colour, in the recorded observations); (c) shows the ball."""
    from dtla.stages.prompt_shift import play_condition

    tasks = split_tasks(190, 0).heldout if env == "GoToDoorRandom" else all_tasks("GoToDoorNew")[::4]
    store = TrajectoryStore.from_trajectories(run_episodes(OraclePolicy(), [EpisodeSpec(t, 9 + i)
                                                                            for i, t in enumerate(tasks)]))
    specs = cycled_specs(tasks, 24, seed=2)
    targets = [s.task.target_door for s in specs]
    plain = run_episodes(OraclePolicy(), specs)
    for condition in ("no_cue", "no_cue_no_prompt", "other_wall"):
        seen = []
        played = play_condition(lambda prompts, episodes: Seeing(targets, seen), specs, store, condition,
                                np.random.default_rng(5), frozenset(split_tasks(190, 0).train), 30)
        assert played.specs == specs  # every episode kept: the plain room's, from the same starts
        centres = np.concatenate(seen)[:, CENTRE[0], CENTRE[1]]  # (steps * B, 3)
        hidden = (centres == EMPTY_CELL).all(axis=1)
        assert hidden.all() if condition != "other_wall" else (centres[:, 0] == BALL).all()
        returns = [e.episode_return for e in played.episodes]
        assert returns == [e.episode_return for e in plain]
        assert returns == pytest.approx([e.optimal_return for e in played.episodes])
        assert [destination(e.observations) for e in played.episodes] == targets
        for episode, spec in zip(played.episodes, specs):
            ball = episode.observations[:, CENTRE[0], CENTRE[1]]  # the env kept its ball throughout
            assert (ball[:, 0] == BALL).all() and (ball[:, 1] == spec.task.colour_indices()[spec.task.target_door]).all()


@pytest.mark.parametrize("env", ["GoToDoorRandom", "GoToDoorNew"])
def test_the_no_cue_prompts_on_many_draws(env):
    """(f): the prompt's target has the episode's target colour at another door (on GoToDoorNew:
    pink elsewhere), its room another one, never a training task, never from the episode's start."""
    tasks = split_tasks(190, 0).heldout if env == "GoToDoorRandom" else all_tasks("GoToDoorNew")[::4]
    training = frozenset(split_tasks(190, 0).train)
    store = TrajectoryStore.from_trajectories(run_episodes(OraclePolicy(), [EpisodeSpec(t, 50 + i)
                                                                            for i, t in enumerate(tasks)]))
    specs = [EpisodeSpec(s.task, 50 + e % len(tasks)) for e, s in enumerate(cycled_specs(tasks, 300, 4))]
    poses = start_poses(specs)
    choice = choose_prompts("no_cue", [s.task for s in specs], poses, PromptPool.of(store), np.random.default_rng(2),
                            training)
    assert (choice.index >= 0).all()
    demo_poses = first_poses(store)
    for e, spec in enumerate(specs):
        n, doors, target = choice.index[e], spec.task.colour_indices(), spec.task.target_door
        assert store.door_colours[n][store.target_door[n]] == doors[target]  # the target's colour
        assert store.target_door[n] != target  # at another position
        assert (choice.prompt_colour_door[e], choice.prompt_target_door[e]) == (target, store.target_door[n])
        assert (demo_poses[n] != poses[e]).any()
        if env == "GoToDoorNew":
            assert Task.from_indices(store.door_colours[n], store.target_door[n]).target_colour == "pink"
    assert len(set(choice.index.tolist())) > 20


def test_no_cue_destination_classes():
    """(f)'s doors: the target is the prompt colour's door (0), the prompt's position door 2; an
    episode at 0 reads the prompt, at 2 copies its position, at 1 or 3 goes to another door."""
    shares = destination_shares(np.array([0, 0, 2, 1, 3, NO_DOOR, 0, 2]), np.zeros(8, dtype=int),
                                np.zeros(8, dtype=int), np.full(8, 2))
    assert shares == pytest.approx({"target": 3 / 8, "prompt_colour": 0.0, "prompt_position": 2 / 8,
                                    "other_door": 2 / 8, "no_door": 1 / 8})


class Recording:
    """A policy that walks forward and records the first observations it is given."""

    def __init__(self, shown, seen):
        self.shown, self.seen = shown, seen

    def reset(self, episode_ids):
        self.first = True

    def act(self, observations):
        if self.first:
            self.seen.append(observations.copy())
            self.first = False
        return np.zeros(len(observations), dtype=np.int64)


def test_the_no_prompt_twin_plays_f_s_episodes_without_their_prompt():
    from dtla.stages.prompt_shift import play_condition

    heldout = split_tasks(190, 0).heldout
    store = TrajectoryStore.from_trajectories(run_episodes(OraclePolicy(), [EpisodeSpec(t, 9 + i)
                                                                            for i, t in enumerate(heldout)]))
    specs = cycled_specs(heldout, 40, seed=2)
    runs = {}
    for condition in ("no_cue", "no_cue_no_prompt"):
        shown, seen = [], []

        def policy_for(prompts, episodes):
            shown.append(prompts)
            return Recording(prompts, seen)

        played = play_condition(policy_for, specs, store, condition, np.random.default_rng(5),
                                frozenset(split_tasks(190, 0).train), 30)
        runs[condition] = played, shown, np.concatenate(seen)
    (f, f_shown, f_seen), (twin, twin_shown, twin_seen) = runs["no_cue"], runs["no_cue_no_prompt"]
    assert len(f_shown[0]) == len(f.specs) == len(specs) and twin_shown == [None]
    assert twin.specs == f.specs == specs  # the same episodes, the plain room's
    assert (twin.prompt_target_door == f.prompt_target_door).all() and (f.prompt_target_door != NO_DOOR).all()
    assert (f_seen == twin_seen).all()
    assert (f_seen[:, CENTRE[0], CENTRE[1]] == EMPTY_CELL).all()  # neither sees the ball


def test_the_twin_draws_f_s_prompts():
    from dtla.config import Params
    from dtla.stages.prompt_shift import prompt_rng

    params = Params()
    twin, f, c = (prompt_rng(params, "GoToDoorNew", k, 0).integers(1 << 30, size=4).tolist()
                  for k in ("no_cue_no_prompt", "no_cue", "other_wall"))
    assert twin == f and f != c  # (f)'s own draw, not (c)'s
