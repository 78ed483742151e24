"""The distribution-shift conditions and the pose rule of every prompt: prompt choice on
hand-built tasks, the turned room, the cue conflict on many draws, and where an episode went
(calibrated on the BFS oracle's episodes, with and without epsilon-random actions)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from dtla.envs import GoToDoorEnv, Task, all_tasks, split_tasks
from dtla.envs.gotodoor import AGENT_TILE
from dtla.envs.oracle import agent_state, optimal_return
from dtla.training.augmentation import rotate
from dtla.training.evaluation import assign_prompts, away_from_start, first_poses, start_poses
from dtla.training.rollout import EpisodeSpec, NoisyOraclePolicy, OraclePolicy, cycled_specs, run_episodes
from dtla.data.trajectories import TrajectoryStore
from dtla.training.shift import (
    DESTINATIONS, NO_DOOR, PromptPool, choose_prompts, destination, destination_shares, turn_pose, turn_store,
    turn_task, turnable_tasks,
)

EPISODE = Task(("red", "green", "blue", "yellow"), 0)  # the red door, on the top wall
POSE = (2, 3, 1)
# The pool: (task, start pose); comments say which condition each one fits.
POOL = [
    (EPISODE, POSE),                                        # 0 own task from the episode's start: turned only
    (EPISODE, (5, 5, 0)),                                   # 1 own task: same_room, turned
    (Task(("red", "blue", "green", "purple"), 0), (1, 1, 2)),   # 2 red on top, another room: same_wall
    (Task(("green", "red", "blue", "yellow"), 1), (3, 3, 3)),   # 3 red on the right: other_wall
    (Task(("red", "yellow", "green", "blue"), 0), (6, 6, 0)),   # 4 same_wall, but a training task: never
    (Task(("blue", "green", "red", "yellow"), 2), POSE),        # 5 other_wall, but the episode's start: never
    (Task(("green", "blue", "yellow", "red"), 3), (7, 7, 1)),   # 6 red on the left: other_wall
    (Task(("green", "red", "blue", "yellow"), 0), (2, 2, 2)),   # 7 green, but on top (the target's wall): never
    (Task(("purple", "blue", "orange", "red"), 2), (6, 2, 3)),  # 8 orange on the bottom, not in the room: no
    (Task(("orange", "purple", "green", "red"), 2), (1, 6, 0)), # 9 green (the room's right door) at the bottom: cue_conflict
    (Task(("orange", "purple", "yellow", "blue"), 3), (4, 2, 1)),  # 10 blue (the room's bottom) on the left: cue_conflict
    (Task(("purple", "orange", "red", "blue"), 3), (5, 1, 0)),  # 11 blue on the left: cue_conflict
    (Task(("orange", "yellow", "blue", "green"), 3), (3, 6, 2)),  # 12 green on the left: cue_conflict
    (Task(("orange", "purple", "red", "yellow"), 3), (6, 5, 1)),  # 13 yellow at the room's yellow door: no
    (Task(("orange", "purple", "green", "red"), 2), POSE),      # 14 as 9, but the episode's start: never
]
TRAINING = frozenset({POOL[4][0]})


def pool() -> PromptPool:
    return PromptPool(np.array([t.colour_indices() for t, _ in POOL], dtype=np.int64),
                      np.array([t.target_door for t, _ in POOL]), np.array([p for _, p in POOL]))


@pytest.mark.parametrize("condition, expected", [
    ("same_room", {1}), ("turned", {0, 1}), ("same_wall", {2}), ("other_wall", {3, 6}),
    ("cue_conflict", {9, 10, 11, 12}), ("no_cue", {3, 6})])
def test_each_condition_chooses_only_its_prompts(condition, expected):
    episodes = 120
    choice = choose_prompts(condition, [EPISODE] * episodes, np.array([POSE] * episodes), pool(),
                            np.random.default_rng(0), TRAINING)
    assert set(choice.index.tolist()) == expected  # every fitting prompt drawn, no other
    walls = {1: 0, 2: 0, 3: 1, 6: 3, 9: 2, 10: 3, 11: 3, 12: 3}  # (f) no_cue: (c)'s prompts
    # The room's door of the prompt's target colour: red (top) for (a)-(d); (e): 9, 12 green (right),
    # 10, 11 blue (bottom).
    colour_door = {9: 1, 12: 1, 10: 2, 11: 2}
    if condition == "turned":
        assert set(choice.quarter_turns.tolist()) == {1, 2, 3}
        assert (choice.prompt_target_door == choice.quarter_turns).all()  # the red door turned off the top
    else:
        assert (choice.quarter_turns == 0).all()
        assert choice.prompt_target_door.tolist() == [walls[i] for i in choice.index]
    assert choice.prompt_colour_door.tolist() == [colour_door.get(int(i), 0) for i in choice.index]


def test_an_episode_without_a_fitting_prompt_gets_none():
    choice = choose_prompts("same_wall", [EPISODE], np.array([POSE]), pool(), np.random.default_rng(0),
                            TRAINING | {POOL[2][0]})
    assert choice.index.tolist() == [-1] and choice.prompt_target_door.tolist() == [-1]
    assert choice.prompt_colour_door.tolist() == [-1]


def test_a_turned_prompt_is_filtered_as_shown():
    """(d)'s filters apply to the room and the start as turned: turns 1 and 2 of the episode's task are
    training tasks, so only turn 3 is shown; demonstration 1 (5, 5, 0) turned by 3 starts at
    (5, 3, 3), the episode's start here, so only demonstration 0 turned by 3 (its (2, 3, 1) turned to
    (3, 6, 0)) remains."""
    training = frozenset({turn_task(EPISODE, 1), turn_task(EPISODE, 2)})
    episodes = 40
    choice = choose_prompts("turned", [EPISODE] * episodes, np.array([(5, 3, 3)] * episodes), pool(),
                            np.random.default_rng(1), training)
    assert set(zip(choice.index.tolist(), choice.quarter_turns.tolist())) == {(0, 3)}
    assert (choice.prompt_target_door == 3).all()  # the red door on the left wall
    every_turn_trained = training | {turn_task(EPISODE, 3)}
    none = choose_prompts("turned", [EPISODE], np.array([POSE]), pool(), np.random.default_rng(1), every_turn_trained)
    assert none.index.tolist() == [-1]
    assert turnable_tasks([EPISODE, POOL[2][0]], every_turn_trained) == (POOL[2][0],)


def test_turn_pose_is_how_rotate_turns_an_observation():
    assert turn_pose(np.array([2, 3, 1]), 1).tolist() == [5, 2, 2]  # (x, y) -> (8 - y, x), heading + 1
    assert turn_pose(np.array([[2, 3, 1]]), 2).tolist() == [[6, 5, 3]]
    assert turn_pose(np.array([2, 3, 3]), 4).tolist() == [2, 3, 3]
    observation = np.zeros((1, 9, 9, 3), dtype=np.uint8)
    observation[0, 2, 3] = (AGENT_TILE, 0, 1)
    for k in range(4):
        assert list(agent_state(rotate(observation, np.array([k]))[0])) == turn_pose(np.array([2, 3, 1]), k).tolist()


def oracle_store(specs: list[EpisodeSpec]) -> TrajectoryStore:
    return TrajectoryStore.from_trajectories(run_episodes(OraclePolicy(), specs))


def test_the_pose_rule():
    poses = np.array([[2, 3, 1], [2, 3, 0], [3, 2, 1], [2, 3, 1]])
    assert away_from_start(poses, np.array([2, 3, 1])).tolist() == [False, True, True, False]  # cell and heading


def test_assign_prompts_never_gives_a_prompt_from_the_episodes_start():
    """Table 5's evaluation (and ``play``): random episodes, each task with three demonstrations,
    one of them from the very start of some episode."""
    tasks = all_tasks("GoToDoorRandom")[:6]
    specs = cycled_specs(tasks, 300, seed=3)
    demos = [EpisodeSpec(t, s.reset_seed) for t in tasks for s in [x for x in specs if x.task == t][:1]]
    demos += [EpisodeSpec(t, 1000 + 10 * i + k) for i, t in enumerate(tasks) for k in range(2)]
    store = oracle_store(demos)
    poses, starts = first_poses(store), start_poses(specs)
    chosen = assign_prompts("GoToDoorRandom", specs, list(range(len(store))), store, seed=0)
    for spec, pose, k in zip(specs, starts, chosen):
        assert all_tasks("GoToDoorRandom")[store.task_index[k]] == spec.task
        assert (poses[k] != pose).any()
    assert len(set(chosen)) == len(store)  # every demonstration is drawn for the episodes it may prompt
    first = next(x for x in specs if x.task == tasks[0])
    assert (poses[0] == start_poses([first])[0]).all()  # the pool does hold an episode's start


def test_assign_prompts_refuses_when_the_only_demonstration_starts_at_the_episodes_start():
    spec = EpisodeSpec(EPISODE, 7)
    store = oracle_store([spec, EpisodeSpec(Task(("red", "green", "blue", "yellow"), 1), 8)])
    with pytest.raises(ValueError, match="starts at the episode's start"):
        assign_prompts("GoToDoorRandom", [spec], list(range(len(store))), store, seed=0)
    assert assign_prompts("GoToDoorRandom", [EpisodeSpec(EPISODE, 9)], ["a", "b"], store, seed=0) == ["a"]


def test_control_prompts_start_from_distinct_poses():
    from dtla.stages.control_prompts import PER_TASK, distinct_start_resets

    for task in all_tasks("GoToDoorNew")[:20]:
        seeds = distinct_start_resets(task, PER_TASK, np.random.default_rng(0))
        poses = start_poses([EpisodeSpec(task, s) for s in seeds])
        assert len(seeds) == PER_TASK == 2 and (poses[0] != poses[1]).any()


@pytest.mark.parametrize("episode_env", ["GoToDoorRandom", "GoToDoorNew"])
def test_the_cue_conflict_prompts_on_many_draws(episode_env):
    """(e): the prompt's target colour is not the ball's and is a door of the episode's room, its
    target position is neither that door nor the ball's door, its room another one, never a training
    task, never from the episode's start. GoToDoorNew's episodes draw from GoToDoorRandom's demonstrations."""
    split = split_tasks(190, 0)
    training = frozenset(split.train)
    pool_specs = [EpisodeSpec(t, 50 + i) for i, t in enumerate(split.heldout)] + [EpisodeSpec(split.train[0], 1)]
    store = oracle_store(pool_specs)
    tasks = split.heldout if episode_env == "GoToDoorRandom" else all_tasks("GoToDoorNew")
    # A start pose depends on the reset seed alone: each episode starts where demonstration e % 190 does.
    specs = [EpisodeSpec(s.task, 50 + e % len(split.heldout)) for e, s in enumerate(cycled_specs(tasks, 400, seed=4))]
    poses = start_poses(specs)
    choice = choose_prompts("cue_conflict", [s.task for s in specs], poses, PromptPool.of(store),
                            np.random.default_rng(2), training)
    assert (choice.index >= 0).all() and (choice.index < len(split.heldout)).all()  # never the training task
    demo_poses = first_poses(store)
    for e, spec in enumerate(specs):
        n, doors = choice.index[e], spec.task.colour_indices()
        colour = store.door_colours[n][store.target_door[n]]
        c, p = int(np.flatnonzero(doors == colour)[0]), int(store.target_door[n])
        assert colour != doors[spec.task.target_door] and len({c, p, spec.task.target_door}) == 3
        assert (choice.prompt_colour_door[e], choice.prompt_target_door[e]) == (c, p)
        assert not (store.door_colours[n] == doors).all() and (demo_poses[n] != poses[e]).any()
    assert len(set(choice.index.tolist())) > 50  # drawn among many rooms


