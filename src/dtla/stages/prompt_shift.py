"""Stage ``prompt_shift@<N>`` (``prompt_shift_paper@<N>``, ``prompt_shift_turned@<N>``,
``prompt_shift_reading@<N>``, ``prompt_shift_reading_study@<V>-<N>``): does a
trained Prompt-DTLA read its task from the prompt, or go where the prompt went?

The paper's future work (question 3) asks how Prompt-DTLA generalises under distribution shift.
Every seed's final model of the stage (``--recipe``: ours, the paper's, the turned recipe, the
reading recipe; ``--leave-out V``: the reading recipe's variant V) plays
``prompt_shift.episodes`` episodes per env under each condition of :mod:`dtla.training.shift`
((a) same room, (b) other room same wall, (c) other room other wall, (d) its own task turned,
(e) cue conflict: the prompt's target colour names another door than the ball, (f) no cue: the
policy sees the room without its ball and only the prompt's colour names the target, no prompt,
and (f)'s episodes without their prompt), the same start states for every model and condition of
a replicate (each replicate's own: :func:`dtla.training.evaluation.episode_seed`). The episodes are of the test tasks
(:func:`dtla.training.evaluation.test_tasks`), and so are the prompts: the test tasks'
demonstrations by the seed's own expert (``outputs.prompt_store``; (e) on GoToDoorNew from
GoToDoorRandom's), labelled by the seed's LAM; the decoder is that of Prompt-DTLA's own stage.
GoToDoorRandom's episodes are of the test tasks that (d) can prompt (a turn of the room is
held out too), so that every condition plays the same episodes. Writes
``reports/metrics/prompt_shift/<stage>_n<N>.json``: per seed, env and condition the return and the
shares of where the episodes went (:func:`dtla.training.shift.destination`).
``--replicates claims`` (stage ``prompt_shift_claims@<N>``, N of ``claims.prompt_shift_n_unlabelled``):
the models of ``prompt_dtla_claims@<N>`` (the seeds of ``claims.seeds``), on the same episodes, into
``reports/metrics/claims/prompt_shift/``; the report reads both files of a model as one.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from dtla.atomic import write_json
from dtla.config import Params, load_params, replicate_seed
from dtla.data.trajectories import TrajectoryStore
from dtla.envs import ENV_NAMES, Task, split_tasks
from dtla.stages import run_stage
from dtla.stages.policy_stage import policy_workers
from dtla.stages.prompt_dtla import add_recipe_arguments, label_store, recipe_stage, segments
from dtla.training import outputs as out
from dtla.training.evaluation import start_poses, test_demonstrations, test_tasks
from dtla.training.loading import load_decoder, load_lam, load_policy_network
from dtla.training.parallel import map_jobs
from dtla.training.prompt_dtla import PromptDTLAPolicy
from dtla.training.rollout import EpisodeSpec, cycled_specs, run_episodes, score_episodes
from dtla.training.shift import (
    CONDITIONS, NO_DOOR, NO_PROMPT_TWIN, WITHOUT_CUE, PromptPool, WithoutBall, choose_prompts, destination,
    destination_shares, turn_store, turnable_tasks,
)

# Seed streams of the shift episodes and of each condition's prompt choice.
EPISODE_STREAM, PROMPT_STREAM = 5, 6


@dataclass
class ConditionEpisodes:
    """One condition's episodes on one env, and the prompts they were shown."""

    specs: list[EpisodeSpec]
    prompts: TrajectoryStore | None  # as shown (turned for ``turned``); None: no episode had one
    pool_index: np.ndarray  # each episode's prompt in the pool (-1: none)
    prompt_target_door: np.ndarray  # where the shown prompt's target stands (-1: no prompt)
    prompt_colour_door: np.ndarray  # the episode's door of the prompt's target colour (-1: none)
    episodes: list


