"""Condition (f), no cue: a room whose ball names no door, a prompt whose colour alone names the
target (its position another door), its paired no-prompt twin, and where its episodes went."""

from __future__ import annotations

import numpy as np
import pytest

from dtla.data.trajectories import TrajectoryStore
from dtla.envs import GoToDoorEnv, Task, all_tasks, split_tasks
from dtla.envs.batched import BatchedGoToDoor
from dtla.envs.colours import constants
from dtla.envs.gotodoor import CENTRE, FORWARD, TURN_CLOCKWISE
from dtla.training.evaluation import first_poses, start_poses
from dtla.training.rollout import EpisodeSpec, OraclePolicy, cycled_specs, run_episodes
from dtla.training.shift import (
    CONDITIONS, PROMPTED, NO_DOOR, PromptPool, choose_prompts, decoy_ball_colour, destination_shares, without_cue,
)

BALL = constants.OBJECT_TO_IDX["ball"]


def test_condition_f_is_placed_before_no_prompt_with_its_twin():
    assert CONDITIONS.index("no_cue") == CONDITIONS.index("no_prompt") - 1
    assert "no_cue" in PROMPTED and "no_cue_no_prompt" in CONDITIONS and "no_cue_no_prompt" not in PROMPTED
    # (a)-(e) keep their indices, so their prompt draws (seeded by the index) are today's.
    assert CONDITIONS[:5] == ("same_room", "same_wall", "other_wall", "turned", "cue_conflict")


def test_the_decoy_ball_has_a_colour_no_door_has():
    room = Task(("red", "green", "blue", "yellow"), 0)  # orange and purple are left
    assert [decoy_ball_colour(room, seed) for seed in (4, 7, 10)] == ["orange", "purple", "orange"]
    new = Task(("pink", "red", "green", "blue"), 0)  # yellow, orange and purple are left
    assert [decoy_ball_colour(new, seed) for seed in (0, 1, 2, 3)] == ["yellow", "orange", "purple", "yellow"]


@pytest.mark.parametrize("variant, task", [("random", Task(("red", "green", "blue", "yellow"), 2)),
                                           ("new", Task(("red", "pink", "blue", "yellow"), 1))])
def test_the_room_without_a_cue(variant, task):
    """The ball keeps its cell (the room's layout, start and reward unchanged) in a colour that no
    door has; the batched twin steps it as the minigrid env does."""
    env = GoToDoorEnv(variant=variant)
    plain, _ = env.reset(seed=3, options={"task": task})
    colour = decoy_ball_colour(task, 3)
    decoyed, _ = env.reset(seed=3, options={"task": task, "ball_colour": colour})
    differs = np.argwhere((plain != decoyed).any(axis=-1))
    assert differs.tolist() == [list(CENTRE)]  # only the ball's cell, and only its colour
    assert decoyed[CENTRE][0] == BALL and decoyed[CENTRE][1] == constants.COLOR_TO_IDX[colour]
    assert decoyed[CENTRE][1] not in task.colour_indices()
    twin = BatchedGoToDoor(variant)
    assert (twin.reset([task], [3], [colour])[0] == decoyed).all()
    for action in (FORWARD, TURN_CLOCKWISE, FORWARD, FORWARD):
        obs, reward, _, _, _ = env.step(action)
        stepped, rewards, _, _ = twin.step(np.array([action]))
        assert (stepped[0] == obs).all() and rewards[0] == reward
    with pytest.raises(ValueError, match="ball_colour 'teal'"):
        env.reset(seed=3, options={"task": task, "ball_colour": "teal"})


def test_an_episode_without_a_cue_has_its_optimal_return():
    """The oracle walks the decoyed room as the plain one: the same return from the same start."""
    specs = cycled_specs(all_tasks("GoToDoorRandom")[:8], 8, seed=1)
    plain, decoyed = run_episodes(OraclePolicy(), specs), run_episodes(OraclePolicy(), without_cue(specs))
    assert [e.episode_return for e in plain] == [e.episode_return for e in decoyed]
    for episode, spec in zip(decoyed, specs):
        ball = episode.observations[0][CENTRE]
        assert ball[0] == BALL and ball[1] not in spec.task.colour_indices()


@pytest.mark.parametrize("env", ["GoToDoorRandom", "GoToDoorNew"])
def test_the_no_cue_prompts_on_many_draws(env):
    """(f): the prompt's target has the episode's target colour at another door (on GoToDoorNew:
    pink elsewhere), its room another one, never a training task, never from the episode's start."""
    tasks = split_tasks(190, 0).heldout if env == "GoToDoorRandom" else all_tasks("GoToDoorNew")[::4]
    training = frozenset(split_tasks(190, 0).train)
    store = TrajectoryStore.from_trajectories(run_episodes(OraclePolicy(), [EpisodeSpec(t, 50 + i)
                                                                            for i, t in enumerate(tasks)]))
    specs = without_cue([EpisodeSpec(s.task, 50 + e % len(tasks)) for e, s in enumerate(cycled_specs(tasks, 300, 4))])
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
    assert twin.specs == f.specs  # the same episodes, the same decoy balls
    assert (twin.prompt_target_door == f.prompt_target_door).all() and (f.prompt_target_door != NO_DOOR).all()
    assert (f_seen == twin_seen).all()
    for first, spec in zip(f_seen, f.specs):
        assert first[CENTRE][1] not in spec.task.colour_indices()


def test_the_twin_draws_f_s_prompts():
    from dtla.config import Params
    from dtla.stages.prompt_shift import prompt_rng

    params = Params()
    twin, f, c = (prompt_rng(params, "GoToDoorNew", k, 0).integers(1 << 30, size=4).tolist()
                  for k in ("no_cue_no_prompt", "no_cue", "other_wall"))
    assert twin == f and f != c  # (f)'s own draw, not (c)'s