def frames(poses: list[tuple[int, int, int]]) -> np.ndarray:
    """Observations holding only the agent, at each (x, y, heading)."""
    obs = np.zeros((len(poses), 9, 9, 3), dtype=np.uint8)
    for i, (x, y, heading) in enumerate(poses):
        obs[i, x, y] = (AGENT_TILE, 0, heading)
    return obs


# Headings: 0 east, 1 south, 2 west, 3 north. Approach cells: top (4, 1), right (7, 4), bottom (4, 7), left (1, 4).
E, S, W, N = 0, 1, 2, 3


def test_destination_is_the_door_reached_facing_it_or_where_the_episode_ends():
    # Walking east through the top door's approach cell (4, 1) does not count; ending at the right one's (7, 4) does.
    assert destination(frames([(3, 1, E), (4, 1, E), (5, 1, E), (6, 1, E), (7, 1, E), (7, 1, S), (7, 2, S),
                               (7, 3, S), (7, 4, S)])) == 1
    # Entering (4, 1) and turning there to head elsewhere does not count (the rule before counted it) ...
    assert destination(frames([(3, 1, E), (4, 1, E), (4, 1, S), (4, 2, S), (4, 3, S)])) == NO_DOOR
    # ... nor turning through the door's heading (north) on the way round to the west.
    assert destination(frames([(3, 1, E), (4, 1, E), (4, 1, N), (4, 1, W), (3, 1, W)])) == NO_DOOR
    # Turning to face the door and staying so for a step counts, even if it walks on later.
    assert destination(frames([(3, 1, E), (4, 1, E), (4, 1, N), (4, 1, N), (4, 1, E), (5, 1, E)])) == 0
    # Arriving by a step facing the right door and staying (a blocked forward) counts; moving off at once does not.
    assert destination(frames([(6, 4, E), (7, 4, E), (7, 4, E), (7, 4, N), (7, 3, N)])) == 1
    assert destination(frames([(6, 4, E), (7, 4, E), (7, 4, N), (7, 3, N)])) == NO_DOOR
    # A start on (4, 1) facing the door is no arrival: it counts only where the episode ends there.
    assert destination(frames([(4, 1, N), (4, 1, N), (4, 1, N)])) == 0
    assert destination(frames([(4, 1, N)])) == 0
    assert destination(frames([(4, 1, N), (4, 1, E), (5, 1, E), (6, 1, E)])) == NO_DOOR
    # The first door reached: the bottom one, then it ends at the left one.
    assert destination(frames([(4, 6, S), (4, 7, S), (4, 7, S), (4, 7, W), (3, 7, W), (2, 7, W), (1, 7, W),
                               (1, 7, N), (1, 6, N), (1, 5, N), (1, 4, N)])) == 2
    assert destination(frames([(2, 4, W), (1, 4, W)])) == 3  # ends at the left
    assert destination(frames([(1, 3, S), (1, 4, S), (1, 5, S), (1, 6, S)])) == NO_DOOR  # only walked through (1, 4)
    assert destination(frames([(2, 2, E), (2, 2, E), (3, 2, E)])) == NO_DOOR