def play_condition(policy_for: Callable[[TrajectoryStore | None, int], PromptDTLAPolicy], specs: list[EpisodeSpec],
                   store: TrajectoryStore, condition: str, rng: np.random.Generator,
                   training_tasks: frozenset[Task], max_steps: int) -> ConditionEpisodes:
    """Each episode's prompt chosen under ``condition`` from ``store`` and shown (turned for
    ``turned``; none for ``no_prompt``) to the policy ``policy_for(prompts, episodes)`` builds; the
    episodes played. In (f) and its twin the policy sees every room without its ball
    (:class:`~dtla.training.shift.WithoutBall`; the env, and the observations the destinations are
    read from, keep it); the twin (``NO_PROMPT_TWIN``, given its prompted condition's ``rng`` draw)
    keeps the episodes and prompt doors of its prompted condition and shows no prompt."""
    if condition == "no_prompt":
        none = np.full(len(specs), NO_DOOR)
        episodes = run_episodes(policy_for(None, len(specs)), specs, batch_size=len(specs), max_steps=max_steps)
        return ConditionEpisodes(list(specs), None, none, none, none, episodes)
    choice = choose_prompts(NO_PROMPT_TWIN.get(condition, condition), [s.task for s in specs], start_poses(specs),
                            PromptPool.of(store), rng, training_tasks)
    kept = np.flatnonzero(choice.index >= 0)  # all but in a pool too small to hold every condition
    if len(kept) == 0:
        return ConditionEpisodes([], None, kept, kept, kept, [])
    shown = None if condition in NO_PROMPT_TWIN else store.select(choice.index[kept])
    if condition == "turned":
        shown = turn_store(shown, choice.quarter_turns[kept])
    played = [specs[i] for i in kept]
    policy = policy_for(shown, len(played))
    episodes = run_episodes(WithoutBall(policy) if condition in WITHOUT_CUE else policy, played,
                            batch_size=len(played), max_steps=max_steps)
    return ConditionEpisodes(played, shown, choice.index[kept], choice.prompt_target_door[kept],
                             choice.prompt_colour_door[kept], episodes)


def condition_scores(played: ConditionEpisodes) -> dict[str, float]:
    """The return and where the episodes went (``DESTINATIONS``: each one's :func:`destination`)."""
    if not played.episodes:
        return {"episodes": 0}
    scores = score_episodes(played.episodes)
    shares = destination_shares(np.array([destination(e.observations) for e in played.episodes]),
                                np.array([s.task.target_door for s in played.specs]), played.prompt_colour_door,
                                played.prompt_target_door)
    return {"episodes": len(played.episodes), "return": scores.return_mean, "return_stderr": scores.return_stderr,
            "success_rate": scores.success_rate, **shares}


def policy_maker(params: Params, stage: str, n_unlabelled: int, seed: int, replicates: out.Replicates = out.BASE
                 ) -> Callable[[TrajectoryStore | None, int], PromptDTLAPolicy]:
    """Seed ``seed``'s model of the stage, its LAM (which labels the prompts) and its decoder: a
    function from the prompts shown (None: no prompt) and the number of episodes to the policy."""
    lam = load_lam(seed, replicates=replicates)
    decoder = load_decoder(seed, params.policies.table5_n_labelled, replicates=replicates)
    model = load_policy_network(stage, n_unlabelled, None, seed, replicates=replicates)
    latent_kind = params.decoder.latent

    def policy_for(shown: TrajectoryStore | None, episodes: int) -> PromptDTLAPolicy:
        if shown is None:
            return PromptDTLAPolicy(model, decoder, [None] * episodes)
        return PromptDTLAPolicy(model, decoder, segments(shown, label_store(lam, shown, latent_kind)))

    return policy_for


