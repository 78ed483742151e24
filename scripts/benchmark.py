"""Benchmark: one whole ``dvc repro`` from scratch, each stage's wall-clock, CPU and peak memory,
and the throughput of the environment and of each model's training step.

Run from anywhere; it measures the committed state of a repository (default: this one)::

    python scripts/benchmark.py                          # the whole DAG on the committed params.yaml
    python scripts/benchmark.py --params params-paper.yaml
    python scripts/benchmark.py --stages lam@0           # dvc repro of these targets (and their upstream)
    python scripts/benchmark.py --resume /tmp/dtla-bench-x  # the rest, after a run whose repro finished

The repository is ``git clone``d into a scratch folder, whose DVC cache and run-cache are
empty, and ``dvc repro --force`` runs every stage (``--force`` for the ``cache: false`` outputs
committed to git, which a fresh clone already holds); the clone imports its own ``src/``
(``PYTHONPATH``).
While it runs, the process tree under ``dvc`` is sampled every 0.2 s (peak resident memory per
stage), and DVC's progress lines ("Running stage 'x':" to "Updating lock file" or the next stage) time
each stage.
A stage's CPU time is the growth of ``dvc``'s reaped-children CPU over the stage (exact: DVC
waits for each stage's processes); ``mean_busy_cores`` is the whole tree's CPU time over the
wall-clock. Then small timed loops of the real training functions run on the clone's data.

Writes ``reports/benchmarks.md`` and ``reports/metrics/benchmark.json`` of the measured
repository (or ``--output-dir``). This is a measurement, not a test: numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import psutil
import yaml

REPO = Path(__file__).resolve().parents[1]
SAMPLE_EVERY_S = 0.2
STAGE_START = re.compile(r"^Running stage '([^']+)':")
STAGE_END = re.compile(r"^Updating lock file")


@dataclass
class StageRecord:
    """One stage of the measured ``dvc repro``."""

    name: str
    cmd: str = ""
    started: float = 0.0  # seconds since dvc repro started
    wall_s: float = 0.0
    cpu_s: float = 0.0
    peak_rss_mib: float = 0.0
    training_steps: int | None = None  # gradient updates (env steps for the expert), if known
    steps_per_s: float | None = None  # training_steps / wall_s: start-up and evaluation included


@dataclass
class ReproRecord:
    targets: list[str] = field(default_factory=list)  # dvc repro's targets (none: the whole DAG)
    wall_s: float = 0.0
    cpu_s: float = 0.0
    peak_rss_mib: float = 0.0  # the whole tree, dvc included
    stages: list[StageRecord] = field(default_factory=list)


def _children_cpu(process: psutil.Process) -> float:
    times = process.cpu_times()
    return times.children_user + times.children_system


def measure_repro(cwd: Path, targets: list[str], env: dict[str, str], log_path: Path) -> ReproRecord:
    """Run ``dvc repro [targets]`` in ``cwd``; time, sample and attribute resources to stages."""
    record = ReproRecord(targets=list(targets))
    started = time.perf_counter()
    process = subprocess.Popen(["dvc", "repro", "--force", *targets], cwd=cwd, env=env, text=True,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    dvc = psutil.Process(process.pid)
    current: list[StageRecord] = []  # the running stage, if any (shared with the sampler)
    cpu_at_start = [0.0]
    done = threading.Event()

    def sample() -> None:
        while not done.wait(SAMPLE_EVERY_S):
            try:
                tree = dvc.children(recursive=True)
                rss = sum(_rss(p) for p in tree)
                whole = rss + dvc.memory_info().rss
            except psutil.Error:
                continue
            record.peak_rss_mib = max(record.peak_rss_mib, whole / 2**20)
            if current:
                current[0].peak_rss_mib = max(current[0].peak_rss_mib, rss / 2**20)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    def finish(now: float) -> None:
        stage = current.pop()
        stage.wall_s = now - stage.started
        stage.cpu_s = _children_cpu(dvc) - cpu_at_start[0]

    with open(log_path, "w") as log:
        for line in process.stdout:
            log.write(line)
            now = time.perf_counter() - started
            if match := STAGE_START.match(line):
                # DVC writes the lock of a run of matrix stages (lam@0, lam@1, ...) once, after
                # the last: a stage also ends where the next one starts.
                if current:
                    finish(now)
                stage = StageRecord(name=match.group(1), started=now)
                record.stages.append(stage)
                current[:] = [stage]
                cpu_at_start[0] = _children_cpu(dvc)
            elif line.startswith("> ") and current and not current[0].cmd:
                current[0].cmd = line[2:].strip()
            elif STAGE_END.match(line) and current:
                finish(now)
        if current:
            finish(time.perf_counter() - started)
    # Reaping dvc here gives the CPU time of the whole tree (every process was waited for).
    _, status, usage = os.wait4(process.pid, 0)
    record.wall_s = time.perf_counter() - started
    done.set()
    sampler.join()
    record.cpu_s = usage.ru_utime + usage.ru_stime
    code = os.waitstatus_to_exitcode(status)
    if code != 0:
        raise SystemExit(f"dvc repro failed with exit code {code}; its output is in {log_path}")
    return record


SWEEP_PARAM = "lam.num_codes=30"  # the README's sweep point
# The code before the Prompt-DTLA speed-up (docs/performance.md), timed beside the current one.
BASELINE_REF = "014fb1b807113e0458a1531f01094859392efca2"


REPRO_RECORD = "repro.json"  # the scratch folder's record of its dvc repro


def load_repro(path: Path) -> ReproRecord:
    """The :class:`ReproRecord` that a run wrote to ``path`` when its ``dvc repro`` finished."""
    if not path.is_file():
        raise SystemExit(f"--resume: {path} does not exist (the run's dvc repro did not finish)")
    record = json.loads(path.read_text())
    return ReproRecord(**{**record, "stages": [StageRecord(**stage) for stage in record["stages"]]})


def prompt_model(root: Path) -> Path:
    """Seed 0's Prompt-DTLA at N = 1,000 in the clone ``root`` (present after a full run)."""
    return root / "data/policies" / f"prompt_dtla_n{BREAKDOWN_N}" / f"seed_{BREAKDOWN_SEED}.pt"


