"""Stage ``prompt_dtla@<N>`` (and ``prompt_dtla_paper@<N>``): Prompt-DTLA (paper section 3, Table 5).

The seed's LAM labels the N unlabelled trajectories with latents; the causal transformer
learns to predict them over K stitched trajectories of one task (Algorithm 1, 15-22). At run
time (Algorithm 2) each episode's prompt is one expert demonstration of the same task from
another start (``data/dataset/prompts_<env>.npz``), labelled by the LAM, never with actions;
the decoder of ``decoder@<seed>-<L>`` (L = ``policies.table5_n_labelled``) maps each
predicted latent to an action. The final checkpoint is also scored with a same-room
wrong-target prompt (stage ``control_prompts``) and with no prompt.

``--recipe paper`` is the paper's recipe, the row beside ours: Table 2's learning rate, no
augmentation, trajectories stitched within tasks only; everything else as ours.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from dtla.config import AugmentationConfig, Paths, load_params, resolve_device
from dtla.data.trajectories import TrajectoryStore
from dtla.envs import ENV_NAMES, all_tasks
from dtla.models.transformer import PromptTransformer, TransformerConfig
from dtla.stages import outputs as out
from dtla.stages import run_stage
from dtla.stages.decoder import label
from dtla.stages.policy_stage import SeedResult, check_grid, load_decoder, load_lam, load_subset, run_policy_stage, train_store, cpu_state
from dtla.training.action_models import TransitionSet
from dtla.training.evaluation import PROMPT_STREAM, Evaluator, evaluation_plan
from dtla.training.prompt_dtla import LabelledTrajectories, PromptDTLAPolicy, Segment, train_prompt_dtla
from dtla.training.rollout import EpisodeSpec


def segments(store: TrajectoryStore, latents: np.ndarray) -> list[Segment]:
    """Each trajectory's observations with its transitions' latents."""
    offsets = np.concatenate([[0], np.cumsum(store.lengths)])
    return [Segment(store.trajectory(n).observations, latents[offsets[n] : offsets[n + 1]]) for n in range(len(store))]


def label_store(lam, store: TrajectoryStore, latent: str) -> np.ndarray:
    starts, nexts = store.observations_only().transition_indices()
    obs = torch.from_numpy(store.observations)
    transitions = TransitionSet(obs[torch.from_numpy(starts)], obs[torch.from_numpy(nexts)],
                                torch.zeros(len(starts), dtype=torch.long))
    return label(lam, transitions, latent)[0].numpy()


def assign_prompts(
    env: str, specs: list[EpisodeSpec], pool: list[Segment], pool_tasks: np.ndarray, seed: int
) -> list[Segment]:
    """For each episode, one of the pool's demonstrations made for its task, chosen at random."""
    index = {task: i for i, task in enumerate(all_tasks(env))}
    rng = np.random.default_rng([PROMPT_STREAM, seed, len(specs)])
    chosen = []
    for spec in specs:
        candidates = np.flatnonzero(pool_tasks == index[spec.task])
        if len(candidates) == 0:
            raise ValueError(f"no prompt for task {spec.task} of {env}")
        chosen.append(pool[int(rng.choice(candidates))])
    return chosen


@run_stage
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-unlabelled", type=int, required=True)
    parser.add_argument("--recipe", choices=("ours", "paper"), default="ours")
    args = parser.parse_args()
    params = load_params()
    stage = "prompt_dtla" if args.recipe == "ours" else "prompt_dtla_paper"
    allowed = params.prompt_dtla.n_unlabelled if args.recipe == "ours" else params.prompt_dtla.paper_recipe_n_unlabelled
    check_grid(params, args.n_unlabelled, allowed)
    config = params.prompt_dtla
    if args.recipe == "paper":
        config = config.model_copy(update={"learning_rate": config.paper_recipe_learning_rate,
                                           "augmentation": AugmentationConfig(colour_permutation=False, rotation=False),
                                           "stitch_across_tasks": False})
    n_labelled, latent_kind = params.policies.table5_n_labelled, params.decoder.latent
    store = train_store()
    device = resolve_device(params.device)
    prompt_stores = {env: TrajectoryStore.load(Paths.prompt_trajectories(env)) for env in ENV_NAMES}
    control_stores = {env: TrajectoryStore.load(out.control_prompts(env)) for env in ENV_NAMES}
    steps = config.steps_for(args.n_unlabelled)
    plan = evaluation_plan(params, steps)
    eval_seed = params.policies.eval_seed

    def job(seed: int) -> SeedResult:
        data = load_subset(store, params, seed, args.n_unlabelled)
        lam = load_lam(seed)
        train_segments = segments(data.store, label_store(lam, data.store, latent_kind))
        _, inverse = np.unique(data.store.task_index, return_inverse=True)
        labelled = LabelledTrajectories(train_segments, [np.flatnonzero(inverse == k) for k in range(inverse.max() + 1)])
        pools = {kind: {env: (segments(s, label_store(lam, s, latent_kind)), s.task_index) for env, s in stores.items()}
                 for kind, stores in (("right", prompt_stores), ("wrong", control_stores))}
        decoder = load_decoder(seed, n_labelled)

        def make_policy(model, env: str, specs: list[EpisodeSpec], kind: str) -> PromptDTLAPolicy:
            prompts = [None] * len(specs) if kind == "none" else assign_prompts(env, specs, *pools[kind][env], eval_seed)
            return PromptDTLAPolicy(model, decoder, prompts)

        model_config = TransformerConfig(
            latent_dim=lam.config.code_dim, embedding_dim=config.embedding_dim, n_layers=config.n_layers,
            n_heads=config.n_heads, feedforward_dim=config.feedforward_dim, dropout=config.dropout,
            max_timestep=params.env.max_steps + 1, max_trajectories=config.stitched_trajectories)
        torch.manual_seed(seed)
        model = PromptTransformer(model_config)
        evaluator = Evaluator(plan, make_policy)
        train_prompt_dtla(model, labelled, config, seed, plan.checkpoint_steps, evaluator, device)
        return SeedResult(seed, stage, {**model_config.__dict__, "train_steps": steps}, cpu_state(model),
                          data.summary(), {n_labelled: evaluator.summary(("right", "wrong", "none"))})

    run_policy_stage(stage, params, args.n_unlabelled, None, job)


if __name__ == "__main__":
    main()
