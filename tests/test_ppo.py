"""PPO: a tiny run completes, logs, and its greedy return improves over the untrained network."""

from __future__ import annotations

import pytest
import torch

from dtla.config import ExpertConfig
from dtla.envs import split_tasks
from dtla.models.expert import EXPERT_FEATURES, ExpertActorCritic, ExpertNetConfig, expert_features
from dtla.training.ppo import ExpertPolicy, train_ppo
from dtla.training.rollout import cycled_specs, run_episodes, score_episodes


def greedy_return(agent) -> float:
    specs = cycled_specs(split_tasks(190, 0).heldout, 96, seed=5)
    return score_episodes(run_episodes(ExpertPolicy(agent), specs, batch_size=96)).return_mean


def test_expert_features_by_hand():
    obs = torch.ones((1, 9, 9, 3), dtype=torch.uint8)
    obs[0, :, :, 0] = 1  # empty floor
    obs[0, 4, 4, 0] = 6  # the ball, ahead of the agent
    obs[0, 4, 5] = torch.tensor([10, 0, 3])  # agent at (4, 5) facing north
    features = expert_features(obs, torch.tensor([0]))  # target: the top door, approach (4, 1)
    assert features.shape == (1, EXPERT_FEATURES) == (1, 92)
    assert features[0, :2].tolist() == pytest.approx([0.0, 4 / 6])  # (dx, dy) = (4 - 4, 5 - 1) / 6
    assert features[0, 2] == 1.0  # the ball blocks the cell ahead
    assert features[0, 3 + 4 * 9 + 5] == 1.0  # one-hot cell x * 9 + y
    assert features[0, 3 + 81 + 3] == 1.0 and features[0, 3 + 81 + 4] == 1.0  # north, top door


def test_tiny_ppo_run_improves_return():
    torch.manual_seed(0)
    untrained = ExpertActorCritic(ExpertNetConfig(hidden_sizes=(64, 64)))
    before = greedy_return(untrained)
    logs = []
    config = ExpertConfig(total_env_steps=40_960, num_envs=16, rollout_steps=64, learning_rate=2.5e-3)
    seen = []
    agent = train_ppo(config, max_steps=30, log=logs.append, inspect=lambda steps, net: seen.append((steps, net)))
    assert len(logs) == 40 and logs[-1].step == 40_960
    assert [steps for steps, _ in seen] == [1024 * k for k in range(1, 41)] and seen[-1][1] is agent
    assert {"losses/policy_loss", "losses/value_loss", "losses/entropy", "charts/episode_return"} <= set(logs[-1].values)
    after = greedy_return(agent)
    assert after > before + 0.2, (before, after)