def test_destination_shares_are_a_partition():
    # Target 0; the prompt's colour at door 1, its position door 2; (e)'s five kinds, then a no-prompt
    # episode (both prompt doors -1) at door 1: another door.
    shares = destination_shares(np.array([0, 1, 2, 3, NO_DOOR, 1]), np.zeros(6, dtype=int),
                                np.array([1, 1, 1, 1, 1, -1]), np.array([2, 2, 2, 2, 2, -1]))
    assert list(shares) == list(DESTINATIONS)
    assert shares == pytest.approx({"target": 1 / 6, "prompt_colour": 1 / 6, "prompt_position": 1 / 6,
                                    "other_door": 2 / 6, "no_door": 1 / 6})
    # (c): the prompt's colour door is the target's: a stop there is the target.
    assert destination_shares(np.array([0, 2]), np.array([0, 0]), np.array([0, 0]), np.array([2, 2]))["target"] == 0.5


@pytest.mark.parametrize("env", ["GoToDoorRandom", "GoToDoorNew"])
def test_the_oracles_episodes_go_to_the_target(env):
    """Calibration: the BFS oracle's episodes from 1,200 random start states per env all classify
    as the target (at least 99% is the bar), though the oracle enters another door's approach
    cell first in some of them."""
    tasks = all_tasks(env)
    specs = cycled_specs(tasks, 1200, seed=8)
    episodes = run_episodes(OraclePolicy(), specs)
    went = np.array([destination(e.observations) for e in episodes])
    targets = np.array([s.task.target_door for s in specs])
    assert (went == targets).mean() >= 0.99
    assert (went == targets).all()  # measured: every one


