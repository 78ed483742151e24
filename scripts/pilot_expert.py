"""Pilot of the expert's PPO recipe: each seed's first attempt, scored against the stage's bar.

Trains PPO for the given replicate seeds exactly as stage ``expert`` trains their attempt 0
(PPO seed ``attempt_seed(expert.seed, s, 0)``, i.e. ``replicate_seed``), with the ``expert``
section of params.yaml changed by ``--set key=value`` (YAML values, validated as params.yaml is),
scores each expert with the stage's ``evaluate`` and ``shortfalls``, and prints one JSON line per
seed plus a summary: how many seeds cleared the bar on attempt 0, and how they missed (stopped
short with every episode a success, or collapsed). Nothing is written but the ``--out`` file.

    nice -n 10 python scripts/pilot_expert.py --seeds 0-9 --set entropy_coef=0.01 --out pilot.jsonl

``--curve-every K`` also scores the greedy expert every K updates, with the policy's entropy (a
learning curve; its evaluations count in the seed's seconds).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch
import yaml

from dtla.config import ExpertConfig, load_params, replicate_seed
from dtla.stages.expert import attempt_seed, evaluate, shortfalls
from dtla.training.parallel import map_jobs
from dtla.training.ppo import ExpertPolicy, train_ppo


def parse_seeds(text: str) -> list[int]:
    """``0-9`` or ``0,3,5`` (or a mix: ``0-2,7``)."""
    seeds: list[int] = []
    for part in text.split(","):
        low, _, high = part.partition("-")
        seeds.extend(range(int(low), int(high or low) + 1))
    return seeds


def recipe(base: ExpertConfig, settings: list[str]) -> ExpertConfig:
    """``base`` with each ``key=value`` applied, validated as params.yaml's section is."""
    changes = {}
    for setting in settings:
        key, _, value = setting.partition("=")
        changes[key] = yaml.safe_load(value)
    return ExpertConfig.model_validate({**base.model_dump(), **changes})


def summary(config: ExpertConfig, results: list[dict]) -> dict:
    """How many seeds cleared the bar on attempt 0, and each miss's kind."""
    passed = [r["seed"] for r in results if not r["misses"]]
    collapsed = [r["seed"] for r in results
                 if any(m["success_rate"] < config.min_success_rate for m in r["metrics"].values())]
    short = [r["seed"] for r in results if r["misses"] and r["seed"] not in collapsed]
    worst = [min(m["fraction_of_optimal"] for m in r["metrics"].values()) for r in results]
    return {"passed": f"{len(passed)}/{len(results)}", "passed_seeds": passed, "short_seeds": short,
            "collapsed_seeds": collapsed, "worst_env_fraction_mean": float(np.mean(worst)),
            "seconds_mean": float(np.mean([r["seconds"] for r in results])),
            "cpu_seconds_mean": float(np.mean([r["cpu_seconds"] for r in results]))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0-9", help="replicate seeds, e.g. 0-9 or 0,3,5")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="an expert.<KEY> of params.yaml changed (repeatable)")
    parser.add_argument("--workers", default="2", help="processes, or auto")
    parser.add_argument("--curve-every", type=int, default=0, help="score the greedy expert every K updates")
    parser.add_argument("--out", help="append the JSON lines here too")
    args = parser.parse_args()
    params = load_params()
    config = recipe(params.expert, args.set)
    params = params.model_copy(update={"expert": config})
    max_steps = params.env.max_steps

    def job(seed: int) -> dict:
        torch.set_num_threads(1)  # as the stage trains
        ppo_seed = attempt_seed(config.seed, seed, 0)
        assert ppo_seed == replicate_seed(config.seed, seed)
        curve: list[dict] = []
        entropy: list[float] = []

        def inspect(env_steps: int, agent) -> None:
            update = env_steps // (config.num_envs * config.rollout_steps)
            if args.curve_every and update % args.curve_every == 0:
                states = torch.get_rng_state(), np.random.get_state()
                scores = evaluate(ExpertPolicy(agent), params)
                agent.train()
                torch.set_rng_state(states[0])
                np.random.set_state(states[1])
                curve.append({"env_steps": env_steps, "entropy": round(entropy[-1], 3),
                              **{env: [round(m["success_rate"], 3), round(m["fraction_of_optimal"], 4)]
                                 for env, m in scores.items()}})

        started, cpu_started = time.perf_counter(), time.process_time()
        agent = train_ppo(config.model_copy(update={"seed": ppo_seed}), max_steps, "cpu", inspect=inspect,
                          log=lambda update: entropy.append(update.values["losses/entropy"]))
        seconds, cpu_seconds = time.perf_counter() - started, time.process_time() - cpu_started
        metrics = evaluate(ExpertPolicy(agent), params)
        result = {"seed": seed, "ppo_seed": ppo_seed, "seconds": round(seconds, 1),
                  "cpu_seconds": round(cpu_seconds, 1),
                  "misses": shortfalls(seed, metrics, config), "metrics": metrics}
        if curve:
            result["curve"] = curve
        line = {**result, "metrics": {env: {"success_rate": m["success_rate"],
                                            "fraction_of_optimal": round(m["fraction_of_optimal"], 4)}
                                      for env, m in metrics.items()}}
        print(json.dumps(line), flush=True)
        return result

    workers = args.workers if args.workers == "auto" else int(args.workers)
    results = map_jobs(job, parse_seeds(args.seeds), workers)
    report = {"recipe": args.set, **summary(config, results)}
    print(json.dumps(report), flush=True)
    if args.out:
        with open(args.out, "a") as handle:
            for result in results:
                handle.write(json.dumps({"recipe": args.set, **result}) + "\n")
            handle.write(json.dumps({"summary": report}) + "\n")


if __name__ == "__main__":
    main()
