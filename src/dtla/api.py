"""Any trained policy of the grid, loadable and runnable outside the pipeline.

>>> import dtla
>>> policy = dtla.load_policy("prompt_dtla", n_unlabelled=1000, seed=0)
>>> policy.reset(prompts=[demonstration])   # (T + 1, 9, 9, 3) observations of one expert episode
>>> action = policy.act(observation)        # the env's (9, 9, 3) observation -> an action id

One object for every method (``bc``, ``vpt_bc``, ``la_policy``, ``prompt_dtla``,
``prompt_dtla_paper``): ``reset`` starts a batch of episodes, ``act`` takes one observation per
episode (gymnasium's, as ``dtla/GoToDoor*-v0`` returns it) and returns one action per episode.
It is the evaluation's own code (the checkpoint loaders of the stages, :class:`MLPPolicy`,
:class:`PromptDTLAPolicy`), so it acts as the stage's evaluation did; like there, it never
receives the task. Prompt-DTLA's prompt is a demonstration's observations only: the seed's
LAM labels it with latent actions, as the stage labels its prompt files, and the policy keeps
each episode's history itself.

Each seed is a replicate with its own expert and data: :func:`evaluation_prompts` draws a
policy's prompts from its own seed's demonstrations, as its evaluation did. The models are read
from ``data/`` with the paths of ``dvc.yaml`` (:mod:`dtla.training.loading`), and the grid from
``params.yaml``: run from the repository root after ``dvc repro``.
"""

from __future__ import annotations

from typing import Sequence

import gymnasium as gym
import numpy as np
import torch

from dtla.config import Params, load_params
from dtla.data.trajectories import DataError, Trajectory
from dtla.envs import ENV_IDS, Task, all_tasks
from dtla.envs.oracle import optimal_return
from dtla.training import outputs as out
from dtla.training.action_models import TransitionSet
from dtla.training.augmentation import door_colours, target_door
from dtla.training.evaluation import assign_prompts, prompt_seed
from dtla.training.loading import decoder_latent, label, load_decoder, load_lam, load_policy_network
from dtla.training.policies import MLPPolicy
from dtla.training.prompt_dtla import PromptDTLAPolicy, Segment
from dtla.training.rollout import EpisodeSpec

METHODS = tuple(out.POLICY_STAGES)
PROMPTED = ("prompt_dtla", "prompt_dtla_paper")
# Methods that act through the action decoder of L labelled trajectories (vpt_bc's L is its IDM's).
DECODED = ("la_policy", *PROMPTED)
OBSERVATION_SHAPE = (9, 9, 3)


class PromptError(ValueError):
    """A prompt or an observation that the policy cannot take (shape, env, count)."""


def grid_points(params: Params) -> list[tuple[str, int, int | None, int]]:
    """(method, N, L, seed) of every policy the current grid trains and evaluates.

    L is vpt_bc's IDM, the LA policy's decoder (each of ``policies.n_labelled``) or Prompt-DTLA's
    (``policies.table5_n_labelled``); None for BC.
    """
    points = []
    for stage, n, l, variant in out.policy_grid(params):
        if variant != out.DEFAULT:
            continue  # the API serves the default pipeline's policies
        labelled = [l] if l is not None else [params.policies.table5_n_labelled] if stage in PROMPTED else [None]
        points += [(stage, n, each, seed) for each in labelled for seed in params.seeds]
    return points


def _stage_labelled(method: str, n_labelled: int | None) -> int | None:
    """The L in the policy's file name: vpt_bc's IDM and the LA policy's decoder (evaluation
    stage ``la_policy_eval@<L>-<N>``); Prompt-DTLA's file has none."""
    return n_labelled if method in ("vpt_bc", "la_policy") else None


def _decoder_ready(method: str, n_labelled: int | None, seed: int) -> bool:
    return method not in DECODED or out.action_model("decoder", seed, n_labelled).is_file()


def trained_policies(params: Params | None = None) -> list[tuple[str, int, int | None, int]]:
    """The grid points whose model files exist (after ``dvc repro``)."""
    params = params or load_params()
    return [(m, n, l, s) for m, n, l, s in grid_points(params)
            if out.policy_model(m, n, _stage_labelled(m, l), s).is_file() and _decoder_ready(m, l, s)]