@pytest.mark.parametrize("epsilon", [0.1, 0.2, 0.3])
def test_the_straying_oracles_successes_go_to_the_target(epsilon):
    """Calibration: the BFS oracle taking a random action with probability epsilon strays across
    other doors' approach cells, turning on them; of its successful episodes at least 99% are
    classed as the target (measured over 10,000 per env: >= 99.6%, docs/deviations.md)."""
    for env in ("GoToDoorRandom", "GoToDoorNew"):
        specs = cycled_specs(all_tasks(env), 600, seed=8)
        episodes = run_episodes(NoisyOraclePolicy(epsilon, seed=0), specs)
        succeeded = np.array([e.episode_return > 0 for e in episodes])
        went = np.array([destination(e.observations) for e in episodes])
        targets = np.array([s.task.target_door for s in specs])
        assert succeeded.mean() >= 0.99, env
        assert (went == targets)[succeeded].mean() >= 0.99, env


def shift_metrics(values: dict[str, list[float]], env: str = "GoToDoorNew") -> dict:
    """A prompt_shift metrics file whose seeds have the given returns per condition."""
    seeds = len(next(iter(values.values())))
    shares = {"target": 0.5, "prompt_colour": 0.1, "prompt_position": 0.2, "other_door": 0.15, "no_door": 0.05}
    return {"seeds": {str(s): {env: {c: {"return": v[s], **shares} for c, v in values.items()}}
                      for s in range(seeds)}}