def shift_specs(params: Params, env: str, seed: int) -> list[EpisodeSpec]:
    """Replicate ``seed``'s shift episodes of an env: the same for every model and condition; of the
    test tasks that (d) can prompt (all of them on GoToDoorNew; on GoToDoorRandom about a third, those
    with a held-out turn), or every test task where none can (a tiny split)."""
    config, tasks = params.prompt_shift, test_tasks(params, env)
    return cycled_specs(turnable_tasks(tasks, training_tasks(params)) or tasks, config.episodes,
                        seed=replicate_seed(config.seed * 100 + EPISODE_STREAM + ENV_NAMES.index(env), seed))


def prompt_rng(params: Params, env: str, condition: str, seed: int) -> np.random.Generator:
    """Replicate ``seed``'s draw of a condition's prompts, the same for every model; a no-prompt
    twin's is its prompted condition's, the same draw."""
    return np.random.default_rng([PROMPT_STREAM, replicate_seed(params.prompt_shift.seed, seed), ENV_NAMES.index(env),
                                  CONDITIONS.index(NO_PROMPT_TWIN.get(condition, condition))])


def training_tasks(params: Params) -> frozenset[Task]:
    return frozenset(split_tasks(params.env.heldout_tasks, params.env.split_seed).train)


def condition_store(params: Params, env: str, condition: str, seed: int, replicates: out.Replicates = out.BASE
                    ) -> TrajectoryStore:
    """The demonstrations a condition draws from: those of the env's test tasks (never a validation
    or training task; for (f) on GoToDoorNew: GoToDoorNew's, the pink
    door elsewhere); for (e) on GoToDoorNew, whose targets are all pink (no other colour to name),
    GoToDoorRandom's."""
    source = "GoToDoorRandom" if condition == "cue_conflict" else env
    return test_demonstrations(params, source, out.prompt_store(source, seed, replicates))


def seed_scores(params: Params, stage: str, n_unlabelled: int, seed: int, replicates: out.Replicates = out.BASE
                ) -> dict[str, dict[str, dict[str, float]]]:
    """Every env and condition for one seed's model."""
    policy_for, training = policy_maker(params, stage, n_unlabelled, seed, replicates), training_tasks(params)
    return {env: {condition: condition_scores(play_condition(
                policy_for, shift_specs(params, env, seed), condition_store(params, env, condition, seed, replicates),
                condition, prompt_rng(params, env, condition, seed), training, params.env.max_steps))
                  for condition in CONDITIONS}
            for env in ENV_NAMES}


@run_stage
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-unlabelled", type=int, required=True)
    add_recipe_arguments(parser)
    out.add_replicates_argument(parser)
    args = parser.parse_args()
    lists = out.replicates_from(args)
    params = out.replicate_params(load_params(), lists)
    stage = recipe_stage(args, params)
    for each in lists.lists:
        out.check_in_grid("n-unlabelled", args.n_unlabelled, out.shift_n_unlabelled_of(params, stage, each))
    layouts = lists.layouts(params)
    started = time.perf_counter()
    results = map_jobs(lambda seed: seed_scores(params, stage, args.n_unlabelled, seed, layouts[seed]), params.seeds,
                       *policy_workers(params))
    by_seed = dict(zip(params.seeds, results))
    for replicates, seeds in out.by_list(lists, layouts, params.seeds, int):
        write_json(out.shift_metrics(stage, args.n_unlabelled, replicates),
                   {"stage": stage, "n_unlabelled": args.n_unlabelled, "episodes": params.prompt_shift.episodes,
                    "conditions": list(CONDITIONS), "seeds": {str(seed): by_seed[seed] for seed in seeds}})
    means = ", ".join(f"{env} " + " ".join(f"{c} {np.mean([s[env][c].get('return', np.nan) for s in results]):.3f}"
                                           for c in CONDITIONS) for env in ENV_NAMES) if results else "-"
    print(f"prompt_shift {out.policy_stage_name(stage, args.n_unlabelled)}: {time.perf_counter() - started:.0f} s, "
          f"{len(results)} seeds; return (mean over seeds) {means}")


if __name__ == "__main__":
    main()
