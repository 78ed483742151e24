"""The pilot behind Prompt-DTLA's learning rate and update budget, read on validation tasks only.

Our recipe (``prompt_dtla`` in params.yaml) at one N and one seed, once per learning rate: every
checkpoint scored on the checkpoint episodes (the validation tasks of
:func:`dtla.training.evaluation.validation_tasks`, as the stage's checkpoint choice), then the
best and the final checkpoint each on ``--episodes`` fresh episodes per env of the validation
tasks. No test task is played, so the choice it informs leaves the test tasks unseen. Reads a
workspace whose ``dvc repro`` has built the seed's dataset, LAM and decoder (``--workspace``);
writes one JSON of every learning rate's curve and scores::

    nice -n 10 python scripts/pilot_prompt_dtla_lr.py --workspace /path/to/built/repo \\
        --learning-rates 3e-4 1e-3 2e-3 4e-3 --out pilot_lr.json
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import torch

from dtla.atomic import write_json
from dtla.config import load_params
from dtla.envs import ENV_NAMES
from dtla.models.transformer import PromptTransformer, TransformerConfig
from dtla.stages.policy_stage import load_subset
from dtla.stages.prompt_dtla import label_store, segments
from dtla.training import outputs as out
from dtla.training.augmentation import HeldoutRooms
from dtla.training.evaluation import (
    EvaluationPlan, Evaluator, assign_prompts, episode_seed, evaluation_plan, prompt_seed, unused_seeds,
    validation_tasks,
)
from dtla.training.loading import load_decoder, load_lam
from dtla.training.prompt_dtla import LabelledTrajectories, PromptDTLAPolicy, train_prompt_dtla
from dtla.training.rollout import cycled_specs

ROOT = Path(__file__).resolve().parents[1]
# Seed streams of the pilot's two sets of fresh validation episodes (the evaluation's are 0-3).
FINAL_STREAM, BEST_STREAM = 10, 11


def validation_plan(params, steps: int, seed: int, episodes: int) -> EvaluationPlan:
    """The stage's checkpoint episodes; the final and best checkpoints on fresh validation episodes
    of their own (no reset seed of the checkpoint episodes or of each other)."""
    plan = evaluation_plan(params, steps, seed)
    final, best = {}, {}
    for env in ENV_NAMES:
        tasks = validation_tasks(params, env)
        used = {s.reset_seed for s in plan.checkpoint_specs[env]}
        final[env] = unused_seeds(cycled_specs(tasks, episodes, episode_seed(params, seed, FINAL_STREAM)), used)
        used |= {s.reset_seed for s in final[env]}
        best[env] = unused_seeds(cycled_specs(tasks, episodes, episode_seed(params, seed, BEST_STREAM)), used)
    return EvaluationPlan(checkpoint_specs=plan.checkpoint_specs, final_specs=final, max_steps=plan.max_steps,
                          checkpoint_steps=plan.checkpoint_steps, best_test_specs=best)


def run(params, seed: int, n_unlabelled: int, learning_rate: float, steps: int, episodes: int) -> dict:
    config = params.prompt_dtla.model_copy(update={"learning_rate": learning_rate})
    latent_kind = params.decoder.latent
    data = load_subset(out.train_store(seed), params, seed, n_unlabelled)
    lam = load_lam(seed)
    _, inverse = np.unique(data.store.task_index, return_inverse=True)
    labelled = LabelledTrajectories(segments(data.store, label_store(lam, data.store, latent_kind)),
                                    [np.flatnonzero(inverse == k) for k in range(inverse.max() + 1)])
    stores = {env: out.prompt_store(env, seed) for env in ENV_NAMES}
    pools = {env: (segments(s, label_store(lam, s, latent_kind)), s) for env, s in stores.items()}
    decoder = load_decoder(seed, params.policies.table5_n_labelled)
    plan = validation_plan(params, steps, seed, episodes)
    seed_of_prompts = prompt_seed(params, seed)

    def make_policy(model, env, specs, kind):
        return PromptDTLAPolicy(model, decoder, assign_prompts(env, specs, *pools[env], seed_of_prompts))

    torch.manual_seed(seed)
    model = PromptTransformer(TransformerConfig(
        latent_dim=lam.config.code_dim, embedding_dim=config.embedding_dim, n_layers=config.n_layers,
        n_heads=config.n_heads, feedforward_dim=config.feedforward_dim, dropout=config.dropout,
        max_timestep=params.env.max_steps + 1, max_trajectories=config.stitched_trajectories))
    evaluator = Evaluator(plan, make_policy)
    started = time.perf_counter()
    train_prompt_dtla(model, labelled, config, seed, plan.checkpoint_steps, evaluator, HeldoutRooms.of(params.env),
                      "cpu")
    summary = evaluator.summary()
    envs = {env: {"best_step": s["best_step"], "best_checkpoint_return": s["best_return"],
                  "best_validation_return": s["best_test_return"], "best_validation_stderr": s["best_test_return_stderr"],
                  "final_validation_return": s["final_return"], "final_validation_stderr": s["final_return_stderr"]}
            for env, s in summary["envs"].items()}
    return {"learning_rate": learning_rate, "steps": steps, "seconds": time.perf_counter() - started,
            "curve": summary["curve"], "envs": envs}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workspace", type=Path, required=True, help="a repository whose data/ dvc repro built")
    parser.add_argument("--learning-rates", type=float, nargs="+", default=[3e-4, 1e-3, 2e-3, 4e-3])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-unlabelled", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=None, help="updates (default: the recipe's budget at N)")
    parser.add_argument("--episodes", type=int, default=500, help="fresh validation episodes per env, each checkpoint")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    params = load_params(ROOT / "params.yaml")
    steps = args.steps or params.prompt_dtla.steps_for(args.n_unlabelled)
    target = args.out.resolve()
    os.chdir(args.workspace)  # the workspace's data/, read only
    torch.set_num_threads(1)
    results = json.loads(target.read_text())["runs"] if target.exists() else []
    done = {r["learning_rate"] for r in results}
    for lr in args.learning_rates:
        if lr in done:
            continue
        results.append(run(params, args.seed, args.n_unlabelled, lr, steps, args.episodes))
        write_json(target, {"seed": args.seed, "n_unlabelled": args.n_unlabelled, "runs": results})
        envs = results[-1]["envs"]
        print(f"lr {lr:g}: {results[-1]['seconds']:.0f} s; " + "; ".join(
            f"{env} best (step {e['best_step']}) {e['best_checkpoint_return']:.3f} -> {e['best_validation_return']:.3f}, "
            f"final {e['final_validation_return']:.3f}" for env, e in envs.items()), flush=True)


if __name__ == "__main__":
    main()
