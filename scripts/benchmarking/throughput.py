"""Small timed loops of the real training functions, run in the clone after the repro, on its data."""

from __future__ import annotations

import os
import time
from pathlib import Path


def env_steps_per_second(n_steps: int = 20_000) -> float:
    import gymnasium as gym

    import dtla  # noqa: F401  (registers the environments)
    from dtla.envs import ENV_IDS

    env = gym.make(ENV_IDS["GoToDoorRandom"])
    env.reset(seed=0)
    env.action_space.seed(0)
    started = time.perf_counter()
    for _ in range(n_steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return n_steps / (time.perf_counter() - started)


def vector_env_steps_per_second(num_envs: int = 32, n_steps: int = 1_000) -> float:
    import numpy as np

    from dtla.training.ppo import make_vector_env

    envs = make_vector_env("GoToDoorRandom", num_envs, max_steps=30)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    started = time.perf_counter()
    for _ in range(n_steps):
        envs.step(rng.integers(0, 6, size=num_envs))
    seconds = time.perf_counter() - started
    envs.close()
    return num_envs * n_steps / seconds


def oracle_rollouts_per_second(n_episodes: int = 2_000) -> float:
    from dtla.envs import split_tasks
    from dtla.training.rollout import OraclePolicy, cycled_specs, run_episodes

    specs = cycled_specs(split_tasks(190, 0).train, n_episodes, seed=0)
    started = time.perf_counter()
    run_episodes(OraclePolicy(), specs, batch_size=256)
    return n_episodes / (time.perf_counter() - started)


def lam_steps_per_second(params, store, device: str, steps: int = 60) -> float:
    """LAM updates/s at the params' batch size, from the training loop's own clock."""
    import torch

    from dtla.training.lam import train_lam

    torch.set_num_threads(1)  # one seed's process (lam.num_workers run side by side)
    config = params.lam.model_copy(update={"train_steps": steps, "log_every": 10})
    _, history = train_lam(store.observations_only(), config, seed=0, device=device)
    first, last = history.rows[0], history.rows[-1]  # the first row holds the codebook start
    return (last["step"] - first["step"]) / (last["seconds"] - first["seconds"])


def idm_steps_per_second(params, store, device: str, steps: int = 100) -> float:
    """VPT IDM updates/s (the decoder's step is a small MLP's), one validation pass included."""
    import torch

    from dtla.envs import N_ACTIONS
    from dtla.models.inverse_dynamics import TransitionEncoder
    from dtla.training.action_models import TransitionSet, fit_classifier

    torch.set_num_threads(1)  # one seed's process
    data = TransitionSet.from_store(store.select(list(range(min(len(store), 20)))))
    config, labelled = params.idm, params.labelled
    rule = labelled.model_copy(update={"max_steps": steps, "eval_every": steps})
    model = TransitionEncoder(config.encoder.channels, config.encoder.kernel_sizes, config.embedding_dim,
                              config.hidden_sizes, N_ACTIONS, config.idm_input, config.invariant_idm).to(device)
    inputs = [data.obs.to(device), data.next_obs.to(device)]
    started = time.perf_counter()
    fit_classifier(model, inputs, data.actions.to(device), inputs, data.actions.to(device), rule,
                   config.learning_rate, seed=0)
    return steps / (time.perf_counter() - started)


def policy_mlp_steps_per_second(params, store, steps: int = 200) -> float:
    """Policy MLP updates/s (BC, VPT-BC, LA policy), augmentation as params say."""
    import torch

    from dtla.training import augmentation
    from dtla.training.policies import train_policy_mlp

    torch.set_num_threads(1)
    observations = store.observations[: 5000]
    targets = torch.zeros(len(observations), dtype=torch.int64)
    # The held-out rule, where the code has it (a baseline before it trains without).
    heldout = ({"heldout": augmentation.HeldoutRooms.of(params.env)} if hasattr(augmentation, "HeldoutRooms")
               else {})
    started = time.perf_counter()
    train_policy_mlp(observations, targets, params.policy_mlp, seed=0, checkpoint_steps=[steps],
                     on_checkpoint=lambda step, model: None, **heldout)
    return steps / (time.perf_counter() - started)


def micro_benchmarks(root: Path) -> dict[str, float]:
    """Throughputs measured in the clone (its code, its params, its data)."""
    os.chdir(root)
    from dtla.config import load_params, resolve_device
    from dtla.data.trajectories import TrajectoryStore

    params = load_params()
    device = resolve_device(params.device)
    results = {
        "env_steps_per_s": env_steps_per_second(),
        "vector_env_steps_per_s_x32": vector_env_steps_per_second(),
        "oracle_episodes_per_s_batch256": oracle_rollouts_per_second(),
    }
    # Seed 0's replicate (data/dataset/seed_0); a clone of code from before the replicates has one dataset.
    train = next((path for path in (root / "data/dataset/seed_0/train.npz", root / "data/dataset/train.npz")
                  if path.is_file()), None)
    if train is not None:
        started = time.perf_counter()
        store = TrajectoryStore.load(train)
        results["dataset_load_s"] = time.perf_counter() - started
        loops = {"lam_updates_per_s": lambda: lam_steps_per_second(params, store, device),
                 "vpt_idm_updates_per_s": lambda: idm_steps_per_second(params, store, device),
                 "policy_mlp_updates_per_s": lambda: policy_mlp_steps_per_second(params, store)}
        for name, loop in loops.items():
            try:
                results[name] = loop()
            except (ImportError, AttributeError, TypeError) as error:  # a model the clone's code lacks
                print(f"benchmark: {name} skipped ({type(error).__name__}: {error})", flush=True)
    return results