def test_reads_task_claim_and_the_shift_table():
    from dtla.report.shift import reads_task_under_shift, render_shift, shift_families, turned_keeps_result

    metrics = shift_metrics({"same_room": [0.70, 0.72, 0.74], "same_wall": [0.7, 0.7, 0.7],
                             "other_wall": [0.26, 0.28, 0.30], "turned": [0.66, 0.68, 0.70],
                             "cue_conflict": [0.30, 0.31, 0.32], "no_cue": [0.50, 0.52, 0.54]})
    # The claims on (a)-(f) alone; the table below also shows a no-prompt row of one seed.
    prompted = copy.deepcopy(metrics)
    metrics["seeds"]["0"]["GoToDoorNew"]["no_prompt"] = {"return": 0.40, "target": 0.5, "other_door": 0.15,
                                                         "no_door": 0.05, "prompt_colour": 0.0, "prompt_position": 0.0}
    dropped = reads_task_under_shift(prompted, "x", "GoToDoorNew", "other_wall")
    # Paired over the model's seeds: (c) − (a) = 0.26 − 0.70, 0.28 − 0.72, 0.30 − 0.74 = −0.44 on every
    # seed, the interval the point, below −0.10.
    assert dropped.interval.estimate == pytest.approx(-0.44)
    assert dropped.interval.high == pytest.approx(-0.44) and dropped.interval.paired
    assert dropped.verdict == "contradicted"
    kept = reads_task_under_shift(prompted, "x", "GoToDoorNew", "turned")  # −0.04 on every seed: above −0.10
    assert kept.interval.estimate == pytest.approx(-0.04) and kept.verdict == "reproduces"
    same = {0: 0.70, 1: 0.71, 2: 0.72}
    assert turned_keeps_result(same, same, 1000).verdict == "reproduces"  # 0 on every seed, above −0.05
    policy = {"results": [{"env": "GoToDoorNew", "metric": "final_return", "value": 0.7}]}
    text = render_shift({("prompt_dtla", 1000): metrics}, {("prompt_dtla", 1000): policy},
                        {"bc": policy}, 1000, 500)
    assert ("| Prompt-DTLA, N = 1000 | 0.72 ± 0.01 (3) | 0.70 ± 0.00 (3) | 0.28 ± 0.01 (3) | 0.68 ± 0.01 (3) "
            "| 0.31 ± 0.01 (3) | 0.52 ± 0.01 (3) | 0.40 (1) | — | 0.70 / — / — |") in text  # no (f) twin scored
    assert "| BC, N = 1000 (no prompt) | 0.70 (1) | — | — | — | — | — | — | — | — |" in text
    # Where it went: (a) and no prompt target / other / none; (c), (d), (f) with the prompt's position; (e) all five.
    assert ("| Prompt-DTLA, N = 1000 | 0.50 / — / — / 0.15 / 0.05 | 0.50 / — / 0.20 / 0.15 / 0.05 "
            "| 0.50 / — / 0.20 / 0.15 / 0.05 | 0.50 / 0.10 / 0.20 / 0.15 / 0.05 | 0.50 / — / 0.20 / 0.15 / 0.05 "
            "| 0.50 / — / — / 0.15 / 0.05 | — / — / — / — / — |") in text
    # Chance, a door at random: 1/4 per named door, the rest to another door ((f): two of them), none 0.
    assert ("| chance (a door at random) | 0.25 / — / — / 0.75 / 0.00 | 0.25 / — / 0.25 / 0.50 / 0.00 "
            "| 0.25 / — / 0.25 / 0.50 / 0.00 | 0.25 / 0.25 / 0.25 / 0.25 / 0.00 | 0.25 / — / 0.25 / 0.50 / 0.00 "
            "| 0.25 / — / — / 0.75 / 0.00 | 0.25 / — / 0.25 / 0.50 / 0.00 |") in text
    assert text.count("| (a) same room | (c) other wall | (d) turned | (e) cue conflict | (f) no cue | no prompt "
                      "| (f) without its prompt |") == 2  # per env
    assert "**contradicted**" not in text  # the claims are rows of the claim tables, not of this section
    turned = {"results": [{"env": "GoToDoorNew", "metric": "final_return", "seed": s, "value": v}
                          for s, v in enumerate((0.60, 0.61, 0.62))]}
    today = {"results": [{"env": "GoToDoorNew", "metric": "final_return", "seed": s, "value": v}
                         for s, v in enumerate((0.70, 0.71, 0.72))]}
    found = {family.key: family for family in shift_families(
        {("prompt_dtla", 1000): prompted}, {("prompt_dtla", 1000): today, ("prompt_dtla_turned", 1000): turned})}
    reads, keeps = found["shift-reads-task"], found["shift-turned-keeps"]
    # Condition (c) on GoToDoorNew only (the metrics hold one env): contradicted; (d) reproduces.
    assert [c.verdict for c in reads.claims] == ["contradicted", "reproduces"]
    assert reads.headline_claim.where[-1] == ("condition", "(c) other room, other wall")
    # −0.10 on every seed: below −0.05.
    assert keeps.claims[0].interval.estimate == pytest.approx(-0.10) and keeps.claims[0].verdict == "contradicted"


