"""Stage ``prompt_dtla@<N>`` (and ``prompt_dtla_paper@<N>``): Prompt-DTLA (paper section 3, Table 5).

The seed's LAM labels the N unlabelled trajectories with latents; the causal transformer
learns to predict them over K stitched trajectories of one task (Algorithm 1, 15-22). At run
time (Algorithm 2) each episode's prompt is one expert demonstration of the same task from
another start (``data/dataset/seed_<s>/prompts_<env>.npz``, by the seed's own expert), labelled by the LAM, never with actions;
the decoder of ``decoder@<seed>-<L>`` (L = ``policies.table5_n_labelled``) maps each
predicted latent to an action. The final checkpoint is also scored with a same-room
wrong-target prompt (stage ``control_prompts``) and with no prompt.

``--recipe paper`` is the paper's recipe, the row beside ours: Table 2's learning rate, no
augmentation, trajectories stitched within tasks only; everything else as ours.
``--recipe turned`` (stage ``prompt_dtla_turned@<N>``) is ours with each stitched trajectory
turned, with probability ``prompt_dtla.turned_recipe_turn_probability``, by its own 1-3 quarter
turns (``prompt_dtla.turned_recipe_*``): the trajectories of a
sequence share the target door's colour but not its position, so copying where the prompt
ended no longer predicts the latents (README, distribution shift).
``--recipe reading`` (stage ``prompt_dtla_reading@<N>``, N of ``prompt_dtla_reading.n_unlabelled``) is
ours with the reading recipe's levers (``prompt_dtla_reading``: no ball in a share of the prompted
trajectories, prompts of other rooms sharing only the target's colour, the loss on the prompted
trajectory, a colour head, checkpoints chosen on cue-conflict episodes too, its own weight decay);
``--leave-out V`` (stages ``prompt_dtla_reading_study@<V>-<N>``, V of ``prompt_dtla_reading.leave_one_out``)
is it with lever V off, the model ``prompt_dtla_reading_<V>``: a variant is a param, not a copy.
``--no-prior-codes K`` (stages ``prompt_dtla[_paper]_no_prior@<K>-<N>``): on the vanilla LAM of K
codes and its decoder. Each run also scores the final model teacher-forced on the test tasks'
demonstrations (:func:`dtla.training.prompt_dtla.teacher_forced_accuracy`): how often it predicts
the LAM's code, and the true action through the decoder. ``--replicates claims`` (stage
``prompt_dtla_claims@<N>``, our recipe on the default LAM): the seeds of ``claims.seeds`` at the
claims' N, on their own data, LAMs, decoders and control prompts (under ``data/claims``).
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from dtla.config import READING_VARIANTS, AugmentationConfig, ParamsError, resolve_device
from dtla.data.trajectories import TrajectoryStore
from dtla.envs import ENV_NAMES, split_tasks
from dtla.models.transformer import PromptTransformer, TransformerConfig
from dtla.stages import run_stage
from dtla.stages.policy_stage import SeedResult, check_grid, cpu_state, load_subset, parse_grid_point, run_policy_stage
from dtla.training.action_models import TransitionSet
from dtla.training.augmentation import HeldoutRooms
from dtla.training.evaluation import Evaluator, assign_prompts, evaluation_plan, prompt_seed, test_demonstrations
from dtla.training.loading import label, load_decoder, load_lam
from dtla.training import outputs as out
from dtla.training.outputs import control_store, prompt_store, train_store
from dtla.training.prompt_dtla import (
    LabelledTrajectories, PromptDTLAPolicy, ReadingLevers, Segment, SegmentTurns, teacher_forced_accuracy,
    train_prompt_dtla,
)
from dtla.training.rollout import EpisodeSpec


# --recipe -> the stage (and results.csv method) it names.
RECIPES = {"ours": "prompt_dtla", "paper": "prompt_dtla_paper", "turned": "prompt_dtla_turned",
           "reading": "prompt_dtla_reading"}


def add_recipe_arguments(parser: argparse.ArgumentParser) -> None:
    """``--recipe`` and, for the reading recipe, ``--leave-out V`` (its study's variant V)."""
    parser.add_argument("--recipe", choices=RECIPES, default="ours")
    parser.add_argument("--leave-out", choices=READING_VARIANTS, default=None,
                        help="the reading recipe with this lever off (prompt_dtla_reading.leave_one_out)")


def recipe_stage(args: argparse.Namespace, params) -> str:
    """The model the command line names: ``RECIPES[--recipe]``, ``prompt_dtla_reading_<V>`` with
    ``--leave-out V`` (which must be one of ``prompt_dtla_reading.leave_one_out``)."""
    if args.leave_out is None:
        return RECIPES[args.recipe]
    if args.recipe != "reading":
        raise ParamsError(f"--leave-out {args.leave_out} is a variant of the reading recipe; allowed: --recipe reading")
    if args.leave_out not in params.prompt_dtla_reading.leave_one_out:
        raise ParamsError(f"--leave-out {args.leave_out} is not in params.yaml's prompt_dtla_reading.leave_one_out "
                          f"{params.prompt_dtla_reading.leave_one_out}; allowed: one of those")
    return out.reading_stage(args.leave_out)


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


def actions_of(store: TrajectoryStore) -> list[np.ndarray]:
    """Each trajectory's true actions: used only to score (the teacher-forced action accuracy)."""
    return [store.trajectory(n).actions.astype(np.int64) for n in range(len(store))]


def selection_bonus(params, plan, random_pool: tuple[list[Segment], TrajectoryStore], decoder, weight: float):
    """Lever (v): each checkpoint's selection episodes also played under cue conflict, prompted
    by GoToDoorRandom's demonstrations of the selection's own GoToDoorRandom tasks."""
    # Imported here: only the reading recipe's stages depend on the shift conditions' code.
    from dtla.training.reading import conflict_bonus, conflict_episodes

    segments_, store = random_pool
    tasks = [s.task for s in plan.checkpoint_specs["GoToDoorRandom"]]
    training = frozenset(split_tasks(params.env.heldout_tasks, params.env.split_seed).train)
    episodes = {env: conflict_episodes(specs, store, tasks, training, params.policies.eval_seed)
                for env, specs in plan.checkpoint_specs.items()}
    return conflict_bonus(episodes, lambda model, played: PromptDTLAPolicy(
        model, decoder, [segments_[i] for i in played.prompt_index]), weight, params.env.max_steps)


@run_stage
def main() -> None:
    params, n_unlabelled, _, variant, args = parse_grid_point(
        __doc__.splitlines()[0], labelled=False, on="lam",
        extra=add_recipe_arguments)
    stage = recipe_stage(args, params)
    lists = out.replicates_from(args)
    if out.CLAIMS in lists.lists and (args.recipe != "ours" or not variant.prior):
        raise ParamsError("--replicates claims or all trains our recipe on the default LAM only (the claims' cells); "
                          "allowed: no --recipe, no --no-prior-codes")
    if not variant.prior:
        if args.recipe in ("turned", "reading"):
            raise ParamsError(f"--recipe {args.recipe} runs on the default LAM only; allowed: no --no-prior-codes")
        allowed = params.no_prior.prompt_dtla_n_unlabelled
    elif args.recipe == "ours":
        allowed = out.grid_for(lists, lambda: params.prompt_dtla.n_unlabelled, lambda: params.claims.n_unlabelled)
    elif args.recipe == "paper":
        allowed = params.prompt_dtla.paper_recipe_n_unlabelled
    elif args.recipe == "reading":
        allowed = params.prompt_dtla_reading.n_unlabelled
    else:
        allowed = params.prompt_dtla.turned_recipe_n_unlabelled
    check_grid(params, n_unlabelled, allowed)
    config = params.prompt_dtla
    turns = (SegmentTurns(config.turned_recipe_turn_probability, config.turned_recipe_curriculum_fraction,
                          config.turned_recipe_door_weight) if args.recipe == "turned" else None)
    reading = params.prompt_dtla_reading.levers(args.leave_out) if args.recipe == "reading" else None
    levers = ReadingLevers() if reading is None else ReadingLevers(
        reading.hidden_ball_share, reading.colour_pairs, reading.prompted_loss, reading.colour_head_weight,
        reading.conflicting_ball_share)
    if reading is not None:
        config = config.model_copy(update={"weight_decay": reading.weight_decay,
                                           "learning_rate": reading.learning_rate})
    if args.recipe == "paper":
        config = config.model_copy(update={"learning_rate": config.paper_recipe_learning_rate,
                                           "augmentation": AugmentationConfig(colour_permutation=False, rotation=False),
                                           "stitch_across_tasks": False})
    n_labelled, latent_kind = params.policies.table5_n_labelled, params.decoder.latent
    device = resolve_device(params.device)
    # Each replicate's data, prompts and controls (by its own expert); read before any seed trains.
    layouts = lists.layouts(params)
    stores = {seed: train_store(seed, layouts[seed]) for seed in params.seeds}
    prompt_stores = {seed: {env: prompt_store(env, seed, layouts[seed]) for env in ENV_NAMES} for seed in params.seeds}
    control_stores = {seed: {env: control_store(env, seed, layouts[seed]) for env in ENV_NAMES} for seed in params.seeds}
    steps = config.steps_for(n_unlabelled)
    heldout = HeldoutRooms.of(params.env)  # no training sample is a held-out task, however augmented

    def job(seed: int) -> SeedResult:
        data = load_subset(stores[seed], params, seed, n_unlabelled)
        lam = load_lam(seed, variant, layouts[seed])
        train_segments = segments(data.store, label_store(lam, data.store, latent_kind))
        _, inverse = np.unique(data.store.task_index, return_inverse=True)
        labelled = LabelledTrajectories(train_segments, [np.flatnonzero(inverse == k) for k in range(inverse.max() + 1)])
        pools = {kind: {env: (segments(s, label_store(lam, s, latent_kind)), s) for env, s in by_env[seed].items()}
                 for kind, by_env in (("right", prompt_stores), ("wrong", control_stores))}
        decoder = load_decoder(seed, n_labelled, variant, layouts[seed])
        plan, prompts_seed = evaluation_plan(params, steps, seed), prompt_seed(params, seed)  # the replicate's

        def make_policy(model, env: str, specs: list[EpisodeSpec], kind: str) -> PromptDTLAPolicy:
            prompts = [None] * len(specs) if kind == "none" else assign_prompts(env, specs, *pools[kind][env], prompts_seed)
            return PromptDTLAPolicy(model, decoder, prompts)

        model_config = TransformerConfig(
            latent_dim=lam.config.code_dim, embedding_dim=config.embedding_dim, n_layers=config.n_layers,
            n_heads=config.n_heads, feedforward_dim=config.feedforward_dim, dropout=config.dropout,
            max_timestep=params.env.max_steps + 1, max_trajectories=config.stitched_trajectories,
            door_head=turns is not None and turns.door_weight > 0, colour_head=levers.colour_head_weight > 0)
        torch.manual_seed(seed)
        model = PromptTransformer(model_config)
        bonus = None
        if reading is not None and reading.selection_conflict_weight > 0:
            bonus = selection_bonus(params, plan, pools["right"]["GoToDoorRandom"], decoder,
                                    reading.selection_conflict_weight)
        evaluator = Evaluator(plan, make_policy, selection_bonus=bonus)
        train_prompt_dtla(model, labelled, config, seed, plan.checkpoint_steps, evaluator, heldout, device, turns,
                          levers)
        summary = evaluator.summary(("right", "wrong", "none"))
        for env, store in prompt_stores[seed].items():  # on the test tasks' demonstrations, as every score
            test = test_demonstrations(params, env, store)
            summary["envs"][env].update(teacher_forced_accuracy(
                model, decoder, segments(test, label_store(lam, test, latent_kind)), test.task_index, actions_of(test)))
        return SeedResult(seed, stage, {**model_config.__dict__, "train_steps": steps}, cpu_state(model),
                          data.summary(), {n_labelled: summary})

    run_policy_stage(stage, params, n_unlabelled, None, job, variant, lists)


if __name__ == "__main__":
    main()
