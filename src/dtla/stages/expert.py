"""Stage ``expert``: train the goal-conditioned PPO oracle and check it against the BFS optimum.

Writes ``data/expert/model.pt`` and ``reports/metrics/expert.json`` (greedy episodes on the
held-out tasks of both environments: success rate, mean return, the oracle's optimal mean
return from the same start states, and their ratio), and logs the training curve with
DVCLive to ``reports/expert/``.
"""

from __future__ import annotations

import time

import torch
from dvclive import Live

from dtla.config import Paths, load_params, resolve_device
from dtla.envs import new_eval_tasks, split_tasks
from dtla.stages import run_stage
from dtla.training.checkpoints import save_checkpoint
from dtla.training.ppo import ExpertPolicy, PPOUpdateLog, train_ppo
from dtla.training.rollout import cycled_specs, run_episodes, score_episodes
from dtla.atomic import write_json

EVAL_SEED_OFFSET = 10_000  # evaluation resets never coincide with training resets


@run_stage
def main() -> None:
    params = load_params()
    config, env = params.expert, params.env
    device = resolve_device(params.device)
    torch.set_num_threads(1)  # a 64-unit MLP: one thread is fastest and deterministic
    started = time.perf_counter()

    with Live(dir="reports/expert", dvcyaml=None, save_dvc_exp=False, report=None) as live:
        def log(update: PPOUpdateLog) -> None:
            live.step = update.step
            for name, value in update.values.items():
                live.log_metric(name, value, timestamp=False)
            live.next_step()

        agent = train_ppo(config, env.max_steps, device, log=log)
    train_seconds = time.perf_counter() - started

    split = split_tasks(env.heldout_tasks, env.split_seed)
    policy = ExpertPolicy(agent, device)
    metrics: dict[str, object] = {}
    for env_name, tasks in (("GoToDoorRandom", split.heldout), ("GoToDoorNew", new_eval_tasks(480, env.split_seed))):
        specs = cycled_specs(tasks, config.eval_episodes, config.seed + EVAL_SEED_OFFSET)
        metrics[env_name] = score_episodes(run_episodes(policy, specs, max_steps=env.max_steps)).as_dict()

    save_checkpoint(
        Paths.expert_model,
        kind="expert",
        config={"hidden_sizes": list(config.hidden_sizes)},
        state_dict=agent.state_dict(),
    )
    write_json(Paths.metrics / "expert.json", metrics)
    summary = ", ".join(
        f"{name}: success {m['success_rate']:.3f}, {m['fraction_of_optimal']:.3f} of optimal"
        for name, m in metrics.items() if isinstance(m, dict)
    )
    print(f"expert: trained {config.total_env_steps} env steps in {train_seconds:.0f} s; {summary}")


if __name__ == "__main__":
    main()