def test_the_turned_recipe_turns_each_stitched_trajectory_on_its_own():
    from dtla.config import AugmentationConfig
    from dtla.training.augmentation import HeldoutRooms, target_door
    from dtla.training.prompt_dtla import BatchAssembler, LabelledTrajectories, Segment

    tasks = [Task(("red", "green", "blue", "yellow"), 1), Task(("purple", "orange", "green", "red"), 1)]
    demos = run_episodes(OraclePolicy(), [EpisodeSpec(t, s) for t in tasks for s in range(3)])
    segments = [Segment(d.observations, np.zeros((d.length, 4), dtype=np.float32)) for d in demos]
    assembler = BatchAssembler(LabelledTrajectories(segments, [np.arange(3), np.arange(3, 6)]), 2, True,
                               HeldoutRooms([]))
    none = AugmentationConfig(colour_permutation=False, rotation=False)

    def sequence_doors(p: float) -> list[set[int]]:
        tokens = assembler.batch(64, none, np.random.default_rng(0), p)
        real = (tokens.sequence_ids >= 0).numpy()
        # Each token's target door, read from its observation's ball, is the door head's target.
        assert [target_door(o) for o in tokens.observations[real]] == tokens.doors.numpy()[real].tolist()
        ids, doors = tokens.sequence_ids.numpy()[real], tokens.doors.numpy()[real]
        return [set(doors[ids == i].tolist()) for i in np.unique(ids)]

    assert all(d == {1} for d in sequence_doors(0.0))  # stitched in one room: the target on the right wall
    turned = sequence_doors(1.0)
    assert any(len(d) == 2 for d in turned) and any(d != {1} for d in turned)