def describe(points: Sequence[tuple[str, int, int | None, int]]) -> str:
    """``bc N=16 (seeds 0, 1); la_policy N=16 L=4 (seeds 0)``."""
    seeds: dict[tuple[str, int, int | None], list[int]] = {}
    for method, n, l, seed in points:
        seeds.setdefault((method, n, l), []).append(seed)
    return "; ".join(f"{m} N={n}{'' if l is None else f' L={l}'} (seeds {', '.join(map(str, s))})"
                     for (m, n, l), s in seeds.items())


def check_grid_point(method: str, n_unlabelled: int, n_labelled: int | None, seed: int, params: Params) -> None:
    """Refuse a (method, N, L, seed) that the grid does not train, naming the trained ones."""
    if method in METHODS and (method, n_unlabelled, n_labelled, seed) in grid_points(params):
        return
    what = f"{method} N={n_unlabelled}{'' if n_labelled is None else f' L={n_labelled}'} seed {seed}"
    if method not in METHODS:
        what = f"method {method!r} (methods: {', '.join(METHODS)})"
    trained = trained_policies(params)
    if not trained:
        raise DataError(f"no trained policy {what}, and none is trained yet: run `dvc repro`")
    raise DataError(f"no trained policy {what}; trained: {describe(trained)}")


def load_policy_model(method: str, n_unlabelled: int, n_labelled: int | None, seed: int) -> torch.nn.Module:
    """The network of one grid point's final checkpoint (``data/policies/<name>/seed_<s>.pt``)."""
    return load_policy_network(method, n_unlabelled, _stage_labelled(method, n_labelled), seed)


def observed_env(observation: np.ndarray) -> str:
    """The env whose room an observation shows (GoToDoorNew's rooms have the pink door)."""
    try:
        return Task.from_indices(door_colours(observation), target_door(observation)).env_name
    except (KeyError, ValueError):
        raise PromptError("not a GoToDoor observation: its doors and ball make no task") from None


def _batch(observations: np.ndarray, what: str) -> np.ndarray:
    observations = np.asarray(observations)
    if observations.shape[-3:] != OBSERVATION_SHAPE or observations.ndim not in (3, 4):
        raise PromptError(f"{what} must have shape (9, 9, 3) or (B, 9, 9, 3), got {observations.shape}")
    return observations.astype(np.uint8).reshape(-1, *OBSERVATION_SHAPE)


