"""Stage ``expert``: train one goal-conditioned PPO oracle per seed and check each against the BFS optimum.

Every seed of ``seeds`` is a replicate of the whole pipeline, from its own expert on: seed s's
PPO trains with :func:`dtla.config.replicate_seed` (``expert.seed``, s), so a rerun's
seed-to-seed spread covers the draw of the expert and its data too. The experts train side by
side (``expert.num_workers`` processes, one thread each, as the LAMs do).

Each expert plays ``expert.eval_episodes`` greedy episodes on the held-out tasks of both
environments (the same episodes for every seed): success rate, mean return, the oracle's optimal
mean return from the same start states, and their ratio. An expert below
``expert.min_success_rate`` or ``expert.min_fraction_of_optimal`` on either env trains again from a
PPO seed of its own (:func:`attempt_seed`), up to ``expert.max_attempts`` runs in all: the expert is
the data's source, not a method under test, and a PPO run at this budget sometimes stops short of
the bar or collapses. A seed whose every attempt misses stops the stage, naming the seed, the env and
the numbers, before any model or metrics file is written: its dataset, prompts and every policy of
its seed would inherit its mistakes (the last attempt's training curves, logged with DVCLive to
``reports/expert/seed_<s>/`` as PPO runs, stay to show why). Otherwise it writes
``data/expert/seed_<s>/model.pt`` and ``reports/metrics/expert.json`` (one entry per seed,
:func:`record`: the PPO runs it took, ``attempts``, and the scores of those that missed,
``missed_attempts``).
``--replicates all`` (the DAG's ``expert``): the seeds of ``claims.seeds`` too, side by side with
those of ``seeds``, into ``data/claims/expert``, ``reports/metrics/claims/expert.json`` and
``reports/claims/expert``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch
from dvclive import Live

from dtla.atomic import atomic_dir, write_json
from dtla.config import ExpertConfig, Params, load_params, replicate_seed, resolve_device
from dtla.data.trajectories import DataError
from dtla.envs import new_eval_tasks, split_tasks
from dtla.stages import run_stage
from dtla.training import outputs as out
from dtla.training.checkpoints import save_checkpoint
from dtla.training.parallel import map_jobs
from dtla.training.ppo import ExpertPolicy, PPOUpdateLog, train_ppo
from dtla.training.rollout import cycled_specs, run_episodes, score_episodes

EVAL_SEED_OFFSET = 10_000  # evaluation resets never coincide with training resets


class ExpertBelowBar(DataError):
    """A trained expert misses ``expert.min_success_rate`` or ``expert.min_fraction_of_optimal``."""


@dataclass
class SeedExpert:
    seed: int
    ppo_seed: int
    state_dict: dict[str, torch.Tensor]
    metrics: dict[str, dict]
    seconds: float = 0.0  # every attempt of the seed (main's job)
    missed_attempts: list[dict] = field(default_factory=list)  # {"ppo_seed", env: scores} of each miss


def attempt_seed(base: int, seed: int, attempt: int) -> int:
    """The PPO seed of replicate ``seed``'s ``attempt``-th expert (0 first): the first is
    :func:`replicate_seed` (``base``, ``seed``), so a seed that clears the bar at once keeps the
    expert it always had; a retry draws ``numpy.random.SeedSequence([base, seed, attempt])``, a
    stream of its own."""
    if attempt == 0:
        return replicate_seed(base, seed)
    return int(np.random.SeedSequence([base, seed, attempt]).generate_state(1)[0] >> 1)


def first_at_bar(train: Callable[[int], SeedExpert], misses: Callable[[SeedExpert], list[str]],
                 max_attempts: int) -> SeedExpert:
    """``train(attempt)`` for attempt 0, 1, ... until ``misses`` of its expert is empty or
    ``max_attempts`` ran: the first expert at the bar (or the last one), carrying the scores of those
    before it."""
    missed: list[dict] = []
    for attempt in range(max_attempts - 1):
        result = train(attempt)
        if not misses(result):
            break
        missed.append({"ppo_seed": result.ppo_seed, **result.metrics})
    else:
        result = train(max_attempts - 1)
    result.missed_attempts = missed
    return result


def record(result: SeedExpert) -> dict:
    """A seed's entry in ``expert.json``: the kept expert's PPO seed and scores, how many PPO runs
    the seed took (``attempts``, 1 where the first cleared the bar) and the scores of those that missed."""
    return {"ppo_seed": result.ppo_seed, "attempts": len(result.missed_attempts) + 1, **result.metrics,
            "missed_attempts": result.missed_attempts}


def evaluate(policy: ExpertPolicy, params: Params) -> dict[str, dict]:
    """Greedy episodes on the evaluation tasks of both envs (the held-out GoToDoorRandom tasks,
    the ``dataset.new_tasks`` GoToDoorNew tasks the policies are scored on), the same episodes
    for every seed."""
    config, env = params.expert, params.env
    split = split_tasks(env.heldout_tasks, env.split_seed)
    new_tasks = new_eval_tasks(params.dataset.new_tasks, env.split_seed)
    metrics = {}
    for env_name, tasks in (("GoToDoorRandom", split.heldout), ("GoToDoorNew", new_tasks)):
        specs = cycled_specs(tasks, config.eval_episodes, config.seed + EVAL_SEED_OFFSET)
        metrics[env_name] = score_episodes(run_episodes(policy, specs, max_steps=env.max_steps)).as_dict()
    return metrics


def shortfalls(seed: int, metrics: dict[str, dict], config: ExpertConfig) -> list[str]:
    """Each env on which seed's expert misses a bar, in words with the numbers."""
    misses = []
    for env_name, scores in metrics.items():
        for key, bar in (("success_rate", config.min_success_rate),
                         ("fraction_of_optimal", config.min_fraction_of_optimal)):
            if scores[key] < bar:
                misses.append(f"seed {seed}'s expert on {env_name}: {key} {scores[key]:.3f} < "
                              f"expert.min_{key} {bar}")
    return misses


