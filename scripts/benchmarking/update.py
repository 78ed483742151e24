"""Where one Prompt-DTLA update goes (batch assembly, forward by part, backward, optimiser), for
this code and a baseline's on the same data, and how long a trained model's evaluation takes."""

from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys
import time
from pathlib import Path

# The code before the Prompt-DTLA speed-up (docs/performance.md), timed beside the current one.
BASELINE_REF = "014fb1b807113e0458a1531f01094859392efca2"
BREAKDOWN_N, BREAKDOWN_SEED, BREAKDOWN_UPDATES = 1000, 0, 40
WARMUP_UPDATES = 30
BREAKDOWN_PHASES = ("batch assembly", "forward", "backward", "optimiser")
FORWARD_PARTS = ("sparse observations", "embedding", "attention", "feedforward", "head and loss")


def prompt_model(root: Path) -> Path:
    """Seed 0's Prompt-DTLA at N = 1,000 in the clone ``root`` (present after a full run)."""
    return root / "data/policies" / f"prompt_dtla_n{BREAKDOWN_N}" / f"seed_{BREAKDOWN_SEED}.pt"


def breakdown_in(script: Path, code: Path, inputs: Path, env: dict[str, str]) -> dict[str, float]:
    """:func:`update_breakdown` of the code in the clone ``code`` (its params.yaml), in a subprocess
    running ``script --breakdown``."""
    result = subprocess.run([sys.executable, str(script), "--breakdown", str(inputs)], cwd=code, text=True,
                            env={**env, "PYTHONPATH": str(code / "src")}, capture_output=True)
    if result.returncode != 0:
        raise SystemExit(f"update breakdown in {code} failed:\n{result.stderr}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def prompt_dtla_inputs(root: Path, path: Path) -> None:
    """Save Prompt-DTLA's training inputs at N = 1,000 (seed 0, labelled by its LAM) to ``path``,
    so that another version of the code can time its update on the same data."""
    import numpy as np

    os.chdir(root)
    from dtla.config import load_params
    from dtla.stages.policy_stage import load_subset
    from dtla.stages.prompt_dtla import label_store
    from dtla.training.loading import load_lam
    from dtla.training.outputs import train_store

    params = load_params()
    data = load_subset(train_store(BREAKDOWN_SEED), params, BREAKDOWN_SEED, BREAKDOWN_N)
    latents = label_store(load_lam(BREAKDOWN_SEED), data.store, params.decoder.latent)
    np.savez(path, observations=data.store.observations, lengths=data.store.lengths, latents=latents,
             task_index=data.store.task_index, latent_dim=latents.shape[1])


def update_breakdown(inputs: Path) -> dict[str, float]:
    """Milliseconds per phase of one Prompt-DTLA update (batch 128, one thread), timed over
    ``BREAKDOWN_UPDATES`` updates of the real training functions of the code on ``sys.path``
    (this clone's, or a baseline's: the old API is timed the old way); the forward's parts from
    the profiler's ``record_function`` labels, where the code has them."""
    import numpy as np
    import torch

    from dtla.config import load_params
    from dtla.models.transformer import PromptTransformer, TransformerConfig
    from dtla.training import prompt_dtla as pd
    try:
        from dtla.training.optimisers import adamw
    except ImportError:  # the code before dtla.training.optimisers
        from dtla.training.policies import adamw

    torch.set_num_threads(1)
    torch.manual_seed(0)
    params = load_params()
    config = params.prompt_dtla
    saved = np.load(inputs)
    ends = np.cumsum(saved["lengths"] + 1)
    observations = np.split(saved["observations"], ends[:-1])
    latent_ends = np.cumsum(saved["lengths"])
    latents = np.split(saved["latents"], latent_ends[:-1])
    segments = [pd.Segment(o, z) for o, z in zip(observations, latents)]
    _, inverse = np.unique(saved["task_index"], return_inverse=True)
    data = pd.LabelledTrajectories(segments, [np.flatnonzero(inverse == k) for k in range(inverse.max() + 1)])
    model = PromptTransformer(TransformerConfig(
        latent_dim=int(saved["latent_dim"]), embedding_dim=config.embedding_dim, n_layers=config.n_layers,
        n_heads=config.n_heads, feedforward_dim=config.feedforward_dim, dropout=config.dropout,
        max_timestep=params.env.max_steps + 1, max_trajectories=config.stitched_trajectories))
    model.latents.fit(torch.from_numpy(np.concatenate(latents)))
    optimiser = adamw(model, config.learning_rate, config.weight_decay)
    rng = np.random.default_rng(0)
    bf16 = getattr(config, "bf16_autocast", False)
    if bf16 == "auto":  # the code since bf16 became machine-dependent
        from dtla.config import resolve_bf16_autocast

        bf16 = resolve_bf16_autocast(bf16, "cpu")
    if hasattr(pd, "BatchAssembler"):
        from dtla.training import augmentation

        heldout = ((augmentation.HeldoutRooms.of(params.env),) if hasattr(augmentation, "HeldoutRooms")
                   else ())  # the held-out rule, where the code has it
        # As train_prompt_dtla builds it for the default recipe: without each sequence's final
        # token, in the code that can leave it out.
        options = {"final_token": False} if "final_token" in inspect.signature(pd.BatchAssembler).parameters else {}
        assembler = pd.BatchAssembler(data, config.stitched_trajectories, config.stitch_across_tasks, *heldout,
                                      **options)

        def assemble():
            return assembler.batch(config.batch_size, config.augmentation, rng), None
    else:  # the code before the batch assembler
        from dtla.training.augmentation import augment
        groups = data.target_door_groups() if config.stitch_across_tasks else data.task_groups

        def assemble():
            sequences = pd.stitched_batch(data.segments, groups, config.batch_size, config.stitched_trajectories,
                                          rng, config.stitch_across_tasks)
            tokens = pd.pack(sequences, model.config.latent_dim, pd.PACKED_ROW_LENGTH)
            b, t = tokens.is_start.shape
            obs = augment(tokens.observations.reshape(b * t, 9, 9, 3), np.repeat(np.arange(b), t), b,
                          config.augmentation, rng).reshape(tokens.observations.shape)
            return tokens, obs

    def update(times: dict[str, float] | None) -> None:
        clock = [time.perf_counter()]

        def tick(phase: str) -> None:
            now = time.perf_counter()
            if times is not None:
                times[phase] = times.get(phase, 0.0) + (now - clock[0]) * 1000
            clock[0] = now

        model.train()
        tokens, obs = assemble()
        tick("batch assembly")
        if hasattr(pd, "training_loss"):
            loss = pd.training_loss(model, tokens, bf16)
        else:  # the code before: its stage's loss, written out there
            predicted = model(*pd.model_inputs(tokens, "cpu", obs), tokens.sequence_ids)
            standardise = model.latents.standardise
            error = ((standardise(predicted) - standardise(tokens.targets)) ** 2).mean(dim=-1)
            loss = error[tokens.has_target].mean()
        tick("forward")
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        tick("backward")
        optimiser.step()
        tick("optimiser")

    for _ in range(WARMUP_UPDATES):
        update(None)
    times: dict[str, float] = {}
    for _ in range(BREAKDOWN_UPDATES):
        update(times)
    result = {phase: times[phase] / BREAKDOWN_UPDATES for phase in BREAKDOWN_PHASES}
    result["total"] = sum(result.values())
    with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as profile:
        for _ in range(10):
            update(None)
    labelled = {e.key: e.cpu_time_total for e in profile.key_averages() if e.key in FORWARD_PARTS}
    if len(labelled) == len(FORWARD_PARTS):  # the forward's share of each part, in milliseconds
        share = result["forward"] / sum(labelled.values())
        result.update({f"forward: {part}": labelled[part] * share for part in FORWARD_PARTS})
    return result


def evaluation_breakdown(root: Path, n_unlabelled: int = BREAKDOWN_N) -> dict[str, float]:
    """Seconds of one Prompt-DTLA checkpoint evaluation (2 x 50 episodes) and of the final one
    (2 envs x 500 episodes x 3 prompt kinds, and the best checkpoint's 500 test episodes per env
    where the code has them), with the final model of seed 0 at ``n_unlabelled``, prompted as the
    stage prompts it (``dtla.stages.prompt_dtla``)."""
    import torch

    os.chdir(root)
    from dtla.api import load_policy_model  # noqa: F401  (the trained model, as the API loads it)
    from dtla.config import load_params
    from dtla.envs import ENV_NAMES
    from dtla.stages.prompt_dtla import label_store, segments
    from dtla.training.evaluation import Evaluator, assign_prompts, evaluation_plan, prompt_seed
    from dtla.training.loading import load_decoder, load_lam
    from dtla.training.outputs import control_store, prompt_store
    from dtla.training.prompt_dtla import PromptDTLAPolicy

    torch.set_num_threads(1)
    params = load_params()
    lam, decoder = load_lam(BREAKDOWN_SEED), load_decoder(BREAKDOWN_SEED, params.policies.table5_n_labelled)
    model = load_policy_model("prompt_dtla", n_unlabelled, None, BREAKDOWN_SEED)
    pools = {kind: {env: (segments(s, label_store(lam, s, params.decoder.latent)), s)
                    for env, s in ((env, load(env, BREAKDOWN_SEED)) for env in ENV_NAMES)}
             for kind, load in (("right", prompt_store), ("wrong", control_store))}

    def make_policy(model, env, specs, kind):
        prompts = [None] * len(specs) if kind == "none" else assign_prompts(env, specs, *pools[kind][env],
                                                                            prompt_seed(params, BREAKDOWN_SEED))
        return PromptDTLAPolicy(model, decoder, prompts)

    evaluator = Evaluator(evaluation_plan(params, params.prompt_dtla.steps_for(n_unlabelled), BREAKDOWN_SEED), make_policy)
    started = time.perf_counter()
    evaluator(1, model)
    checkpoint = time.perf_counter() - started
    started = time.perf_counter()
    evaluator.summary(("right", "wrong", "none"))
    return {"checkpoint evaluation (s)": checkpoint, "final evaluation (s)": time.perf_counter() - started}