def breakdown_in(code: Path, inputs: Path, env: dict[str, str]) -> dict[str, float]:
    """:func:`update_breakdown` of the code in the clone ``code`` (its params.yaml), in a subprocess."""
    result = subprocess.run([sys.executable, __file__, "--breakdown", str(inputs)], cwd=code, text=True,
                            env={**env, "PYTHONPATH": str(code / "src")}, capture_output=True)
    if result.returncode != 0:
        raise SystemExit(f"update breakdown in {code} failed:\n{result.stderr}")
    return json.loads(result.stdout.strip().splitlines()[-1])


def measure_sweep(cwd: Path, env: dict[str, str], log_path: Path, where: str = "its clone after dvc repro") -> dict:
    """``dvc exp run -S lam.num_codes=30`` after the full run, in the same clone and cache: its
    wall-clock and the stages it ran (the run is committed first: ``dvc exp run`` needs a commit),
    then the README's comparison commands on it (``"example"``, for ``reports/sweep_example.md``)."""
    subprocess.run(["git", "add", "-A"], cwd=cwd, check=True, capture_output=True)
    staged = subprocess.run(["git", "diff", "--cached", "--quiet"], cwd=cwd).returncode != 0
    if staged:  # a kept clone timed before (--sweep-in) holds this commit already
        subprocess.run(["git", "-c", "user.name=benchmark", "-c", "user.email=benchmark@localhost", "commit", "-qm",
                        "benchmark: the full run"], cwd=cwd, check=True, capture_output=True)
    started = time.perf_counter()
    result = subprocess.run(["dvc", "exp", "run", "-S", SWEEP_PARAM], cwd=cwd, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - started
    log_path.write_text(result.stdout)
    if result.returncode != 0:
        raise SystemExit(f"dvc exp run failed with exit code {result.returncode}; its output is in {log_path}")
    ran = [line.split("'")[1] for line in result.stdout.splitlines() if STAGE_START.match(line)]
    return {"params": SWEEP_PARAM, "wall_s": wall, "stages_run": ran, "example": sweep_example(cwd, env, where, result.stdout)}


# What README "Change a parameter and compare" shows after the sweep point, as a person types it; captured
# in a 200-column terminal into reports/sweep_example.md, which the README quotes
# (tests/test_readme.py checks the quote, and that every line fits 200 columns).
SWEEP_EXAMPLE = "sweep_example.md"
SWEEP_EXAMPLE_COLUMNS = 200
SWEEP_EXAMPLE_COMMANDS = (
    ["dvc", "exp", "show", "--only-changed", "--drop", "^(data|reports)/"],
    ["dvc", "metrics", "diff"],
    ["dvc", "params", "diff"],
)


def sweep_example(cwd: Path, env: dict[str, str], where: str, run_output: str) -> str:
    """The README's comparison commands run in ``cwd`` right after ``dvc exp run -S SWEEP_PARAM``
    (its results applied to the workspace; ``run_output`` is what that printed, of which the last two
    lines are shown), as a Markdown console block under a provenance line."""
    env = {**env, "COLUMNS": str(SWEEP_EXAMPLE_COLUMNS)}
    lines = [f"<!-- scripts/benchmark.py, {time.strftime('%Y-%m-%d')}, {where}; COLUMNS={SWEEP_EXAMPLE_COLUMNS} -->",
             "```console", f"$ dvc exp run -S {SWEEP_PARAM}", "...", *run_output.rstrip().splitlines()[-2:]]
    for command in SWEEP_EXAMPLE_COMMANDS:
        result = subprocess.run(command, cwd=cwd, env=env, text=True, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT)
        if result.returncode != 0:
            raise SystemExit(f"{shlex.join(command)} failed with exit code {result.returncode}:\n{result.stdout}")
        lines += [f"$ {shlex.join(command)}", *(line.rstrip() for line in result.stdout.rstrip().splitlines())]
    return "\n".join(lines + ["```"]) + "\n"


def _rss(process: psutil.Process) -> int:
    try:
        return process.memory_info().rss
    except psutil.Error:
        return 0


def training_steps(stage: StageRecord, params, root: Path) -> int | None:
    """Gradient updates a stage ran (env steps for the expert), from its metrics or params."""
    from dtla.training import outputs as out

    # A no-prior twin runs its stage's code; a claims twin too, on the seeds of claims.seeds.
    group = stage.name.split("@")[0].removesuffix("_claims").removesuffix("_no_prior")
    replicates = out.CLAIMS if "--replicates claims" in stage.cmd else out.BASE
    seeds = replicates.seeds(params)
    n_unlabelled = re.search(r"--n-unlabelled (\d+)", stage.cmd)
    codes = re.search(r"--no-prior-codes (\d+)", stage.cmd)
    variant = out.no_prior(int(codes.group(1))) if codes else out.no_prior() if "--no-prior" in stage.cmd else out.DEFAULT
    per_stage_seeds = 1 if "--seed" in stage.cmd else len(seeds)
    if group == "expert":
        return params.expert.total_env_steps * len(seeds)
    if group == "lam":
        return params.lam.train_steps * len(seeds)
    if group in ("decoder", "idm"):
        n = int(re.search(r"--n-labelled (\d+)", stage.cmd).group(1))
        files = [root / out.table1_metrics(group, seed, n, variant, replicates) for seed in seeds]
        return sum(json.loads(f.read_text())["steps_run"] for f in files) if all(f.is_file() for f in files) else None
    budgets = {"bc": params.policy_mlp, "vpt_bc": params.policy_mlp, "la_policy": params.policy_mlp,
               "prompt_dtla": params.prompt_dtla, "prompt_dtla_paper": params.prompt_dtla}
    if group in budgets and n_unlabelled:
        return budgets[group].steps_for(int(n_unlabelled.group(1))) * per_stage_seeds
    return None


# --- small timed loops (run in the clone, after the repro, on its data) ----------------------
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


BREAKDOWN_N, BREAKDOWN_SEED, BREAKDOWN_UPDATES = 1000, 0, 40
WARMUP_UPDATES = 30
BREAKDOWN_PHASES = ("batch assembly", "forward", "backward", "optimiser")
FORWARD_PARTS = ("sparse observations", "embedding", "attention", "feedforward", "head and loss")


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


# --- the report -----------------------------------------------------------------------------
def cpu_model_name() -> str:
    """The CPU's model name (``lscpu``'s "Model name", from /proc/cpuinfo), or the platform's word."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, object]:
    info: dict[str, object] = {
        "cpu_cores": os.cpu_count(), "cpu": platform.processor() or platform.machine(),
        "memory_gib": round(psutil.virtual_memory().total / 2**30, 1), "python": platform.python_version(),
        "cpu_model": cpu_model_name(),
    }
    try:
        import torch

        from dtla.config import resolve_bf16_autocast

        # Whether this CPU computes bf16 natively (AMX or AVX512-BF16): stage times on such a CPU
        # and on an AVX2-only one are not comparable.
        info["cpu_bf16_native"] = resolve_bf16_autocast("auto", "cpu")
        if torch.cuda.is_available():
            info["gpu"] = torch.cuda.get_device_name(0)
    except ImportError:
        pass
    return info


def render(summary: dict) -> str:
    repro, micro, host = summary["repro"], summary["throughput"], summary["machine"]
    gpu = f", {host['gpu']}" if "gpu" in host else ""
    stages = repro["stages"]
    lines = [
        "# Benchmarks",
        "",
        f"Measured by `python scripts/benchmark.py` on {host['cpu_cores']} CPU cores "
        f"({host.get('cpu_model', host['cpu'])}, bf16 {'native' if host.get('cpu_bf16_native') else 'not native'}{gpu}), "
        f"{host['memory_gib']} GiB, Python {host['python']}, {summary['date']}: one `dvc repro` of "
        f"{'the targets ' + ', '.join(summary['targets']) if summary['targets'] else 'the whole DAG'} "
        f"on `{summary['params']}`, in a fresh clone with an empty DVC cache (every stage ran).",
        "",
        f"- **dvc repro wall-clock: {summary['dvc_repro_wall_s']:.1f} s** "
        f"({summary['dvc_repro_wall_s'] / 60:.1f} min), {len(stages)} stages",
        f"- CPU time of the whole process tree: {repro['cpu_s']:.1f} s; "
        f"mean busy cores {summary['mean_busy_cores']:.2f} of {host['cpu_cores']}",
        f"- peak resident memory of the tree (dvc included): {repro['peak_rss_mib']:.0f} MiB",
        *_bars(summary),
        *_breakdown_lines(summary),
        "## Throughput (timed loops of the real functions, in the clone)",
        "",
        "| measurement | value |",
        "|---|---:|",
        *[f"| {name} | {_number(micro[name])} |" for name in sorted(micro)],
        "",
        "## Stages",
        "",
        "Wall-clock from DVC's `Running stage` line to its `Updating lock file` line (start-up of",
        "`python -m`, loading, training, evaluation and writing included); steps/s = the stage's",
        "training steps (env steps for `expert`) over that wall-clock. Peak memory: the stage's",
        f"processes, sampled every {SAMPLE_EVERY_S} s.",
        "",
        "| stage | wall-clock (s) | CPU (s) | peak memory (MiB) | training steps | steps/s |",
        "|---|---:|---:|---:|---:|---:|",
        *[f"| `{s['name']}` | {s['wall_s']:.1f} | {s['cpu_s']:.1f} | {s['peak_rss_mib']:.0f} | "
          f"{'' if s['training_steps'] is None else s['training_steps']} | "
          f"{'' if s['steps_per_s'] is None else format(s['steps_per_s'], ',.1f')} |" for s in stages],
        f"| **sum of stages** | {sum(s['wall_s'] for s in stages):.1f} | {sum(s['cpu_s'] for s in stages):.1f} | "
        f"max {max((s['peak_rss_mib'] for s in stages), default=0):.0f} | | |",
        "",
    ]
    return "\n".join(lines)


def _bars(summary: dict) -> list[str]:
    lines = []
    if summary.get("prompt_dtla_update_core_ms") is not None:
        lines.append(f"- `prompt_dtla@{BREAKDOWN_N}`: {summary['prompt_dtla_update_core_ms']:.1f} core-ms per update "
                     f"(wall-clock x cores / updates, evaluation included), "
                     f"{summary['prompt_dtla_update_cpu_ms']:.1f} CPU-ms")
    if summary.get("sweep"):
        sweep = summary["sweep"]
        lines.append(f"- the README's sweep point, `dvc exp run -S {sweep['params']}` after the full run (same clone "
                     f"and cache): **{sweep['wall_s']:.1f} s** ({sweep['wall_s'] / 60:.1f} min), "
                     f"{len(sweep['stages_run'])} stages: {', '.join(f'`{n}`' for n in sweep['stages_run'])}")
    return lines + [""]


def _breakdown_lines(summary: dict) -> list[str]:
    breakdowns = summary.get("update_breakdown_ms") or {}
    if not breakdowns:
        return []
    # The same table from the run's summary or from benchmark.json (whose keys are sorted): the
    # code before first, the phases in the order of an update, then the forward's parts.
    labels = sorted(breakdowns, key=lambda label: not label.startswith("before"))
    phases = [p for p in (*BREAKDOWN_PHASES, *(f"forward: {part}" for part in FORWARD_PARTS))
              if any(p in b for b in breakdowns.values())]
    lines = [
        f"## Where a Prompt-DTLA update goes (N = {BREAKDOWN_N:,}, batch 128, one thread, ms)",
        "",
        f"Mean over {BREAKDOWN_UPDATES} updates of the real training functions on the same data (seed 0's LAM "
        "latents), each code version on its own params.yaml; the forward's parts from `record_function` "
        "labels in the model (profiled separately, scaled to the forward's time; the old code has none).",
        "",
        "| phase | " + " | ".join(labels) + " |",
        "|---|" + "---:|" * len(labels),
    ]
    for phase in [*phases, "total"]:
        cells = [f"{breakdowns[label][phase]:.2f}" if phase in breakdowns[label] else "" for label in labels]
        name = f"**{phase}**" if phase == "total" else phase
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    evaluation = summary.get("evaluation_breakdown_s") or {}
    if evaluation:
        lines += ["", "Evaluation of the final N = 1,000 model (seed 0, one thread, key-value cache): "
                  + "; ".join(f"{k} {v:.2f}" for k, v in evaluation.items()) + "."]
    return lines + [""]


def _number(value: float) -> str:
    return f"{value:,.0f}" if value >= 100 else f"{value:.3g}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repo", type=Path, default=REPO, help="the git repository to measure (default: this one)")
    parser.add_argument("--params", type=Path, help="a params file to run instead of the committed params.yaml")
    parser.add_argument("--stages", nargs="*", default=[], help="dvc repro targets (default: the whole DAG)")
    parser.add_argument("--output-dir", type=Path, help="where reports/ goes (default: the measured repository)")
    parser.add_argument("--keep", action="store_true", help="keep the scratch clone (its path is printed)")
    parser.add_argument("--baseline-ref", default=BASELINE_REF,
                        help="the git revision whose Prompt-DTLA update is timed beside this one's ('before')")
    parser.add_argument("--no-sweep", action="store_true", help="skip the README's sweep point after the run")
    parser.add_argument("--sweep-in", type=Path, metavar="CLONE",
                        help="only the sweep point, in the repository CLONE of a finished --keep --no-sweep run "
                             "(brought up to date with `dvc repro` first); adds it to that run's benchmark files")
    parser.add_argument("--resume", type=Path, metavar="SCRATCH",
                        help="the measurements after the repro only, in the scratch folder SCRATCH of a run "
                             "that finished its dvc repro (its repro.json) but not the rest")
    parser.add_argument("--breakdown", type=Path, help=argparse.SUPPRESS)  # internal: time one code version
    args = parser.parse_args()
    if args.breakdown:  # run in a subprocess, with that code version on PYTHONPATH
        print(json.dumps(update_breakdown(args.breakdown)))
        return None
    repo = args.repo.resolve()
    out_dir = (args.output_dir or repo / "reports").resolve()
    if args.sweep_in:
        return sweep_only(args.sweep_in.resolve(), out_dir)
    params_file = args.params.resolve() if args.params else None

    scratch = args.resume.resolve() if args.resume else Path(tempfile.mkdtemp(prefix="dtla-bench-"))
    root = scratch / "repo"
    env = {**os.environ, "PYTHONPATH": str(root / "src"), "PYTHONUNBUFFERED": "1", "DVC_NO_ANALYTICS": "1"}
    finished = False
    try:
        if args.resume:
            repro = load_repro(scratch / REPRO_RECORD)
        else:
            subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(repo), str(root)], check=True)
            if params_file:
                shutil.copy(params_file, root / "params.yaml")
            print(f"benchmark: dvc repro in {root} (log: {scratch / 'repro.log'})", flush=True)
            repro = measure_repro(root, args.stages, env, scratch / "repro.log")
            # Kept at once: what follows the repro can fail without losing its hour (--resume).
            (scratch / REPRO_RECORD).write_text(json.dumps(asdict(repro)))

        sys.path.insert(0, str(root / "src"))
        from dtla.atomic import write_json, write_text
        from dtla.config import load_params

        params = load_params(root / "params.yaml")
        for stage in repro.stages:
            stage.training_steps = training_steps(stage, params, root)
            if stage.training_steps is not None and stage.wall_s > 0:
                stage.steps_per_s = stage.training_steps / stage.wall_s
        breakdowns, evaluation, sweep = {}, {}, None
        if prompt_model(root).is_file():
            inputs = scratch / "prompt_dtla_inputs.npz"
            prompt_dtla_inputs(root, inputs)
            baseline = scratch / "baseline"
            shutil.rmtree(baseline, ignore_errors=True)  # a resumed run's
            subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(repo), str(baseline)], check=True)
            subprocess.run(["git", "checkout", "-q", args.baseline_ref], cwd=baseline, check=True)
            for label, code in ((f"before ({args.baseline_ref[:7]})", baseline), ("after (this commit)", root)):
                breakdowns[label] = breakdown_in(code, inputs, env)
            evaluation = evaluation_breakdown(root)
        micro = micro_benchmarks(root)
        # The resumed run's targets are its record's: a sweep after a few stages would run the whole DAG.
        if not args.no_sweep and not repro.targets:
            sweep = measure_sweep(root, env, scratch / "sweep.log")
        finished = True
    finally:
        if args.keep or args.resume or not finished:
            print(f"benchmark: kept {scratch}")
        else:
            os.chdir(REPO)
            shutil.rmtree(scratch, ignore_errors=True)

    cores = os.cpu_count() or 1
    prompt_stage = next((st for st in repro.stages if st.name == f"prompt_dtla@{BREAKDOWN_N}"), None)
    summary = {
        "dvc_repro_wall_s": round(repro.wall_s, 1),
        "mean_busy_cores": round(repro.cpu_s / repro.wall_s, 2),
        "lam_sweep_wall_s": round(sweep["wall_s"], 1) if sweep else None,
        # Core-time per update of prompt_dtla@1000 (wall-clock x cores / updates: evaluation,
        # start-up and idle cores included), and its CPU time per update.
        "prompt_dtla_update_core_ms": round(prompt_stage.wall_s * cores / prompt_stage.training_steps * 1000, 1)
        if prompt_stage and prompt_stage.training_steps else None,
        "prompt_dtla_update_cpu_ms": round(prompt_stage.cpu_s / prompt_stage.training_steps * 1000, 1)
        if prompt_stage and prompt_stage.training_steps else None,
        "sweep": sweep,
        "update_breakdown_ms": breakdowns,
        "evaluation_breakdown_s": evaluation,
        "date": time.strftime("%Y-%m-%d"),
        "params": str(params_file.name if params_file else "params.yaml"),
        "targets": repro.targets,
        "machine": machine(),
        "repro": {key: value for key, value in asdict(repro).items() if key != "targets"},  # at the top level
        "throughput": micro,
    }
    if sweep:
        write_text(out_dir / SWEEP_EXAMPLE, sweep.pop("example"))
    summary = _rounded(summary)  # benchmarks.md shows what benchmark.json holds (sweep_only renders it again)
    write_json(out_dir / "metrics" / "benchmark.json", summary)
    write_text(out_dir / "benchmarks.md", render(summary))
    print(f"benchmark: dvc repro {repro.wall_s:.1f} s, mean busy cores {summary['mean_busy_cores']:.2f}; "
          f"wrote {out_dir / 'benchmarks.md'} and {out_dir / 'metrics' / 'benchmark.json'}")


def sweep_only(root: Path, out_dir: Path) -> None:
    """The sweep point in a kept clone whose full run ``out_dir``'s benchmark files already record
    (``--keep --no-sweep``): e.g. when only the report's code changed after the run started."""
    env = {**os.environ, "PYTHONPATH": str(root / "src"), "PYTHONUNBUFFERED": "1", "DVC_NO_ANALYTICS": "1"}
    status = subprocess.run(["dvc", "status", "-q"], cwd=root, env=env)
    if status.returncode != 0:
        raise SystemExit(f"{root} is not up to date with its dvc.yaml: run `dvc repro` there first")
    sys.path.insert(0, str(root / "src"))
    from dtla.atomic import write_json, write_text

    summary = json.loads((out_dir / "metrics" / "benchmark.json").read_text())
    sweep = measure_sweep(root, env, root.parent / "sweep.log")
    summary["lam_sweep_wall_s"] = round(sweep["wall_s"], 1)
    write_text(out_dir / SWEEP_EXAMPLE, sweep.pop("example"))
    summary["sweep"] = sweep
    write_json(out_dir / "metrics" / "benchmark.json", _rounded(summary))
    write_text(out_dir / "benchmarks.md", render(summary))
    print(f"benchmark: sweep {sweep['wall_s']:.1f} s, {len(sweep['stages_run'])} stages; wrote {out_dir / 'benchmarks.md'}")


def _rounded(value):
    """Floats to 4 significant decimals, for a readable committed JSON."""
    if isinstance(value, float):
        return round(value, 4)
    if isinstance(value, dict):
        return {key: _rounded(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_rounded(item) for item in value]
    return value


if __name__ == "__main__":
    sys.exit(main())
