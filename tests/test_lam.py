"""The LAM's networks, quantiser and training: shapes and counts worked out by hand for 9x9."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import dtla  # noqa: F401
from dtla.config import LAMConfig
from dtla.data.trajectories import ObservationTrajectories, TrajectoryStore
from dtla.envs import split_tasks
from dtla.envs.oracle import agent_state, transition
from dtla.models.encoder import Encoder, UNetDecoder
from dtla.models.inverse_dynamics import TransitionEncoder
from dtla.models.lam import LatentActionModel, reconstruction_loss
from dtla.models.observation import agent_heading, centre_change, one_hot_planes, rotate_clockwise, to_agent_frame
from dtla.models.quantiser import EMAVectorQuantiser
from dtla.training.lam import train_lam
from dtla.training.rollout import OraclePolicy, episode_specs, run_episodes

TABLE2 = dict(channels=[16, 32, 32, 64], kernel_sizes=[3, 3, 2, 2])


def n_params(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


@pytest.fixture(scope="module")
def oracle_store() -> TrajectoryStore:
    tasks = split_tasks(190, 0).train[:6]
    return TrajectoryStore.from_trajectories(run_episodes(OraclePolicy(), episode_specs(tasks, 2, 0)))


# --- shapes and parameter counts, by hand ----------------------------------------------
# Block(in, out, k) = conv (in*out*k*k + out) + batch norm (2*out) + residual (2 * (out*out*9 + out)).
# 23 one-hot planes in: 8000 + 23200 + 22688 + 82240 = 136128.
ENCODER_23 = (23 * 16 * 9 + 16 + 32 + 2 * (16 * 16 * 9 + 16)) + (16 * 32 * 9 + 32 + 64 + 2 * (32 * 32 * 9 + 32)) \
    + (32 * 32 * 4 + 32 + 64 + 2 * (32 * 32 * 9 + 32)) + (32 * 64 * 4 + 64 + 128 + 2 * (64 * 64 * 9 + 64))


def test_encoder_shapes_and_parameters():
    encoder = Encoder(23, **TABLE2)
    maps = encoder(torch.zeros(2, 23, 9, 9))
    assert [tuple(m.shape) for m in maps] == [(2, 16, 7, 7), (2, 32, 5, 5), (2, 32, 4, 4), (2, 64, 3, 3)]
    assert ENCODER_23 == 136128
    assert n_params(encoder) == 136128


def test_unet_decoder_shapes_and_parameters():
    decoder = UNetDecoder(TABLE2["channels"], TABLE2["kernel_sizes"], 23)
    skips = [torch.zeros(2, 16, 7, 7), torch.zeros(2, 32, 5, 5), torch.zeros(2, 32, 4, 4), torch.zeros(2, 64, 3, 3)]
    assert decoder(skips[-1], skips).shape == (2, 23, 9, 9)
    # ConvT 64->32 k2 (8224) + BN + res32 = 26784; ConvT (32+32)->32 k2 = 26784;
    # ConvT (32+32)->16 k3 (9232) + 32 + 4640 = 13904; ConvT (16+16)->16 k3 (4624) + 32 + 4640 = 9296;
    # 1x1 head 16->23 = 391.
    assert n_params(decoder) == 26784 + 26784 + 13904 + 9296 + 391 == 77159


def test_lam_parameter_count_and_output_shapes():
    model = LatentActionModel(LAMConfig())
    # IDM: encoder 136128 + embedding 64->256 (16640) + MLP 256->128->128->64 (32896 + 16512 + 8256).
    assert n_params(model.idm) == 136128 + 16640 + 32896 + 16512 + 8256 == 210432
    # FDM: encoder 136128 + inject (576+64)->256->576 (164096 + 148032) + decoder 77159.
    assert n_params(model.fdm) == 136128 + 164096 + 148032 + 77159 == 525415
    assert n_params(model.quantiser) == 0  # the EMA codebook is buffers, not parameters
    obs = torch.zeros(5, 9, 9, 3, dtype=torch.uint8)
    out = model(obs, obs)
    assert out.logits.shape == (5, 23, 9, 9)
    assert out.latents.shape == out.quantised.codes.shape == (5, 64)
    assert out.quantised.indices.shape == (5,)


def test_vpt_idm_parameter_count():
    idm = TransitionEncoder(TABLE2["channels"], TABLE2["kernel_sizes"], 256, [128, 128], 6)
    assert n_params(idm) == 210432 - (128 * 64 + 64) + (128 * 6 + 6) == 202950
    flat = TransitionEncoder(TABLE2["channels"], TABLE2["kernel_sizes"], 256, [128, 128], 6,
                             idm_input="pair", invariant=False)
    # 46 input planes: the first conv has 23 * 16 * 9 more weights; embedding from 64*3*3 = 576.
    assert n_params(flat) == 202950 + 23 * 16 * 9 + (576 - 64) * 256
    assert flat(torch.zeros(3, 9, 9, 3, dtype=torch.uint8), torch.zeros(3, 9, 9, 3, dtype=torch.uint8)).shape == (3, 6)


# --- the quantiser ---------------------------------------------------------------------
def test_ema_codebook_update_by_hand():
    vq = EMAVectorQuantiser(num_codes=2, code_dim=2, decay=0.5, beta=0.1)
    vq.codebook.copy_(torch.tensor([[0.0, 0.0], [10.0, 10.0]]))
    vq.ema_sum.copy_(vq.codebook)
    latents = torch.tensor([[1.0, 0.0], [3.0, 0.0], [10.0, 12.0]], requires_grad=True)
    out = vq(latents)
    assert out.indices.tolist() == [0, 0, 1]
    # count = 0.5 * 1 + 0.5 * [2, 1] = [1.5, 1]; sum_0 = 0.5 * 0 + 0.5 * [4, 0] = [2, 0];
    # sum_1 = 0.5 * [10, 10] + 0.5 * [10, 12] = [10, 11]; code = sum / count.
    assert torch.allclose(vq.ema_count, torch.tensor([1.5, 1.0]))
    assert torch.allclose(vq.codebook, torch.tensor([[4 / 3, 0.0], [10.0, 11.0]]))
    # beta * mean squared distance to the (updated) code: 0.1 * (1/9 + 25/9 + 1) / 3 = 35/270.
    assert out.commitment_loss.item() == pytest.approx(35 / 270, rel=1e-5)
    # usage [2/3, 1/3]: perplexity exp(-(2/3 ln 2/3 + 1/3 ln 1/3)).
    assert out.perplexity.item() == pytest.approx(math.exp(-(2 / 3 * math.log(2 / 3) + 1 / 3 * math.log(1 / 3))), rel=1e-5)
    # Straight-through: the forward value is the code, the gradient passes to the latent as is.
    assert torch.allclose(out.codes, vq.codebook[out.indices])
    out.codes.sum().backward()
    assert torch.equal(latents.grad, torch.ones(3, 2))


def test_unused_code_stays_and_eval_does_not_update():
    vq = EMAVectorQuantiser(num_codes=2, code_dim=1, decay=0.9, beta=0.05)
    vq.codebook.copy_(torch.tensor([[0.0], [100.0]]))
    vq.ema_sum.copy_(vq.codebook)
    vq(torch.tensor([[1.0], [2.0]]))
    assert vq.codebook[1].item() == pytest.approx(100.0)
    frozen = vq.codebook.clone()
    vq.eval()
    vq(torch.tensor([[5.0]]))
    assert torch.equal(vq.codebook, frozen)


# --- observations: one-hot, rotation, centring -----------------------------------------
def test_one_hot_planes():
    obs = torch.zeros(1, 9, 9, 3, dtype=torch.uint8)
    obs[0, 2, 5] = torch.tensor([10, 0, 3])  # the agent at (2, 5) facing north
    planes = one_hot_planes(obs)
    assert planes.shape == (1, 23, 9, 9)
    assert planes.sum().item() == 81 * 3  # one class per channel per cell
    assert planes[0, 10, 2, 5] == 1 and planes[0, 11 + 0, 2, 5] == 1 and planes[0, 19 + 3, 2, 5] == 1


def test_rotation_is_consistent_with_the_dynamics(oracle_store):
    """Turning the room turns the transition: rotated o_t, the same action -> rotated o_t+1."""
    observations = torch.from_numpy(oracle_store.observations)
    store_obs = oracle_store.observations_only()
    starts, nexts = store_obs.transition_indices()
    for k in range(4):
        before = rotate_clockwise(observations[starts], k).numpy()
        after = rotate_clockwise(observations[nexts], k).numpy()
        for b, a, action in zip(before, after, oracle_store.actions):
            assert transition(*agent_state(b), int(action)) == agent_state(a)
    obs = observations[:1]
    assert torch.equal(rotate_clockwise(rotate_clockwise(obs, 1), 3), obs)
    # One clockwise turn: cell (x, y) -> (8 - y, x); the top door (4, 0) goes to the right (8, 4).
    assert torch.equal(rotate_clockwise(obs, 1)[0, 8, 4], obs[0, 4, 0])


def test_centre_change_moves_the_change_to_the_middle():
    change = torch.zeros(1, 23, 9, 9)
    change[0, 10, 1, 7], change[0, 10, 2, 7] = -1.0, 1.0  # the agent steps east from (1, 7)
    centred = centre_change(change)
    # Centre of change (1.5, 7) rounds to (2, 7), which moves to (4, 4).
    assert centred[0, 10, 3, 4] == -1 and centred[0, 10, 4, 4] == 1 and centred.abs().sum() == 2
    assert torch.equal(centre_change(torch.zeros(1, 23, 9, 9)), torch.zeros(1, 23, 9, 9))


def test_agent_frame_faces_east(oracle_store):
    observations = torch.from_numpy(oracle_store.observations)
    starts, nexts = oracle_store.observations_only().transition_indices()
    obs, next_obs = to_agent_frame(observations[starts], observations[nexts])
    assert (agent_heading(obs) == 0).all()
    for b, a, action in zip(obs.numpy(), next_obs.numpy(), oracle_store.actions):
        x, y, _ = agent_state(b)
        expected = {0: (x + 1, y, 0), 1: (x, y, 1), 2: (x, y, 3)}[int(action)]  # east step, south, north
        assert agent_state(a) == expected


def test_invariant_idm_gives_one_output_per_relative_move(oracle_store):
    """Eval-mode outputs depend only on the action: same for every place and heading."""
    torch.manual_seed(0)
    idm = TransitionEncoder(TABLE2["channels"], TABLE2["kernel_sizes"], 32, [16], 8).eval()
    observations = torch.from_numpy(oracle_store.observations)
    starts, nexts = oracle_store.observations_only().transition_indices()
    with torch.no_grad():
        out = idm._forward(observations[starts], observations[nexts])  # no de-duplication
        fast = idm(observations[starts], observations[nexts])
    assert torch.allclose(out, fast, atol=1e-6)
    actions = oracle_store.actions
    assert {0, 1, 2} <= set(actions.tolist())
    for action in (0, 1, 2):  # one output per move, wherever the agent is and whichever way it faces
        group = out[torch.from_numpy(actions == action)]
        assert torch.allclose(group, group[0].expand_as(group), atol=1e-4)


# --- the LAM's data path ---------------------------------------------------------------
def test_lam_data_path_cannot_see_actions(oracle_store):
    view = oracle_store.observations_only()
    assert isinstance(view, ObservationTrajectories)
    assert not hasattr(view, "actions") and not hasattr(view, "rewards")
    config = LAMConfig(num_codes=4, code_dim=8, embedding_dim=16, hidden_sizes=[16], train_steps=3,
                       warmup_steps=1, batch_size=8, log_every=1)
    first, _ = train_lam(view, config, seed=3)
    scrambled = TrajectoryStore(**{**{k: getattr(oracle_store, k) for k in (
        "observations", "rewards", "lengths", "door_colours", "target_door", "task_index",
        "optimal_return", "reset_seed")}, "actions": np.zeros_like(oracle_store.actions) + 5})
    second, history = train_lam(scrambled.observations_only(), config, seed=3)
    for (name, a), (_, b) in zip(first.state_dict().items(), second.state_dict().items()):
        assert torch.equal(a, b), name
    assert [row["step"] for row in history.rows] == [1, 2, 3]


def test_reconstruction_loss_is_zero_for_a_perfect_prediction():
    obs = torch.zeros(2, 9, 9, 3, dtype=torch.uint8)
    obs[..., 0] = 2
    logits = one_hot_planes(obs) * 50.0
    assert reconstruction_loss(logits, obs).item() == pytest.approx(0.0, abs=1e-6)
    # Uniform logits: ln 11 + ln 8 + ln 4 per cell.
    assert reconstruction_loss(torch.zeros(2, 23, 9, 9), obs).item() == pytest.approx(math.log(11 * 8 * 4), rel=1e-5)


def test_codebook_starts_on_every_distinct_latent_first():
    vq = EMAVectorQuantiser(num_codes=4, code_dim=1, decay=0.9, beta=0.05)
    # Three kinds of latent, 0.0 seven times, 1.0 twice, 0.001 once: all three get a code.
    latents = torch.tensor([[0.0]] * 7 + [[1.0]] * 2 + [[0.001]])
    vq.initialise_from(latents, torch.Generator().manual_seed(0))
    assert {round(v, 4) for v in vq.codebook[:3, 0].tolist()} == {0.0, 1.0, 0.001}
    assert vq.nearest(latents).unique().numel() == 3