class Policy:
    """A trained policy of the grid acting on a batch of episodes (see the module docstring).

    ``reset(n_episodes)`` (BC, VPT-BC, LA policy) or ``reset(prompts=[...])`` (Prompt-DTLA: one
    demonstration's observations per episode, ``None`` for the no-prompt control) starts the
    episodes; then each step ``act(observations)`` takes one observation per episode (a
    finished episode may repeat its last one: its action is ignored) and returns their actions.
    """

    def __init__(self, method: str, n_unlabelled: int, n_labelled: int | None, seed: int,
                 model: torch.nn.Module, decoder: torch.nn.Module | None, lam=None, latent: str = "quantised") -> None:
        self.method, self.n_unlabelled, self.n_labelled, self.seed = method, n_unlabelled, n_labelled, seed
        self.model, self.decoder, self.lam, self.latent = model, decoder, lam, latent
        self.prompted = method in PROMPTED
        self._acting: MLPPolicy | PromptDTLAPolicy | None = None
        self._episodes = 0

    def __repr__(self) -> str:
        labelled = "" if self.n_labelled is None else f", n_labelled={self.n_labelled}"
        return f"Policy({self.method!r}, n_unlabelled={self.n_unlabelled}{labelled}, seed={self.seed})"

    def reset(self, n_episodes: int | None = None, prompts: Sequence[np.ndarray | None] | np.ndarray | None = None) -> None:
        """Start ``n_episodes`` episodes, or one per prompt (a (T + 1, 9, 9, 3) array is one prompt)."""
        if not self.prompted:
            if prompts is not None:
                raise PromptError(f"{self.method} takes no prompt: reset(n_episodes=...)")
            if n_episodes is None or n_episodes < 1:
                raise PromptError(f"reset needs n_episodes >= 1, got {n_episodes}")
            self._acting = MLPPolicy(self.model, self.decoder)
            self._episodes, self._prompt_envs = n_episodes, [None] * n_episodes
            return
        if prompts is None:
            raise PromptError(f"{self.method} needs prompts=[...]: one demonstration's observations "
                              "(T + 1, 9, 9, 3) per episode, None for the no-prompt control")
        if isinstance(prompts, np.ndarray) and prompts.ndim == 4:
            prompts = [prompts]
        if n_episodes is not None and n_episodes != len(prompts):
            raise PromptError(f"n_episodes = {n_episodes} but {len(prompts)} prompts: one prompt per episode")
        segments = self._label(prompts)
        self._acting = PromptDTLAPolicy(self.model, self.decoder, segments)
        self._episodes = len(segments)
        self._prompt_envs = [None if s is None else observed_env(s.observations[0]) for s in segments]
        self._acting.reset(np.arange(len(segments)))

    def _label(self, prompts: Sequence[np.ndarray | None]) -> list[Segment | None]:
        """Each prompt's observations with the LAM's latents between them (the stage's ``label``)."""
        longest = self.model.config.max_timestep
        arrays = []
        for k, prompt in enumerate(prompts):
            if prompt is None:
                arrays.append(None)
                continue
            prompt = np.asarray(prompt)
            if prompt.ndim != 4 or prompt.shape[1:] != OBSERVATION_SHAPE or not 2 <= len(prompt) <= longest:
                raise PromptError(f"prompt {k} must be a demonstration's observations, shape (T + 1, 9, 9, 3) "
                                  f"with 2 <= T + 1 <= {longest}, got {prompt.shape}")
            arrays.append(prompt.astype(np.uint8))
        given = [a for a in arrays if a is not None]
        if not given:
            return [None] * len(arrays)
        obs = torch.from_numpy(np.concatenate([a[:-1] for a in given]))
        next_obs = torch.from_numpy(np.concatenate([a[1:] for a in given]))
        latents = label(self.lam, TransitionSet(obs, next_obs, torch.zeros(len(obs), dtype=torch.long)), self.latent)[0]
        offsets = np.cumsum([0] + [len(a) - 1 for a in given])
        labelled = iter(Segment(a, latents[offsets[i]:offsets[i + 1]].numpy()) for i, a in enumerate(given))
        return [None if a is None else next(labelled) for a in arrays]

    def act(self, observations: np.ndarray) -> np.ndarray | int:
        """(B, 9, 9, 3) observations, one per episode of ``reset`` -> (B,) actions; (9, 9, 3) -> one action."""
        if self._acting is None:
            raise PromptError("call reset(...) before act(...)")
        single = np.asarray(observations).ndim == 3
        batch = _batch(observations, "observations")
        if len(batch) != self._episodes:
            raise PromptError(f"{len(batch)} observations for {self._episodes} episodes: one per episode of reset")
        if self.prompted:
            if self._acting.timestep >= self.model.config.max_timestep:
                raise PromptError(f"episodes last at most {self.model.config.max_timestep - 1} steps: call reset()")
            if self._acting.timestep == 0:
                for k, env in enumerate(self._prompt_envs):
                    if env is not None and observed_env(batch[k]) != env:
                        raise PromptError(f"prompt {k} is a {env} demonstration, but episode {k} is in "
                                          f"{observed_env(batch[k])}: prompt with a demonstration of the same env")
        actions = self._acting.act(batch)
        return int(actions[0]) if single else actions


def load_policy(method: str, n_unlabelled: int, n_labelled: int | None = None, seed: int = 0,
                device: str = "cpu", params: Params | None = None) -> Policy:
    """The final checkpoint of a trained policy of the grid, ready to act.

    ``method``: one of :data:`METHODS`; ``n_unlabelled``: its N; ``n_labelled``: vpt_bc's IDM or
    the decoder of the LA policy / Prompt-DTLA (default ``policies.table5_n_labelled``, Table 5's
    L; BC takes none); ``seed``: the training seed. An unknown combination, or one not trained
    yet, raises :class:`DataError` naming the trained ones; a missing or truncated model file
    the stages' one-line :class:`DataError`.
    """
    params = params or load_params()
    if n_labelled is None and method in (*DECODED, "vpt_bc"):
        n_labelled = params.policies.table5_n_labelled
    check_grid_point(method, n_unlabelled, n_labelled, seed, params)
    return open_policy(method, n_unlabelled, n_labelled, seed, device)


