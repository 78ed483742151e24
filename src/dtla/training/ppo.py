"""Goal-conditioned PPO for the expert (Schulman et al. 2017), in the manner of CleanRL's ppo.py.

Clipped surrogate objective, generalised advantage estimation, vectorised environments
(gymnasium's ``SyncVectorEnv`` with same-step autoreset, stepped by the NumPy twin:
:class:`~dtla.envs.batched.TwinVectorEnv`), an entropy bonus, value-loss and
gradient-norm clipping, and a linearly annealed learning rate. Truncated episodes (the
30-step limit) bootstrap from the value of their final observation, since the policy's
input carries no clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from dtla.config import ExpertConfig
from dtla.envs import ENV_IDS
from dtla.envs.batched import TwinVectorEnv
from dtla.models.expert import ExpertActorCritic, ExpertNetConfig
from dtla.training.optimisers import adam, step as optimiser_step
from dtla.training.rollout import GoalConditionedPolicy


@dataclass
class PPOUpdateLog:
    """What one PPO update reports (CleanRL's grouped metric names)."""

    step: int
    values: dict[str, float]


def make_vector_env(env_name: str, num_envs: int, max_steps: int) -> SyncVectorEnv:
    """The reference of :class:`TwinVectorEnv`: minigrid's envs stepped one by one."""

    def make() -> gym.Env:
        return gym.make(ENV_IDS[env_name], max_steps=max_steps, disable_env_checker=True)

    return SyncVectorEnv([make for _ in range(num_envs)], autoreset_mode=AutoresetMode.SAME_STEP)


def train_ppo(
    config: ExpertConfig,
    max_steps: int,
    device: str = "cpu",
    log: Callable[[PPOUpdateLog], None] | None = None,
    inspect: Callable[[int, ExpertActorCritic], None] | None = None,
) -> ExpertActorCritic:
    """Train the expert on GoToDoorRandom from scratch; return the trained network.

    ``inspect(env_steps, agent)``, if given, sees the network after every update (a pilot's
    learning curve of greedy scores); it must leave the network and the global RNGs as it found them.
    """
    torch.manual_seed(config.seed)
    np.random.seed(config.seed)
    envs = TwinVectorEnv("random", config.num_envs, max_steps)  # make_vector_env's episodes, faster
    agent = ExpertActorCritic(ExpertNetConfig(hidden_sizes=tuple(config.hidden_sizes))).to(device)
    optimiser = adam(agent.parameters(), config.learning_rate, eps=1e-5)

    n_envs, horizon = config.num_envs, config.rollout_steps
    batch_size = n_envs * horizon
    minibatch_size = batch_size // config.minibatches
    n_updates = max(1, config.total_env_steps // batch_size)

    observations = torch.zeros((horizon, n_envs, 9, 9, 3), dtype=torch.uint8, device=device)
    targets = torch.zeros((horizon, n_envs), dtype=torch.long, device=device)
    actions = torch.zeros((horizon, n_envs), dtype=torch.long, device=device)
    log_probs = torch.zeros((horizon, n_envs), device=device)
    rewards = torch.zeros((horizon, n_envs), device=device)
    dones = torch.zeros((horizon, n_envs), device=device)
    values = torch.zeros((horizon, n_envs), device=device)

    obs_np, info = envs.reset(seed=config.seed)
    next_obs = torch.as_tensor(obs_np, device=device)
    next_target = torch.as_tensor(info["target_door"], device=device)
    episode_returns: list[float] = []
    running_return = np.zeros(n_envs)

    for update in range(1, n_updates + 1):
        if config.anneal_learning_rate:
            optimiser.param_groups[0]["lr"] = config.learning_rate * (1.0 - (update - 1) / n_updates)

        for t in range(horizon):
            observations[t], targets[t] = next_obs, next_target
            with torch.no_grad():
                dist, value = agent(next_obs, next_target)
                action = dist.sample()
            actions[t], log_probs[t], values[t] = action, dist.log_prob(action), value

            obs_np, reward, terminated, truncated, info = envs.step(action.cpu().numpy())
            reward = reward.astype(np.float32)
            if truncated.any():
                # Bootstrap time-limit truncations from the value of the observation they ended in.
                final_obs = np.stack([info["final_obs"][i] for i in np.flatnonzero(truncated)])
                final_target = info["final_info"]["target_door"][truncated]
                with torch.no_grad():
                    _, final_value = agent(torch.as_tensor(final_obs, device=device),
                                           torch.as_tensor(final_target, device=device))
                reward[truncated] += config.gamma * final_value.cpu().numpy()
            running_return += reward * ~truncated
            finished = terminated | truncated
            episode_returns.extend(running_return[finished].tolist())
            running_return[finished] = 0.0
            rewards[t] = torch.as_tensor(reward, device=device)
            dones[t] = torch.as_tensor(finished, dtype=torch.float32, device=device)
            next_obs = torch.as_tensor(obs_np, device=device)
            next_target = torch.as_tensor(info["target_door"], device=device)

        advantages = _gae(rewards, values, dones, agent, next_obs, next_target, config)
        returns = advantages + values
        losses = _update(agent, optimiser, config, minibatch_size, batch_size,
                         observations.reshape(batch_size, 9, 9, 3), targets.reshape(-1),
                         actions.reshape(-1), log_probs.reshape(-1), advantages.reshape(-1),
                         returns.reshape(-1))
        if log is not None:
            recent = episode_returns[-200:]
            losses["charts/episode_return"] = float(np.mean(recent)) if recent else 0.0
            losses["charts/learning_rate"] = optimiser.param_groups[0]["lr"]
            log(PPOUpdateLog(step=update * batch_size, values=losses))
        if inspect is not None:
            inspect(update * batch_size, agent)
    envs.close()
    return agent


def _gae(rewards, values, dones, agent, next_obs, next_target, config: ExpertConfig) -> torch.Tensor:
    """Generalised advantage estimates, shape (horizon, n_envs)."""
    with torch.no_grad():
        _, next_value = agent(next_obs, next_target)
    horizon = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(horizon)):
        not_done = 1.0 - dones[t]
        following = next_value if t == horizon - 1 else values[t + 1]
        delta = rewards[t] + config.gamma * following * not_done - values[t]
        last = delta + config.gamma * config.gae_lambda * not_done * last
        advantages[t] = last
    return advantages


def _update(agent, optimiser, config: ExpertConfig, minibatch_size, batch_size,
            observations, targets, actions, old_log_probs, advantages, returns) -> dict[str, float]:
    """``update_epochs`` passes of clipped-PPO minibatch updates; returns the last losses."""
    stats: dict[str, float] = {}
    for _ in range(config.update_epochs):
        order = torch.randperm(batch_size)
        for start in range(0, batch_size, minibatch_size):
            idx = order[start : start + minibatch_size]
            dist, value = agent(observations[idx], targets[idx])
            log_ratio = dist.log_prob(actions[idx]) - old_log_probs[idx]
            ratio = log_ratio.exp()
            adv = advantages[idx]
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
            policy_loss = torch.max(
                -adv * ratio, -adv * torch.clamp(ratio, 1 - config.clip_coef, 1 + config.clip_coef)
            ).mean()
            value_loss = 0.5 * ((value - returns[idx]) ** 2).mean()
            entropy = dist.entropy().mean()
            loss = policy_loss - config.entropy_coef * entropy + config.value_coef * value_loss
            optimiser.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(agent.parameters(), config.max_grad_norm)
            optimiser_step(optimiser)
            with torch.no_grad():
                approx_kl = ((ratio - 1) - log_ratio).mean()
            stats = {
                "losses/policy_loss": policy_loss.item(),
                "losses/value_loss": value_loss.item(),
                "losses/entropy": entropy.item(),
                "losses/approx_kl": approx_kl.item(),
            }
    return stats


class ExpertPolicy(GoalConditionedPolicy):
    """The trained expert as a greedy, goal-conditioned batch policy."""

    def __init__(self, agent: ExpertActorCritic, device: str = "cpu") -> None:
        self.agent = agent.eval()
        self.device = device

    def act(self, observations: np.ndarray, target_doors: np.ndarray) -> np.ndarray:
        obs = torch.as_tensor(observations, device=self.device)
        targets = torch.as_tensor(target_doors, device=self.device)
        return self.agent.greedy_actions(obs, targets).cpu().numpy()


def load_expert_policy(path, device: str = "cpu") -> ExpertPolicy:
    """The trained expert saved by stage ``expert``, as a greedy batch policy."""
    from dtla.training.checkpoints import load_checkpoint

    payload = load_checkpoint(path, kind="expert")
    agent = ExpertActorCritic(ExpertNetConfig(hidden_sizes=tuple(payload["config"]["hidden_sizes"])))
    agent.load_state_dict(payload["state_dict"])
    return ExpertPolicy(agent.to(device), device)
