"""Pilot of the reading recipe, outside the DAG: one seed, one N, a few lever settings.

Trains Prompt-DTLA on seed ``--seed``'s first N trajectories (the stages' subset) with each
setting of ``--settings`` (``ours``: today's recipe; ``full``: the reading recipe of
params.yaml; ``<variant>``: the full recipe with one lever off, a name of
``config.READING_VARIANTS``), chooses its checkpoint on the selection episodes (with lever (v)
where the setting has it) and scores the final and the chosen model on validation tasks only: a
fixed quarter of each env's held-out tasks (``validation_tasks`` of dtla.training.evaluation
where it exists), never the others. Per env it measures the same-room return (a), the
destination shares under cue conflict (e), and with the ball removed from the evaluated room
and a prompt of another room whose target has this target's colour at another door (f), the
return and shares, beside the same episodes' return with no prompt. Writes one JSON per setting.

Run it from a folder whose ``data/`` holds the dataset, LAM and decoder of the seed
(``dvc repro decoder`` outputs), e.g.::

    nice -n 10 python scripts/reading_pilot.py --settings full ours --out pilot.json
    nice -n 10 python scripts/reading_pilot.py --settings full --set conflicting_ball_share=0.5 \
        hidden_ball_share=0.25 --out pilot_conflict.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
import yaml

from dtla.config import READING_VARIANTS, PromptDTLAReadingConfig, load_params
from dtla.envs import ENV_NAMES, split_tasks
from dtla.models.transformer import PromptTransformer, TransformerConfig
from dtla.stages.policy_stage import load_subset
from dtla.stages.prompt_dtla import label_store, segments
from dtla.training import evaluation
from dtla.training.augmentation import HeldoutRooms
from dtla.training.evaluation import Evaluator, EvaluationPlan, checkpoint_steps, demonstrations_of, start_poses
from dtla.training.loading import load_decoder, load_lam
from dtla.training.outputs import prompt_store, train_store
from dtla.training.prompt_dtla import LabelledTrajectories, PromptDTLAPolicy, ReadingLevers, train_prompt_dtla
from dtla.training.reading import conflict_bonus, conflict_episodes
from dtla.training.rollout import cycled_specs, run_episodes, score_episodes
from dtla.training.shift import PromptPool, WithoutBall, choose_prompts, destination, destination_shares


def validation_tasks(params, env: str):
    if hasattr(evaluation, "validation_tasks"):
        return evaluation.validation_tasks(params, env)
    tasks = evaluation.heldout_tasks(params, env)
    order = np.random.default_rng(12345).permutation(len(tasks))
    return tuple(tasks[i] for i in sorted(order[: len(tasks) // 4]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--settings", nargs="+", default=["full", "ours"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-unlabelled", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=None, help="updates (default: the recipe's for N)")
    parser.add_argument("--checkpoints", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=200, help="per env and condition")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="prompt_dtla_reading values for every setting (validated as params.yaml's)")
    args = parser.parse_args()
    params = load_params()
    if args.set:
        values = {k: yaml.safe_load(v) for k, v in (item.split("=", 1) for item in args.set)}
        reading = PromptDTLAReadingConfig.model_validate({**params.prompt_dtla_reading.model_dump(), **values})
        params = params.model_copy(update={"prompt_dtla_reading": reading})
    seed, n = args.seed, args.n_unlabelled
    torch.set_num_threads(1)
    steps = args.steps or params.prompt_dtla.steps_for(n)
    training = frozenset(split_tasks(params.env.heldout_tasks, params.env.split_seed).train)
    valid = {env: validation_tasks(params, env) for env in ENV_NAMES}
    # Selection episodes and scoring episodes: both on validation tasks, disjoint seeds.
    selection = {env: cycled_specs(valid[env], params.policies.eval_episodes, 9000 + i) for i, env in enumerate(ENV_NAMES)}
    scoring = {env: evaluation.unused_seeds(cycled_specs(valid[env], args.episodes, 9100 + i),
                                            {s.reset_seed for s in selection[env]})
               for i, env in enumerate(ENV_NAMES)}
    plan = EvaluationPlan(selection, selection, params.env.max_steps, checkpoint_steps(steps, args.checkpoints), selection)

    data = load_subset(train_store(seed), params, seed, n)
    lam = load_lam(seed)
    latent = params.decoder.latent
    train_segments = segments(data.store, label_store(lam, data.store, latent))
    _, inverse = np.unique(data.store.task_index, return_inverse=True)
    labelled = LabelledTrajectories(train_segments, [np.flatnonzero(inverse == k) for k in range(inverse.max() + 1)])
    decoder = load_decoder(seed, params.policies.table5_n_labelled)
    stores = {env: prompt_store(env, seed) for env in ENV_NAMES}
    pools = {env: segments(stores[env], label_store(lam, stores[env], latent)) for env in ENV_NAMES}
    # Prompts from validation tasks only (demonstrations of the quarter's rooms).
    allowed = {env: demonstrations_of(env, stores[env], valid[env]) for env in ("GoToDoorRandom", "GoToDoorNew")}

    def prompts_for(condition: str, env: str, specs):
        source = "GoToDoorRandom" if condition == "cue_conflict" else env
        pool = PromptPool.of(stores[source].select(allowed[source]))
        rng = np.random.default_rng([77, ENV_NAMES.index(env), len(condition)])
        if condition == "same_room":
            choice = choose_prompts("same_room", [s.task for s in specs], start_poses(specs), pool, rng, frozenset())
        else:
            choice = choose_prompts(condition, [s.task for s in specs], start_poses(specs), pool, rng, training)
        kept = np.flatnonzero(choice.index >= 0)
        return kept, [pools[source][allowed[source][i]] for i in choice.index[kept]], choice

    def score(model, env: str) -> dict:
        specs = scoring[env]
        result = {}
        for name, condition, blind in (("same_room", "same_room", False), ("cue_conflict", "cue_conflict", False),
                                       ("no_cue", "other_wall", True)):
            kept, prompts, choice = prompts_for(condition, env, specs)
            played = [specs[i] for i in kept]
            policy = PromptDTLAPolicy(model, decoder, prompts)
            episodes = run_episodes(WithoutBall(policy) if blind else policy, played, batch_size=len(played),
                                    max_steps=params.env.max_steps)
            shares = destination_shares(np.array([destination(e.observations) for e in episodes]),
                                        np.array([s.task.target_door for s in played]),
                                        choice.prompt_colour_door[kept], choice.prompt_target_door[kept])
            result[name] = {"episodes": len(played), "return": score_episodes(episodes).return_mean, **shares}
            if blind:  # the same episodes with no prompt, the ball removed too
                none = run_episodes(WithoutBall(PromptDTLAPolicy(model, decoder, [None] * len(played))), played,
                                    batch_size=len(played), max_steps=params.env.max_steps)
                result["no_cue_no_prompt"] = {"return": score_episodes(none).return_mean,
                                              "target": float(np.mean([destination(e.observations) == s.task.target_door
                                                                       for e, s in zip(none, played)]))}
        return result

    results = {}
    for setting in args.settings:
        started = time.perf_counter()
        config = params.prompt_dtla
        if setting == "ours":
            levers, weight = ReadingLevers(), 0.0
        else:
            reading = params.prompt_dtla_reading.levers(None if setting == "full" else setting)
            if setting not in ("full", *READING_VARIANTS):
                raise SystemExit(f"unknown setting {setting!r}; allowed: ours, full, {', '.join(READING_VARIANTS)}")
            levers = ReadingLevers(reading.hidden_ball_share, reading.colour_pairs, reading.prompted_loss,
                                   reading.colour_head_weight, reading.conflicting_ball_share)
            weight = reading.selection_conflict_weight
            config = config.model_copy(update={"weight_decay": reading.weight_decay})
        model_config = TransformerConfig(
            latent_dim=lam.config.code_dim, embedding_dim=config.embedding_dim, n_layers=config.n_layers,
            n_heads=config.n_heads, feedforward_dim=config.feedforward_dim, dropout=config.dropout,
            max_timestep=params.env.max_steps + 1, max_trajectories=config.stitched_trajectories,
            colour_head=levers.colour_head_weight > 0)
        torch.manual_seed(seed)
        model = PromptTransformer(model_config)
        right = {env: prompts_for("same_room", env, selection[env]) for env in ENV_NAMES}

        def make_policy(model, env, specs, kind):
            kept, prompts, _ = right[env]
            full = [None] * len(specs)
            for i, p in zip(kept, prompts):
                full[i] = p
            return PromptDTLAPolicy(model, decoder, full)

        bonus = None
        if weight > 0:
            tasks = [s.task for s in selection["GoToDoorRandom"]]
            episodes = {env: conflict_episodes(specs, stores["GoToDoorRandom"], tasks, training, 0)
                        for env, specs in selection.items()}
            bonus = conflict_bonus(episodes, lambda m, played: PromptDTLAPolicy(
                m, decoder, [pools["GoToDoorRandom"][i] for i in played.prompt_index]), weight, params.env.max_steps)
        evaluator = Evaluator(plan, make_policy, selection_bonus=bonus)
        train_prompt_dtla(model, labelled, config, seed, plan.checkpoint_steps, evaluator,
                          HeldoutRooms.of(params.env), "cpu", None, levers)
        trained = time.perf_counter() - started
        out = {"steps": steps, "train_seconds": trained, "curve": evaluator.curve, "selection": evaluator.selection,
               "final": {env: score(model, env) for env in ENV_NAMES},
               "best": {env: score(evaluator.best_models[env], env) for env in ENV_NAMES}}
        out["seconds"] = time.perf_counter() - started
        results[setting] = out
        print(setting, json.dumps({k: out[k] for k in ("train_seconds", "seconds")}),
              json.dumps({env: {c: {k: round(v, 3) for k, v in s.items()} for c, s in out["final"][env].items()}
                          for env in ENV_NAMES}), flush=True)
        args.out.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