def open_policy(method: str, n_unlabelled: int, n_labelled: int | None, seed: int, device: str = "cpu",
                latent: str | None = None) -> Policy:
    """:func:`load_policy` without the grid check (for a stage, which checks its own params).

    ``latent``: the kind of latent that labels Prompt-DTLA's prompts (``decoder.latent``);
    by default the one the decoder was trained on (its checkpoint's config).
    """
    model = load_policy_model(method, n_unlabelled, n_labelled, seed).to(device)
    decoder = load_decoder(seed, n_labelled) if method in DECODED else None
    lam = load_lam(seed) if method in PROMPTED else None
    if method in PROMPTED and latent is None:
        latent = decoder_latent(seed, n_labelled)
    return Policy(method, n_unlabelled, n_labelled, seed, model, decoder, lam, latent or "quantised")


def evaluation_prompts(seed: int, env: str, specs: Sequence[EpisodeSpec], params: Params | None = None) -> list[np.ndarray]:
    """One prompt per episode as the evaluation draws it: a demonstration of the episode's task by
    seed ``seed``'s own expert (``data/dataset/seed_<s>/prompts_<env>.npz``), the replicate the
    policy of that seed was trained and evaluated in, never one that starts at the episode's start
    (:func:`dtla.training.evaluation.away_from_start`). A task without one (a training task: the
    file holds the held-out tasks only) raises :class:`PromptError`."""
    params = params or load_params()
    store = out.prompt_store(env, seed)
    try:
        chosen = assign_prompts(env, specs, list(range(len(store))), store, prompt_seed(params, seed))
    except ValueError as error:
        raise PromptError(f"{error}: the prompt file holds the held-out tasks only; give a prompt") from None
    return [store.trajectory(k).observations for k in chosen]


def play_episodes(policy: Policy, specs: Sequence[EpisodeSpec], prompts: Sequence[np.ndarray | None] | None = None,
                  max_steps: int = 30, render: bool = False) -> tuple[list[Trajectory], list[list[np.ndarray]]]:
    """Run ``policy`` on one gymnasium env per spec, all episodes stepped together (as the
    evaluation's batched rollouts: a finished episode keeps its last observation).

    The task goes to the env's reset and to the oracle's optimum only; the policy sees the
    observations. Returns each episode as a :class:`Trajectory` (the oracle's optimal return
    from its start included) and, with ``render``, its RGB frames.
    """
    envs = [gym.make(ENV_IDS[spec.task.env_name], max_steps=max_steps, disable_env_checker=True,
                     render_mode="rgb_array" if render else None) for spec in specs]
    if policy.prompted:
        policy.reset(prompts=[None] * len(specs) if prompts is None else prompts)
    else:
        policy.reset(n_episodes=len(specs), prompts=prompts)
    current = np.stack([env.reset(seed=spec.reset_seed, options={"task": spec.task})[0]
                        for env, spec in zip(envs, specs)])  # (B, 9, 9, 3)
    observations = [[obs.copy()] for obs in current]  # ``current`` changes in place below
    frames = [[env.render()] if render else [] for env in envs]
    actions: list[list[int]] = [[] for _ in specs]
    rewards: list[list[float]] = [[] for _ in specs]
    active = np.ones(len(specs), dtype=bool)
    for _ in range(max_steps):
        chosen = policy.act(current.copy())
        for i in np.flatnonzero(active):
            obs, reward, terminated, truncated, _ = envs[i].step(int(chosen[i]))
            current[i] = obs
            observations[i].append(obs)
            actions[i].append(int(chosen[i]))
            rewards[i].append(float(reward))
            if render:
                frames[i].append(envs[i].render())
            active[i] = not (terminated or truncated)
        if not active.any():
            break
    for env in envs:
        env.close()
    episodes = [
        Trajectory(observations=np.stack(observations[i]), actions=np.array(actions[i], dtype=np.int8),
                   rewards=np.array(rewards[i], dtype=np.float32), door_colours=spec.task.colour_indices(),
                   target_door=spec.task.target_door, task_index=all_tasks(spec.task.env_name).index(spec.task),
                   optimal_return=optimal_return(observations[i][0], spec.task.target_door, max_steps),
                   reset_seed=spec.reset_seed)
        for i, spec in enumerate(specs)
    ]
    return episodes, frames
