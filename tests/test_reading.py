"""The reading recipe's levers (``prompt_dtla_reading``), on hand-built rooms and tokens.

(i) the ball removed from a stored room, leaving the LAM's latents as they were; (ii) the
pairing rule: a prompt shares only the target's colour with the trajectory it prompts; (iii)
the loss mask: only the last trajectory's tokens count; (iv) the colour head's target, the
prompt's target colour at the prompt's last token; (v) the selection bonus of cue conflict.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import dtla  # noqa: F401  (registers the environments)
from dtla.config import AugmentationConfig, LAMConfig, PromptDTLAReadingConfig
from dtla.envs import Task
from dtla.envs.batched import BatchedGoToDoor
from dtla.models.lam import LatentActionModel
from dtla.models.observation import SparseObservations
from dtla.models.transformer import PromptTransformer, TransformerConfig
from dtla.training.augmentation import HeldoutRooms, door_colours, hide_ball
from dtla.training.evaluation import Evaluator, EvaluationPlan
from dtla.training.lam import encode_transitions
from dtla.training.prompt_dtla import (
    BatchAssembler, LabelledTrajectories, ReadingLevers, Segment, loss_mask, pack, prompt_ends, training_loss,
)
from dtla.training.rollout import EpisodeSpec, OraclePolicy, run_episodes

NO_HELDOUT = HeldoutRooms([])
CENTRE = (4, 4)
EMPTY, BALL = 1, 6  # minigrid's tile ids of an empty cell and a ball
# Colour ids: red 0, green 1, blue 2, purple 3, yellow 4, grey 5, orange 6, pink 7.
PURPLE_TOP = Task(("purple", "orange", "red", "green"), 0)
RED_TOP = Task(("red", "green", "blue", "yellow"), 0)
BLUE_RIGHT = Task(("yellow", "blue", "green", "red"), 1)


def oracle_trajectory(task: Task, seed: int) -> np.ndarray:
    """The (T + 1, 9, 9, 3) observations of the oracle's episode in ``task``'s room."""
    return run_episodes(OraclePolicy(), [EpisodeSpec(task, seed)], batch_size=1)[0].observations


# --- (i) no in-room cue ---------------------------------------------------------------------
def test_hiding_the_ball_empties_only_the_centre_of_the_flagged_rows():
    room = BatchedGoToDoor("random").reset([PURPLE_TOP] * 3, [1, 2, 3])  # (3, 9, 9, 3)
    assert room[0][CENTRE].tolist() == [BALL, 3, 0]  # a purple ball, like the top door
    hidden = hide_ball(room, np.array([True, False, True]))
    for i, flagged in enumerate([True, False, True]):
        assert hidden[i][CENTRE].tolist() == ([EMPTY, 0, 0] if flagged else [BALL, 3, 0])
        others = np.ones((9, 9), dtype=bool)
        others[CENTRE] = False
        assert (hidden[i][others] == room[i][others]).all()
    assert (room[0][CENTRE] == [BALL, 3, 0]).all()  # the input is left alone
    # A room without its ball is the reference room's empty cell, which the embedding must see.
    sparse, whole = SparseObservations.from_numpy(hidden), SparseObservations.from_numpy(room)
    assert not torch.equal(sparse.indices, whole.indices)


def test_hiding_the_ball_leaves_the_lam_s_latents_as_they_were():
    """The IDM sees o_t+1 - o_t, in which the static ball cancels: the same latents, bit for bit,
    on an oracle episode (a random LAM: the property is the network's, not its training's)."""
    torch.manual_seed(0)
    lam = LatentActionModel(LAMConfig()).eval()
    obs = oracle_trajectory(BLUE_RIGHT, 7)
    assert len(obs) >= 4
    without = hide_ball(obs)
    with_ball = encode_transitions(lam, torch.from_numpy(obs[:-1]), torch.from_numpy(obs[1:]))
    no_ball = encode_transitions(lam, torch.from_numpy(without[:-1]), torch.from_numpy(without[1:]))
    for a, b in zip(with_ball, no_ball):
        assert torch.equal(a, b)
    # A LAM that sees the pair (o_t, o_t+1) would see it: the params refuse that pairing.
    pair = LatentActionModel(LAMConfig(idm_input="pair", invariant_idm=False)).eval()
    assert not torch.equal(encode_transitions(pair, torch.from_numpy(obs[:-1]), torch.from_numpy(obs[1:]))[0],
                           encode_transitions(pair, torch.from_numpy(without[:-1]), torch.from_numpy(without[1:]))[0])


def three_rooms() -> tuple[list[Segment], LabelledTrajectories]:
    """Oracle trajectories of purple-top, red-top and blue-right rooms, latents 0, 1, 2."""
    segments = []
    for i, task in enumerate((PURPLE_TOP, RED_TOP, BLUE_RIGHT)):
        obs = oracle_trajectory(task, 11 + i)
        segments.append(Segment(obs, np.full((len(obs) - 1, 4), float(i), dtype=np.float32)))
    return segments, LabelledTrajectories(segments, [np.array([0]), np.array([1]), np.array([2])])


def six_colour_pair_sequences(seed: int):
    """The three rooms, their assembler with colour pairs, six sequences drawn (no augmentation)."""
    segments, data = three_rooms()
    assembler = BatchAssembler(data, 2, True, NO_HELDOUT, row_length=None, colour_pairs=True)
    rng = np.random.default_rng(seed)
    chosen = assembler.sample(6, rng)
    tables, _ = assembler.draws(chosen, AugmentationConfig(colour_permutation=False, rotation=False), rng)
    return segments, assembler, chosen, tables


def test_a_hidden_ball_is_removed_from_the_last_trajectory_of_flagged_sequences_only():
    _, assembler, chosen, tables = six_colour_pair_sequences(0)
    hidden = np.array([True, False, True, False, True, False])
    tokens = assembler.tokens(chosen, tables, hidden_ball=hidden)
    centre = tokens.observations[:, :, CENTRE[0], CENTRE[1], 0]  # (B, T) tiles
    real = tokens.sequence_ids.numpy() >= 0
    last = tokens.trajectory.numpy() == 1
    for b in range(6):
        assert (centre[b][real[b] & last[b]] == (EMPTY if hidden[b] else BALL)).all()
        assert (centre[b][real[b] & ~last[b]] == BALL).all()  # the prompt keeps its ball
    # The embedding's sparse input is that of the whole grid (the centre is among its entries).
    whole = SparseObservations.from_numpy(tokens.observations)
    for field in ("indices", "weights", "offsets"):
        assert torch.equal(getattr(tokens.sparse, field), getattr(whole, field)), field


def test_a_conflicting_ball_takes_another_door_s_colour_in_the_last_trajectory_only():
    segments, assembler, chosen, tables = six_colour_pair_sequences(3)
    offsets = np.array([0, 1, 2, 3, 0, 2])
    tokens = assembler.tokens(chosen, tables, ball_offset=offsets)
    plain = assembler.tokens(chosen, tables)
    real = tokens.sequence_ids.numpy() >= 0
    last = tokens.trajectory.numpy() == 1
    for b in range(6):
        query = segments[chosen[b, 1]].observations[0]
        doors = door_colours(query)
        # By hand: the ball takes the colour of the door k doors on (clockwise) from the target.
        expected = doors[([0, 0, 1][chosen[b, 1]] + offsets[b]) % 4]
        balls = tokens.observations[b][real[b] & last[b]][:, CENTRE[0], CENTRE[1]]
        assert (balls == [BALL, expected, 0]).all()
        assert (offsets[b] == 0) == (expected == doors[[0, 0, 1][chosen[b, 1]]])
        prompt = real[b] & ~last[b]
        assert (tokens.observations[b][prompt] == plain.observations[b][prompt]).all()  # the prompt keeps its ball
    # The LAM's latents do not see a recoloured static ball either.
    torch.manual_seed(0)
    lam = LatentActionModel(LAMConfig()).eval()
    obs = segments[0].observations
    recoloured = obs.copy()
    recoloured[:, CENTRE[0], CENTRE[1], 1] = 4
    for a, c in zip(encode_transitions(lam, torch.from_numpy(obs[:-1]), torch.from_numpy(obs[1:])),
                    encode_transitions(lam, torch.from_numpy(recoloured[:-1]), torch.from_numpy(recoloured[1:]))):
        assert torch.equal(a, c)


# --- (ii) the pairing rule -------------------------------------------------------------------
def test_colour_pairs_share_only_the_target_colour_in_a_hand_checked_case():
    segments, data = three_rooms()
    assembler = BatchAssembler(data, 2, True, NO_HELDOUT, row_length=None, colour_pairs=True)
    rng = np.random.default_rng(1)
    chosen = assembler.sample(200, rng)
    # A top-door room is prompted only by the right-door room, and the right-door room by either top one.
    assert set(map(tuple, chosen[chosen[:, 1] != 2].tolist())) == {(2, 0), (2, 1)}
    assert set(map(tuple, chosen[chosen[:, 1] == 2].tolist())) == {(0, 2), (1, 2)}
    tables, _ = assembler.draws(chosen, AugmentationConfig(colour_permutation=False, rotation=False), rng)
    tokens = assembler.tokens(chosen, tables)
    row = int(np.flatnonzero((chosen == [2, 0]).all(axis=1))[0])  # blue-right prompting purple-top
    prompt = tokens.observations[row][(tokens.trajectory[row] == 0).numpy() & (tokens.sequence_ids[row] >= 0).numpy()]
    # By hand: blue-right (yellow 4, blue 2, green 1, red 0) with its target's blue swapped for
    # purple-top's purple: (yellow 4, purple 3, green 1, red 0), its ball purple; target still right.
    for obs in prompt:
        assert door_colours(obs).tolist() == [4, 3, 1, 0] and obs[CENTRE].tolist() == [BALL, 3, 0]
    query = tokens.observations[row][(tokens.trajectory[row] == 1).numpy()][0]
    assert door_colours(query).tolist() == [3, 6, 0, 1]  # purple-top as it was: purple at the top
    # Shared: the target's colour (purple); not shared: its position (right vs top), and the room.
    in_prompt = (tokens.trajectory[row] == 0) & (tokens.sequence_ids[row] >= 0)
    assert tokens.target_colours[row][in_prompt].unique().tolist() == [3]
    assert tokens.doors[row][in_prompt].unique().tolist() == [1]
    # The same sequence from the red-top prompt: red 0 swapped for blue 2 (blue-right's target colour).
    row = int(np.flatnonzero((chosen == [1, 2]).all(axis=1))[0])
    first = tokens.observations[row][0]
    assert door_colours(first).tolist() == [2, 1, 0, 4] and first[CENTRE].tolist() == [BALL, 2, 0]


def test_colour_pairs_never_land_a_prompt_in_a_held_out_room():
    segments, _ = three_rooms()
    obs = oracle_trajectory(Task(("green", "red", "orange", "blue"), 1), 21)  # a second right-door room
    segments.append(Segment(obs, np.full((len(obs) - 1, 4), 3.0, dtype=np.float32)))
    data = LabelledTrajectories(segments, [np.array([i]) for i in range(4)])
    # Blue-right recoloured for purple-top, (yellow, purple, green, red) with the right door: held out.
    room = Task(("yellow", "purple", "green", "red"), 1)

    def prompt_rooms(heldout: HeldoutRooms) -> set[tuple[int, ...]]:
        assembler = BatchAssembler(data, 2, True, heldout, row_length=None, colour_pairs=True)
        rng = np.random.default_rng(2)
        chosen = assembler.sample(200, rng)
        tables, _ = assembler.draws(chosen, AugmentationConfig(colour_permutation=False, rotation=False), rng)
        tokens = assembler.tokens(chosen, tables)
        first = tokens.observations[:, 0]  # each sequence's prompt, its first observation
        return {(*door_colours(o).tolist(), int(d)) for o, d in zip(first, tokens.doors[:, 0])}

    code = (*room.colour_indices().tolist(), 1)
    assert code in prompt_rooms(NO_HELDOUT)  # drawn without the rule ...
    rooms = prompt_rooms(HeldoutRooms([room]))
    assert code not in rooms and (1, 3, 6, 2, 1) in rooms  # ... never with it: the other right-door room instead


# --- (iii) the loss mask, (iv) the colour head -----------------------------------------------
def two_sequences() -> tuple[list[list[Segment]], object]:
    a = Segment(np.zeros((3, 9, 9, 3), dtype=np.uint8) + 1, np.full((2, 4), 1.0, dtype=np.float32))
    b = Segment(np.zeros((4, 9, 9, 3), dtype=np.uint8) + 1, np.full((3, 4), 2.0, dtype=np.float32))
    return [[a, b], [b, a]]


@pytest.mark.parametrize("row_length", [None, 16])
def test_the_prompted_loss_counts_only_the_last_trajectory_s_tokens(row_length):
    sequences = two_sequences()
    tokens = pack(sequences, 4, row_length=row_length)
    every, prompted = loss_mask(tokens, False), loss_mask(tokens, True)
    assert every.sum() == 2 * (2 + 3) and prompted.sum() == 3 + 2  # by hand: the last trajectory's latents
    assert (tokens.trajectory[prompted] == 1).all() and torch.equal(prompted, every & (tokens.trajectory == 1))


def test_the_prompted_loss_ignores_the_first_trajectory_s_targets():
    torch.manual_seed(0)
    sequences = two_sequences()
    model = PromptTransformer(TransformerConfig(latent_dim=4, embedding_dim=16, n_heads=2, feedforward_dim=16)).eval()
    model.latents.fit(torch.randn(20, 4))
    tokens = pack(sequences, 4, row_length=16)
    changed = pack(sequences, 4, row_length=16)
    changed.targets[changed.trajectory == 0] += 5.0  # the prompts' own latents
    levers = ReadingLevers(prompted_loss=True)
    with torch.no_grad():
        assert training_loss(model, tokens, False, levers=levers).item() == pytest.approx(
            training_loss(model, changed, False, levers=levers).item(), rel=1e-6)
        assert training_loss(model, tokens, False).item() != pytest.approx(training_loss(model, changed, False).item())
        changed.targets[changed.trajectory == 1] += 5.0
        assert training_loss(model, tokens, False, levers=levers).item() != pytest.approx(
            training_loss(model, changed, False, levers=levers).item())


@pytest.mark.parametrize("row_length", [None, 16])
def test_the_colour_head_reads_at_each_prompt_s_last_token(row_length):
    tokens = pack(two_sequences(), 4, row_length=row_length)
    ends = prompt_ends(tokens)
    # By hand: sequence 0's prompt has 3 observations (index 2), sequence 1's has 4 (index 3).
    assert ends.sum() == 2
    positions = sorted((int(tokens.sequence_ids[r, t]) if tokens.sequence_ids is not None else r, int(t))
                       for r, t in ends.nonzero().tolist()) if row_length is None else None
    if row_length is None:
        assert positions == [(0, 2), (1, 3)]
    assert (tokens.trajectory[ends] == 0).all() and (tokens.timesteps[ends] == torch.tensor([2, 3])).all()


def test_the_colour_head_s_loss_is_the_cross_entropy_of_the_prompt_s_target_colour():
    segments, data = three_rooms()
    assembler = BatchAssembler(data, 2, True, NO_HELDOUT, colour_pairs=True)
    rng = np.random.default_rng(4)
    chosen = assembler.sample(8, rng)
    tokens = assembler.tokens(chosen, assembler.draws(chosen, AugmentationConfig(colour_permutation=False, rotation=False), rng)[0])
    torch.manual_seed(0)
    model = PromptTransformer(TransformerConfig(latent_dim=4, embedding_dim=16, n_heads=2, feedforward_dim=16,
                                                colour_head=True)).eval()
    model.latents.fit(torch.randn(20, 4))
    with torch.no_grad():
        base = training_loss(model, tokens, False, levers=ReadingLevers(prompted_loss=True))
        both = training_loss(model, tokens, False, levers=ReadingLevers(prompted_loss=True, colour_head_weight=2.0))
        ends = prompt_ends(tokens)
        features = model.features(tokens.sparse, tokens.previous_latents, tokens.is_start, tokens.timesteps,
                                  tokens.trajectory, tokens.sequence_ids)
        expected = torch.nn.functional.cross_entropy(model.colour(features)[ends], tokens.target_colours[ends])
    assert both.item() == pytest.approx(base.item() + 2.0 * expected.item(), rel=1e-5)
    # The target: the query's target colour (the prompt recoloured to it), e.g. purple 3 for purple-top.
    last_colour = np.array([door_colours(segments[q].observations[0])[[0, 0, 1][q]] for q in chosen[:, 1]])
    assert tokens.target_colours[ends].tolist() == last_colour[tokens.sequence_ids[ends].numpy()].tolist()


# --- (v) selection on cue conflict too -------------------------------------------------------
def test_the_selection_bonus_can_choose_another_checkpoint_than_the_return():
    specs = {env: [] for env in ("GoToDoorRandom", "GoToDoorNew")}
    plan = EvaluationPlan(specs, specs, 30, [1, 2], specs)
    returns = {"a": 0.6, "b": 0.5}
    evaluator = Evaluator(plan, lambda model, env, s, kind: model, selection_bonus=lambda model, env: {"a": 0.0, "b": 0.3}[model])
    import dtla.training.evaluation as evaluation
    original = evaluation.episode_returns
    evaluation.episode_returns = lambda policy, s, m: {"return": returns[policy], "optimal_return": 1.0}
    try:
        evaluator(1, "a")
        evaluator(2, "b")
    finally:
        evaluation.episode_returns = original
    assert evaluator.curve["GoToDoorRandom"] == [0.6, 0.5]
    assert evaluator.selection["GoToDoorRandom"] == [0.6, 0.8] and evaluator.best_models["GoToDoorRandom"] == "b"


# --- the params ----------------------------------------------------------------------------
def test_each_variant_turns_off_its_lever_alone():
    full = PromptDTLAReadingConfig()
    assert full.levers() == full
    changed = {v: {k for k, value in full.levers(v).model_dump().items() if value != getattr(full, k)}
               for v in ("ball", "door_pairs", "full_loss", "no_colour_head", "return_selection")}
    assert changed == {"ball": {"hidden_ball_share"}, "door_pairs": {"colour_pairs"}, "full_loss": {"prompted_loss"},
                       "no_colour_head": {"colour_head_weight"}, "return_selection": {"selection_conflict_weight"}}
    assert full.levers("ball").hidden_ball_share == 0 and full.levers("return_selection").selection_conflict_weight == 0


# --- the study's table --------------------------------------------------------------------
def test_the_study_table_formats_returns_and_shares_over_seeds():
    from dtla.report.reading_study import render_reading_study

    def results(values):
        return {"results": [{"env": "GoToDoorNew", "metric": "final_return", "value": v, "seed": s}
                            for s, v in enumerate(values)]}

    shift = {"seeds": {str(s): {"GoToDoorNew": {"cue_conflict": {"return": 0.1, "target": 0.2, "prompt_colour": p,
                                                                 "prompt_position": 0.1, "no_door": 0.0}}}
                       for s, p in enumerate((0.6, 0.8))}}
    text = render_reading_study({("prompt_dtla_reading", 1000): (results([0.5, 0.7]), shift),
                                 ("prompt_dtla_reading_ball", 1000): (None, None)})
    # By hand: mean 0.6, standard error 0.1414 / sqrt(2) = 0.10; prompt-colour share (0.6 + 0.8) / 2 = 0.70.
    assert "| reading recipe (full), N = 1000 | 0.60 ± 0.10 (2) | — | — | — | 0.10 ± 0.00 (2) | — | — | — |" in text
    assert "| reading recipe (full), N = 1000 | 0.20 | 0.70 | 0.10 | 0.00 |" in text
    assert "Not yet run (a row shows —): reading recipe, (i) off: the ball always shown, N = 1000." in text


def test_the_selection_s_cue_conflict_prompts_come_from_the_selection_s_own_tasks():
    from dtla.data.trajectories import TrajectoryStore
    from dtla.envs import all_tasks
    from dtla.training.reading import conflict_episodes

    tasks = all_tasks("GoToDoorRandom")
    rng = np.random.default_rng(0)
    chosen = [tasks[i] for i in rng.choice(len(tasks), size=60, replace=False)]
    store = TrajectoryStore.from_trajectories(
        run_episodes(OraclePolicy(), [EpisodeSpec(t, 100 + i) for i, t in enumerate(chosen)], batch_size=60))
    specs = [EpisodeSpec(t, 500 + i) for i, t in enumerate(chosen[:30])]
    played = conflict_episodes(specs, store, chosen[:30], frozenset(), seed=0)
    assert 0 < len(played.specs) <= 30
    index = {t: i for i, t in enumerate(tasks)}
    allowed = {index[t] for t in chosen[:30]}
    for spec, prompt, colour_door, position in zip(played.specs, played.prompt_index, played.prompt_colour_door,
                                                    played.prompt_target_door):
        assert store.task_index[prompt] in allowed  # never a demonstration of another task than the selection's
        room = spec.task.colour_indices()
        prompt_colour = store.door_colours[prompt][store.target_door[prompt]]
        assert room[colour_door] == prompt_colour and position == store.target_door[prompt]
        assert len({spec.task.target_door, int(colour_door), int(position)}) == 3  # three doors named
    assert conflict_episodes(specs, store, [], frozenset(), seed=0).specs == []  # no task: no bonus