@run_stage
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    out.add_replicates_argument(parser)
    lists = out.replicates_from(parser.parse_args())
    params = out.replicate_params(load_params(), lists)
    layouts = lists.layouts(params)
    config = params.expert
    device = resolve_device(params.device)

    def attempt(seed: int, number: int) -> SeedExpert:
        ppo_seed = attempt_seed(config.seed, seed, number)
        # DVCLive writes the curves as PPO runs; the folder is the stage's (DVC cleared it), and
        # a retry's Live starts it afresh, so it holds the kept attempt's curves.
        with Live(dir=str(out.expert_live_dir(seed, layouts[seed])), dvcyaml=None, save_dvc_exp=False, report=None) as live:
            def log(update: PPOUpdateLog) -> None:
                live.step = update.step
                for name, value in update.values.items():
                    live.log_metric(name, value, timestamp=False)
                live.next_step()

            agent = train_ppo(config.model_copy(update={"seed": ppo_seed}), params.env.max_steps, device, log=log)
        metrics = evaluate(ExpertPolicy(agent, device), params)
        return SeedExpert(seed, ppo_seed, {k: v.detach().cpu() for k, v in agent.state_dict().items()}, metrics)

    def job(seed: int) -> SeedExpert:
        torch.set_num_threads(1)  # a 64-unit MLP: one thread is fastest, and the same on any machine
        started = time.perf_counter()
        result = first_at_bar(lambda number: attempt(seed, number),
                              lambda expert: shortfalls(expert.seed, expert.metrics, config), config.max_attempts)
        result.seconds = time.perf_counter() - started
        return result

    results: list[SeedExpert] = map_jobs(job, params.seeds, config.num_workers, device)
    misses = [miss for result in results for miss in shortfalls(result.seed, result.metrics, config)]
    if misses:
        raise ExpertBelowBar(f"expert below the bar on {config.eval_episodes} held-out episodes per env after "
                             f"expert.max_attempts = {config.max_attempts} PPO runs per seed: " + "; ".join(misses)
                             + ". No expert is written; allowed: an expert at or above both bars (train longer "
                             "with expert.total_env_steps, allow more attempts, or lower the bar)")

    for replicates, kept in out.by_list(lists, layouts, results, lambda result: result.seed):
        with atomic_dir(out.expert_models_dir(replicates)) as folder:
            for result in kept:
                path = folder / out.expert_model(result.seed, replicates).relative_to(out.expert_models_dir(replicates))
                path.parent.mkdir(parents=True)
                save_checkpoint(path, kind="expert", config={"hidden_sizes": list(config.hidden_sizes)},
                                state_dict=result.state_dict)
        write_json(out.expert_metrics(replicates), {f"seed_{r.seed}": record(r) for r in kept})
        out.expert_live_dir(0, replicates).parent.mkdir(parents=True, exist_ok=True)  # an out, even of no seed
    for result in results:
        summary = ", ".join(f"{name}: success {m['success_rate']:.3f}, {m['fraction_of_optimal']:.3f} of optimal"
                            for name, m in result.metrics.items())
        attempts = len(result.missed_attempts) + 1
        print(f"expert seed {result.seed} (PPO seed {result.ppo_seed}, attempt {attempts}): {config.total_env_steps} "
              f"env steps per attempt, {attempts} attempt{'s' * (attempts > 1)} in {result.seconds:.0f} s; {summary}")


if __name__ == "__main__":
    main()
