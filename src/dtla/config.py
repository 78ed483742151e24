"""Typed, validated params: the only reader of ``params.yaml``.

Every stage calls :func:`load_params` first, which validates the *whole* file, so a bad
value anywhere stops the first stage that runs, before any work.
Each section is a pydantic model with ``extra="forbid"`` and strict types: an unknown key,
a wrong type or an out-of-range value raises :class:`ParamsError`, whose one-line message
names the key, the value and what is allowed.

The roots of the DVC outputs live here too (:class:`Paths`); each stage's files are named in
:mod:`dtla.training.outputs`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, PlainValidator, ValidationError, model_validator

# GoToDoorRandom's task count: 6*5*4*3 door colourings x 4 target doors (paper A.3).
N_RANDOM_TASKS = 1440
# GoToDoorNew: 4 positions of the pink target door x 6*5*4 colourings of the other three.
N_NEW_TASKS = 480


class ParamsError(ValueError):
    """A params value is missing, unknown, of the wrong type or out of range."""


class Section(BaseModel):
    """Base of every params section: unknown keys and loose types are errors."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


PositiveInt = Annotated[int, Field(ge=1)]
Seed = Annotated[int, Field(ge=0, le=2**31 - 1)]
LearningRate = Annotated[float, Field(gt=0.0, le=1.0)]
Fraction = Annotated[float, Field(ge=0.0, le=1.0)]
MAX_WORKERS = 64


def _workers(value: object) -> int | str:
    """A ``num_workers`` value: ``auto`` or an int in 1..MAX_WORKERS (not a bool, not a string of digits)."""
    if value == "auto" or (type(value) is int and 1 <= value <= MAX_WORKERS):
        return value
    raise ValueError(f"allowed: auto (the machine's choice, dtla.training.parallel.resolve_workers) "
                     f"or an integer in 1..{MAX_WORKERS}")


# Processes that train a stage's seeds side by side: a count, or "auto" (resolved per stage from
# its number of seeds and the machine's cores: dtla.training.parallel.resolve_workers).
Workers = Annotated[int | Literal["auto"], PlainValidator(_workers)]


def replicate_seed(base: int, seed: int) -> int:
    """The seed that replicate ``seed`` (one of ``seeds``) gives a stage whose own seed is ``base``
    (``expert.seed``, ``dataset.seed``): a 31-bit draw of ``numpy.random.SeedSequence([base, seed])``.

    Not ``base + seed``: with that, ``expert.seed: 1`` would hand seeds 0 and 1 the experts that
    seeds 1 and 2 had under ``expert.seed: 0``, so a change of the base would redraw one expert of
    three. SeedSequence's streams of distinct ``[base, seed]`` pairs are independent.
    """
    return int(np.random.SeedSequence([base, seed]).generate_state(1)[0] >> 1)


class EnvConfig(Section):
    """The GoToDoor tasks (paper A.3), the split of tasks into training and held-out, and of each
    env's evaluation tasks into validation and test tasks."""

    max_steps: Annotated[int, Field(ge=1, le=1000)] = 30
    # Paper A.2 evaluates "on a holdout set of tasks separate from the training data".
    heldout_tasks: Annotated[int, Field(ge=1, le=N_RANDOM_TASKS - 1)] = 190
    split_seed: Seed = 0
    # Each env's evaluation tasks (GoToDoorRandom's held-out ones, GoToDoorNew's dataset.new_tasks)
    # split once more, seeded: this share of them (validation_count) are validation tasks, which
    # choose the best checkpoint and every recipe; the rest are test tasks, which every reported
    # score and claim reads (dtla.training.evaluation.validation_tasks / test_tasks).
    validation_fraction: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.25
    validation_seed: Seed = 0


def validation_count(n_tasks: int, fraction: float) -> int:
    """How many of an env's ``n_tasks`` evaluation tasks are validation tasks: ``fraction`` of
    them, rounded half up (190 x 0.25 -> 48, 480 x 0.25 -> 120)."""
    return int(np.floor(n_tasks * fraction + 0.5))


class ExpertConfig(Section):
    """Goal-conditioned PPO oracle (paper section 4), CleanRL-style hyperparameters; one expert per
    seed of ``seeds``, trained with :func:`replicate_seed` (``seed``, that seed)."""

    seed: Seed = 0
    total_env_steps: PositiveInt = 500_000
    num_envs: Annotated[int, Field(ge=1, le=256)] = 32
    rollout_steps: PositiveInt = 64
    update_epochs: PositiveInt = 4
    minibatches: PositiveInt = 4
    learning_rate: LearningRate = 2.5e-3
    anneal_learning_rate: bool = True
    gamma: Annotated[float, Field(gt=0.0, le=1.0)] = 0.99
    gae_lambda: Annotated[float, Field(ge=0.0, le=1.0)] = 0.95
    clip_coef: Annotated[float, Field(gt=0.0, le=1.0)] = 0.2
    # The authors' oracle's coefficient: at CleanRL's 0.01 the greedy policy stops changing after
    # ~200k of the 500k steps, mistakes and all (docs/deviations.md, scripts/pilot_expert.py).
    entropy_coef: Annotated[float, Field(ge=0.0)] = 0.05
    value_coef: Annotated[float, Field(ge=0.0)] = 0.5
    max_grad_norm: Annotated[float, Field(gt=0.0)] = 0.5
    hidden_sizes: Annotated[list[PositiveInt], Field(min_length=1)] = [64, 64]
    # At least 200 greedy episodes per environment on held-out tasks, for every seed's expert.
    eval_episodes: PositiveInt = 200
    # The bar each seed's expert must clear on both envs (success rate, and mean return over the
    # BFS oracle's): below it the stage stops before any model or data is written, since every
    # dataset, prompt and policy of that seed would inherit the expert's mistakes.
    min_success_rate: Fraction = 0.99
    min_fraction_of_optimal: Fraction = 0.97
    # A seed whose expert misses the bar trains again from a PPO seed of its own, up to this many
    # runs in all (stages/expert.py: attempt_seed). A safety net: at entropy_coef 0.05 seeds 0-9's
    # first runs cleared the bar (docs/deviations.md); even at 0.01's rate (10 of 25 runs) a seed
    # would miss ten times in a row with probability 0.6%.
    max_attempts: Annotated[int, Field(ge=1, le=20)] = 10
    # The seeds' experts train side by side in this many processes (one thread each).
    num_workers: Workers = "auto"

    @model_validator(mode="after")
    def _minibatch_divides_batch(self) -> ExpertConfig:
        batch = self.num_envs * self.rollout_steps
        if batch % self.minibatches:
            raise ValueError(
                f"expert.minibatches = {self.minibatches} must divide "
                f"num_envs * rollout_steps = {batch}"
            )
        return self


class DatasetConfig(Section):
    """The 10k expert trajectories (paper section 4), grouped by task; one dataset per seed of
    ``seeds``, rolled out by that seed's expert with :func:`replicate_seed` (``seed``, that seed)."""

    seed: Seed = 0
    n_trajectories: PositiveInt = 10_000
    # Prompt-DTLA stitches K = 2 trajectories of one task (Table 2), so >= 2.
    trajectories_per_task: Annotated[int, Field(ge=2)] = 8
    # One-shot prompts for every held-out task of both environments.
    prompts_per_task: PositiveInt = 4
    new_tasks: Annotated[int, Field(ge=1, le=N_NEW_TASKS)] = 480
    rollout_batch: Annotated[int, Field(ge=1, le=4096)] = 256


class EncoderConfig(Section):
    """The image encoder / decoder of paper Table 2 (shared by the LAM and the VPT IDM)."""

    channels: Annotated[list[PositiveInt], Field(min_length=1, max_length=4)] = [16, 32, 32, 64]
    kernel_sizes: Annotated[list[Annotated[int, Field(ge=1, le=3)]], Field(min_length=1, max_length=4)] = [3, 3, 2, 2]

    @model_validator(mode="after")
    def _fits_9x9(self) -> EncoderConfig:
        if len(self.channels) != len(self.kernel_sizes):
            raise ValueError(
                f"channels {self.channels} and kernel_sizes {self.kernel_sizes} must have the same length"
            )
        if sum(k - 1 for k in self.kernel_sizes) > 8:
            raise ValueError(f"kernel_sizes {self.kernel_sizes} shrink a 9x9 grid below 1x1")
        return self


class LAMConfig(Section):
    """The latent action model: IDM f(z | o_t, o_t+1) and FDM g(o_t+1 | o_t, z) (paper section 3, Table 2)."""

    encoder: EncoderConfig = EncoderConfig()
    embedding_dim: PositiveInt = 256
    hidden_sizes: Annotated[list[PositiveInt], Field(min_length=1)] = [128, 128]
    num_codes: Annotated[int, Field(ge=1, le=4096)] = 60
    code_dim: Annotated[int, Field(ge=1, le=1024)] = 64
    beta: Annotated[float, Field(ge=0.0)] = 0.05
    commitment_weight: Annotated[float, Field(ge=0.0)] = 1.0
    ema_decay: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.999
    # The IDM's view of a transition: "difference" o_t+1 - o_t (the authors' code) or "pair".
    idm_input: Literal["difference", "pair"] = "difference"
    # See each transition in the agent's frame, centre the change, pool the bottleneck over
    # the grid: a latent cannot say where the agent is or which way it faces (docs/deviations.md).
    invariant_idm: bool = True
    learning_rate: LearningRate = 3.0e-4
    warmup_steps: Annotated[int, Field(ge=0)] = 100
    train_steps: PositiveInt = 400
    batch_size: Annotated[int, Field(ge=2, le=8192)] = 128
    max_grad_norm: Annotated[float, Field(gt=0.0)] = 2.0
    log_every: PositiveInt = 20
    # The seeds' LAMs train side by side in this many processes (one thread each).
    num_workers: Workers = "auto"


class LabelledConfig(Section):
    """The few action-labelled trajectories of Table 1, and the training rule that the action
    decoder and the VPT IDM share (same split, same checkpoint choice: never a handicap)."""

    n_trajectories: Annotated[list[PositiveInt], Field(min_length=1)] = [10, 15, 20, 50, 75]
    # Of the n labelled trajectories, this share (at least one) is held out for validation.
    validation_fraction: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.2
    max_steps: PositiveInt = 600
    eval_every: PositiveInt = 50
    patience: PositiveInt = 4
    batch_size: Annotated[int, Field(ge=1, le=8192)] = 128
    # The seeds of one labelled size train side by side in this many processes.
    num_workers: Workers = "auto"

    @model_validator(mode="after")
    def _distinct_sizes(self) -> LabelledConfig:
        if any(n < 2 for n in self.n_trajectories):
            raise ValueError(
                f"n_trajectories = {self.n_trajectories}: each needs >= 2 (one to train, one to validate)"
            )
        if len(set(self.n_trajectories)) != len(self.n_trajectories):
            raise ValueError(f"n_trajectories = {self.n_trajectories} must not repeat a value")
        return self


class DecoderConfig(Section):
    """The action decoder p(a | z) (paper Table 2): an MLP on the LAM's latent."""

    hidden_sizes: Annotated[list[PositiveInt], Field(min_length=1)] = [128, 128]
    learning_rate: LearningRate = 3.0e-4
    # "quantised": the code z_t of Algorithm 1; "continuous": the latent before quantisation.
    latent: Literal["quantised", "continuous"] = "quantised"


class IDMConfig(Section):
    """The VPT inverse dynamics model (Baker et al. 2022): the LAM's IDM network, trained on labels."""

    encoder: EncoderConfig = EncoderConfig()
    embedding_dim: PositiveInt = 256
    hidden_sizes: Annotated[list[PositiveInt], Field(min_length=1)] = [128, 128]
    idm_input: Literal["difference", "pair"] = "difference"
    invariant_idm: bool = True
    learning_rate: LearningRate = 3.0e-4


class PoliciesConfig(Section):
    """What every policy of Tables 3-5 shares: the data subsets and the evaluation protocol (paper A.2)."""

    # N: unlabelled trajectories each policy learns from (Tables 3-5, Figure 2).
    n_unlabelled: Annotated[list[Annotated[int, Field(ge=2)]], Field(min_length=1)] = [50, 100, 500, 1000]
    # L: labelled trajectories of the VPT IDM / action decoder a policy uses (Tables 3-4);
    # each must be one of labelled.n_trajectories (those stages exist).
    n_labelled: Annotated[list[PositiveInt], Field(min_length=1)] = [10, 20]
    # The L of Table 5 and of Prompt-DTLA's decoder (paper: 20).
    table5_n_labelled: PositiveInt = 20
    # A subset of N trajectories spreads over as many tasks as it can, with at least this
    # many trajectories per task (Prompt-DTLA stitches K = 2 of one task; docs/deviations.md).
    min_trajectories_per_task: Annotated[int, Field(ge=1, le=8)] = 2
    # Paper A.2: 20 evaluations spread over training, 50 rollouts each, on held-out tasks.
    eval_checkpoints: Annotated[int, Field(ge=1, le=1000)] = 20
    eval_episodes: Annotated[int, Field(ge=2, le=100_000)] = 50
    # The final checkpoint is also scored on this many episodes per env (unbiased, quoted).
    final_eval_episodes: Annotated[int, Field(ge=2, le=100_000)] = 500
    eval_seed: Seed = 0
    # Seeds of one grid point train side by side in this many processes.
    num_workers: Workers = "auto"
    # The N whose Prompt-DTLA the rollout figure shows (one of n_unlabelled).
    figure_n_unlabelled: Annotated[int, Field(ge=2)] = 1000


class AugmentationConfig(Section):
    """Symmetries of GoToDoor that keep a (sequence of) observation(s) meaningful (docs/deviations.md).

    ``colour_permutation``: the six training colours shuffled consistently over the doors and
    the ball (the target door unchanged); ``rotation``: the room turned by a random multiple
    of 90 degrees (the doors map onto doors, actions are egocentric). One draw per sample,
    applied to every observation of it (a whole stitched sequence for Prompt-DTLA).
    """

    colour_permutation: bool = True
    rotation: bool = True


class TrainingBudget(Section):
    """Gradient updates for a subset of N trajectories: ``steps_per_trajectory * N``, clipped to
    [``min_train_steps``, ``train_steps``] (small subsets are memorised early; paper: one count)."""

    train_steps: PositiveInt = 6000
    min_train_steps: PositiveInt = 1500
    steps_per_trajectory: Annotated[float, Field(gt=0.0)] = 6.0

    @model_validator(mode="after")
    def _min_below_max(self) -> TrainingBudget:
        if self.min_train_steps > self.train_steps:
            raise ValueError(f"min_train_steps = {self.min_train_steps} must be <= train_steps = {self.train_steps}")
        return self

    def steps_for(self, n_unlabelled: int) -> int:
        """Gradient updates for a subset of ``n_unlabelled`` trajectories."""
        return int(min(self.train_steps, max(self.min_train_steps, round(self.steps_per_trajectory * n_unlabelled))))


class PolicyMLPConfig(TrainingBudget):
    """The MLP of BC, VPT-BC and the LA policy: one recipe for all three (paper Table 5 baselines)."""

    hidden_sizes: Annotated[list[PositiveInt], Field(min_length=1)] = [128, 128]
    dropout: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.0
    learning_rate: LearningRate = 3.0e-3
    weight_decay: Annotated[float, Field(ge=0.0, le=10.0)] = 0.05
    batch_size: Annotated[int, Field(ge=1, le=8192)] = 128
    augmentation: AugmentationConfig = AugmentationConfig()


class PromptDTLAConfig(TrainingBudget):
    """Prompt-DTLA's causal transformer over K stitched trajectories (paper section 3, Table 2)."""

    stitched_trajectories: Annotated[int, Field(ge=2, le=8)] = 2   # K
    n_layers: Annotated[int, Field(ge=1, le=48)] = 1
    n_heads: Annotated[int, Field(ge=1, le=64)] = 4    # Table 2's 3 does not divide 128
    embedding_dim: Annotated[int, Field(ge=8, le=4096)] = 128
    feedforward_dim: PositiveInt = 128
    dropout: Annotated[float, Field(ge=0.0, lt=1.0)] = 0.1
    learning_rate: LearningRate = 3.0e-4
    weight_decay: Annotated[float, Field(ge=0.0, le=10.0)] = 0.0
    batch_size: Annotated[int, Field(ge=1, le=8192)] = 128
    augmentation: AugmentationConfig = AugmentationConfig()
    # Stitch trajectories of any tasks with the same target door, recoloured into one room
    # (the colour symmetry: docs/deviations.md); false: only trajectories of one task.
    stitch_across_tasks: bool = True
    # Matrix products of training in bf16 under torch.autocast (fp32 weights, optimiser,
    # attention and loss; evaluation in fp32): 6x faster products where the CPU has AMX or
    # AVX512-BF16, 25x slower where it has neither (docs/performance.md). "auto": bf16
    # where the device computes it natively (resolve_bf16_autocast), else fp32; false: fp32 throughout.
    bf16_autocast: Literal["auto"] | bool = "auto"
    # N of Prompt-DTLA's stages: every N of policies.n_unlabelled (Table 5 compares it with the
    # baselines there) and beyond (the paper's Figure 2 goes to all 10,000 trajectories).
    n_unlabelled: Annotated[list[Annotated[int, Field(ge=2)]], Field(min_length=1)] = [50, 100, 500, 1000, 10000]
    # The paper's recipe, the row beside ours: Table 2's learning rate, no augmentation, at these N.
    paper_recipe_n_unlabelled: list[Annotated[int, Field(ge=2)]] = [1000]
    paper_recipe_learning_rate: LearningRate = 3.0e-4
    # The turned recipe, at these N: ours, with each stitched trajectory turned by its own 1-3
    # quarter turns with this probability (the trajectories share the target's colour, not its
    # position: a model must read the task from the prompt), reached linearly over this fraction
    # of the updates (a curriculum from same-room pairs; 0: none). docs/deviations.md.
    turned_recipe_n_unlabelled: Annotated[list[Annotated[int, Field(ge=2)]], Field(min_length=1)] = [1000]
    turned_recipe_turn_probability: Annotated[float, Field(gt=0.0, le=1.0)] = 1.0
    turned_recipe_curriculum_fraction: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    # The weight of an auxiliary target of the turned recipe: at every token, which door of its
    # room is the target (read from the ball's colour), by a 4-way head; 0: no head.
    turned_recipe_door_weight: Annotated[float, Field(ge=0.0, le=100.0)] = 0.0

    @model_validator(mode="after")
    def _heads_divide_width(self) -> PromptDTLAConfig:
        if self.embedding_dim % self.n_heads:
            raise ValueError(
                f"prompt_dtla.n_heads = {self.n_heads} must divide prompt_dtla.embedding_dim = {self.embedding_dim}"
            )
        return self


# The reading recipe's leave-one-out variants: each name is the full recipe with one lever off
# (stage ``prompt_dtla_reading_<name>``): ``ball`` (i) the ball always shown, ``door_pairs`` (ii)
# today's stitching (one target door), ``full_loss`` (iii) the loss on every stitched trajectory,
# ``no_colour_head`` (iv) no auxiliary head, ``return_selection`` (v) the best checkpoint by return alone.
READING_VARIANTS = ("ball", "door_pairs", "full_loss", "no_colour_head", "return_selection")


class PromptDTLAReadingConfig(Section):
    """The reading recipe (stages ``prompt_dtla_reading`` and ``prompt_dtla_reading_<variant>``):
    ours (``prompt_dtla``), with five levers that leave the prompt as the only cue that names the
    target (docs/deviations.md, "Does it read its prompt?")."""

    # N of the full recipe and of every leave-one-out variant (each one of prompt_dtla.n_unlabelled's range).
    n_unlabelled: Annotated[list[Annotated[int, Field(ge=2)]], Field(min_length=1)] = [1000]
    # (i) The share of training sequences whose prompted (last) trajectory shows no ball: the ball
    # is removed from its stored frames (a static cell: the LAM's latents are unchanged).
    hidden_ball_share: Annotated[float, Field(ge=0.0, le=1.0)] = 0.5
    # (i') The share of sequences whose prompted trajectory shows its ball in the colour of another
    # door of its room (drawn apart from the hidden ones): a ball that disagrees with the prompt.
    conflicting_ball_share: Annotated[float, Field(ge=0.0, le=1.0)] = 0.0
    # (ii) Each prompt a trajectory of another room with the target's colour at another door,
    # recoloured so that only the target's colour is shared; false: ours (one target door).
    colour_pairs: bool = True
    # (iii) The latent loss on the last (prompted) trajectory of each sequence only.
    prompted_loss: bool = True
    # (iv) An auxiliary head on the prompt's last token predicts the prompt's target colour (its weight; 0: off).
    colour_head_weight: Annotated[float, Field(ge=0.0, le=100.0)] = 0.5
    # (v) The best checkpoint by the return plus this weight times the share of cue-conflict
    # episodes (the selection episodes, prompted from another room) that go to the prompt's colour; 0: return only.
    selection_conflict_weight: Annotated[float, Field(ge=0.0, le=100.0)] = 1.0
    # AdamW weight decay (Singh et al. 2023: L2 regularisation keeps in-context learning).
    weight_decay: Annotated[float, Field(ge=0.0, le=10.0)] = 0.05
    # Its own learning rate, in place of prompt_dtla.learning_rate: the rate its pilot ran at
    # (docs/deviations.md, "Does it read its prompt?").
    learning_rate: Annotated[float, Field(gt=0.0, le=1.0)] = 2.0e-3
    # The study's leave-one-out variants, each a stage beside the full recipe.
    leave_one_out: list[Literal[READING_VARIANTS]] = ["ball", "door_pairs", "full_loss"]  # type: ignore[valid-type]

    @model_validator(mode="after")
    def _distinct_variants(self) -> PromptDTLAReadingConfig:
        if len(set(self.leave_one_out)) != len(self.leave_one_out):
            raise ValueError(f"prompt_dtla_reading.leave_one_out = {self.leave_one_out} must not repeat a variant; allowed: each of "
                             f"{', '.join(READING_VARIANTS)} at most once")
        if self.hidden_ball_share + self.conflicting_ball_share > 1:
            raise ValueError(f"prompt_dtla_reading.hidden_ball_share + conflicting_ball_share = "
                             f"{self.hidden_ball_share} + {self.conflicting_ball_share} exceeds 1 (a sequence is "
                             f"one or the other); allowed: a sum in 0..1")
        if len(set(self.n_unlabelled)) != len(self.n_unlabelled):
            raise ValueError(f"prompt_dtla_reading.n_unlabelled = {self.n_unlabelled} must not repeat a value")
        return self

    def levers(self, variant: str | None = None) -> PromptDTLAReadingConfig:
        """The recipe of one study model: the full recipe (``variant`` None) or it with one lever off.
        Every lever is read either way, so that the full recipe and each variant track the same keys."""
        levers = {name: getattr(self, name) for name in ("hidden_ball_share", "conflicting_ball_share",
                                                         "colour_pairs", "prompted_loss",
                                                         "colour_head_weight", "selection_conflict_weight",
                                                         "weight_decay")}
        if variant is None:
            return self.model_copy(update=levers)
        off = {"ball": {"hidden_ball_share": 0.0, "conflicting_ball_share": 0.0}, "door_pairs": {"colour_pairs": False},
               "full_loss": {"prompted_loss": False}, "no_colour_head": {"colour_head_weight": 0.0},
               "return_selection": {"selection_conflict_weight": 0.0}}
        if variant not in off:
            raise ValueError(f"unknown reading variant {variant!r}; allowed: {', '.join(READING_VARIANTS)}")
        return self.model_copy(update={**levers, **off[variant]})


class NoPriorConfig(Section):
    """The pipeline without the egocentric prior, beside the default (Table 1's latent-action-space
    study, Tables 3-5's rows without the prior; docs/deviations.md). Its LAMs are ``lam`` with
    ``invariant_idm: false`` (the IDM sees the whole frame, flatten head: LAPO's network) at each K
    here; its VPT IDM is ``idm`` with ``invariant_idm: false`` (the same network)."""

    # K of the vanilla LAMs: 60 (LAPO's and the paper's), 6 = |A| (Genie's choice, paper section 2).
    # At least one: the report reads their folder (reports/metrics/lam_no_prior).
    lam_num_codes: Annotated[list[Annotated[int, Field(ge=1, le=4096)]], Field(min_length=1)] = [60, 6]
    # The vanilla LAMs under the LA policy and Prompt-DTLA (each one of lam_num_codes).
    policy_num_codes: list[Annotated[int, Field(ge=1, le=4096)]] = [60]
    # N of the no-prior Prompt-DTLA rows, both recipes (Table 5's 2 x 2 at N = 1,000).
    prompt_dtla_n_unlabelled: list[Annotated[int, Field(ge=2)]] = [1000]


class PromptShiftConfig(Section):
    """Prompt-DTLA's prompts under distribution shift (stage ``prompt_shift``; docs/deviations.md, distribution
    shift): conditions (a) same room, (b) another room with the target's colour on the same wall,
    (c) on another wall, (d) the episode's own task turned, (e) a prompt whose target colour names
    another door than the ball, and no prompt, scored on the trained models."""

    # Episodes per env and condition, the same start states for every model, seed and condition.
    episodes: Annotated[int, Field(ge=1, le=100_000)] = 500
    seed: Seed = 0
    # N of the default recipe's models scored (each one of prompt_dtla.n_unlabelled); the paper's
    # and the turned recipe are scored at each of their own N.
    prompt_dtla_n_unlabelled: Annotated[list[Annotated[int, Field(ge=2)]], Field(min_length=1)] = [1000, 10000]


class ClaimsConfig(Section):
    """Where and how the report decides its claims.

    Where: more replicates in the claims' cells: the seeds here, each a full replicate as every seed
    of ``seeds`` is (its own expert, dataset, LAM, ...; the seeds of ``config.replicate_seed``), in
    every cell of Tables 1, 3 and 4 (the stages that train them train both lists side by side, with
    the expert, dataset, control prompts and LAMs under them) and in Prompt-DTLA's cells at each N
    here, our recipe (the stages ``prompt_dtla_claims@N``). Every other Prompt-DTLA cell stays over
    ``seeds``. An empty list trains ``seeds`` alone everywhere (a quick look: README). docs/pipeline.md.

    How: the verdict's statistics (src/dtla/report/statistics.py, docs/statistics.md):
    the family-wise error rate, the power and cap of the seeds-needed calculation, and each claim
    family's smallest difference that matters, fixed before the results are seen."""

    # Disjoint from seeds: a seed is one replicate, trained once.
    # Ten replicates in those cells with seeds, the number Colas et al. (2018)'s pilot estimate
    # asks for (docs/statistics.md); their cost on a 2-core CPU: docs/performance.md.
    seeds: list[Seed] = [3, 4, 5, 6, 7, 8, 9]
    # The N of Prompt-DTLA's claim cells: the smallest and largest N of policies.n_unlabelled,
    # where the claims compare methods and their scaling (src/dtla/report/families.py).
    n_unlabelled: list[Annotated[int, Field(ge=2)]] = [50, 1000]
    # The N of prompt_dtla whose distribution-shift scores (stage prompt_shift) the claim seeds join.
    prompt_shift_n_unlabelled: list[Annotated[int, Field(ge=2)]] = [1000]
    # Family-wise error rate of the verdicts within one claim family of k settings: each one-sided
    # test at alpha / (2 k) (Bonferroni), so that any wrong verdict in the family has probability at
    # most alpha and a verdict is where the 1 - alpha / k interval shown lies (docs/statistics.md).
    alpha: Annotated[float, Field(gt=0.0, lt=0.5)] = 0.05
    # The power at which "seeds needed" would resolve an open setting (80%: Colas et al. 2018).
    power: Annotated[float, Field(gt=0.0, lt=1.0)] = 0.8
    # Above this many seeds per arm, "seeds needed" says "> max_seeds_needed".
    max_seeds_needed: Annotated[int, Field(ge=2, le=10_000)] = 50
    # Margins (the smallest difference that matters), each in its quantity's units:
    # decoding accuracy (Table 1): 0.03 of the held-out actions, ~1 action of a 30-step episode.
    margin_accuracy: Annotated[float, Field(gt=0.0, le=1.0)] = 0.03
    # a return (Tables 3-5 differences and gains, the prompt controls): 0.05 of the return,
    # about the paper's own standard errors in Table 5 (0.01-0.05).
    margin_return: Annotated[float, Field(gt=0.0, le=1.0)] = 0.05
    # Prompt-DTLA - 1.4 x a baseline (Insight #2), in return units like the other policy claims.
    margin_ratio_contrast: Annotated[float, Field(gt=0.0, le=1.0)] = 0.05
    # a shift condition's return against (a) or no prompt, and the turned recipe against ours.
    margin_shift_return: Annotated[float, Field(gt=0.0, le=1.0)] = 0.05
    # a share of episodes (cue conflict: which door is reached first): 0.05, 25 of 500 episodes.
    margin_share: Annotated[float, Field(gt=0.0, le=1.0)] = 0.05


class Params(Section):
    """The whole of ``params.yaml``."""

    seeds: Annotated[list[Seed], Field(min_length=1)] = [0, 1, 2]
    device: Literal["auto", "cpu", "cuda"] = "auto"
    env: EnvConfig = EnvConfig()
    expert: ExpertConfig = ExpertConfig()
    dataset: DatasetConfig = DatasetConfig()
    lam: LAMConfig = LAMConfig()
    labelled: LabelledConfig = LabelledConfig()
    decoder: DecoderConfig = DecoderConfig()
    idm: IDMConfig = IDMConfig()
    policies: PoliciesConfig = PoliciesConfig()
    policy_mlp: PolicyMLPConfig = PolicyMLPConfig()
    prompt_dtla: PromptDTLAConfig = PromptDTLAConfig()
    no_prior: NoPriorConfig = NoPriorConfig()
    prompt_shift: PromptShiftConfig = PromptShiftConfig()
    claims: ClaimsConfig = ClaimsConfig()
    prompt_dtla_reading: PromptDTLAReadingConfig = PromptDTLAReadingConfig()

    @model_validator(mode="after")
    def _dataset_fits_training_tasks(self) -> Params:
        ds = self.dataset
        if ds.n_trajectories % ds.trajectories_per_task:
            raise ValueError(
                f"dataset.n_trajectories = {ds.n_trajectories} must be a multiple of "
                f"dataset.trajectories_per_task = {ds.trajectories_per_task}"
            )
        needed = ds.n_trajectories // ds.trajectories_per_task
        available = N_RANDOM_TASKS - self.env.heldout_tasks
        if needed > available:
            raise ValueError(
                f"dataset.n_trajectories / dataset.trajectories_per_task = {needed} tasks, "
                f"but only {available} training tasks exist (1440 - env.heldout_tasks); "
                f"allowed: n_trajectories <= {available * ds.trajectories_per_task}"
            )
        largest = max(self.labelled.n_trajectories)
        if largest > ds.n_trajectories:
            raise ValueError(
                f"labelled.n_trajectories = {self.labelled.n_trajectories} asks for {largest} labelled "
                f"trajectories, but the dataset holds dataset.n_trajectories = {ds.n_trajectories}; "
                f"allowed: each value in 2..{ds.n_trajectories}"
            )
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds = {self.seeds} must not repeat a seed")
        pol = self.policies
        for name, values in (("policies.n_unlabelled", pol.n_unlabelled),
                             ("prompt_dtla.n_unlabelled", self.prompt_dtla.n_unlabelled),
                             ("prompt_dtla.paper_recipe_n_unlabelled", self.prompt_dtla.paper_recipe_n_unlabelled),
                             ("prompt_dtla.turned_recipe_n_unlabelled", self.prompt_dtla.turned_recipe_n_unlabelled),
                             ("prompt_shift.prompt_dtla_n_unlabelled", self.prompt_shift.prompt_dtla_n_unlabelled),
                             ("no_prior.prompt_dtla_n_unlabelled", self.no_prior.prompt_dtla_n_unlabelled)):
            if len(set(values)) != len(values):
                raise ValueError(f"{name} = {values} must not repeat a value")
            if max(values, default=0) > ds.n_trajectories:
                raise ValueError(
                    f"{name} = {values} asks for more than the dataset's dataset.n_trajectories = "
                    f"{ds.n_trajectories} trajectories; allowed: each value in 2..{ds.n_trajectories}"
                )
        if len(set(pol.n_labelled)) != len(pol.n_labelled):
            raise ValueError(f"policies.n_labelled = {pol.n_labelled} must not repeat a value")
        for value in [*pol.n_labelled, pol.table5_n_labelled]:
            if value not in self.labelled.n_trajectories:
                raise ValueError(
                    f"policies.n_labelled / table5_n_labelled use L = {value}, but labelled.n_trajectories = "
                    f"{self.labelled.n_trajectories} trains no decoder or IDM for it; allowed: one of those"
                )
        missing = sorted(set(pol.n_unlabelled) - set(self.prompt_dtla.n_unlabelled))
        if missing:
            raise ValueError(
                f"prompt_dtla.n_unlabelled = {self.prompt_dtla.n_unlabelled} lacks N = {missing} of "
                f"policies.n_unlabelled = {pol.n_unlabelled}, where Table 5 compares Prompt-DTLA with the "
                f"baselines; allowed: a list that holds every N of policies.n_unlabelled (and any others)"
            )
        if pol.figure_n_unlabelled not in pol.n_unlabelled:
            raise ValueError(
                f"policies.figure_n_unlabelled = {pol.figure_n_unlabelled} must be one of "
                f"policies.n_unlabelled = {pol.n_unlabelled}"
            )
        if pol.table5_n_labelled not in pol.n_labelled:
            raise ValueError(
                f"policies.table5_n_labelled = {pol.table5_n_labelled} must be one of policies.n_labelled = {pol.n_labelled}"
            )
        prior = self.no_prior
        for name, values in (("no_prior.lam_num_codes", prior.lam_num_codes),
                             ("no_prior.policy_num_codes", prior.policy_num_codes)):
            if len(set(values)) != len(values):
                raise ValueError(f"{name} = {values} must not repeat a value")
        unknown = sorted(set(prior.policy_num_codes) - set(prior.lam_num_codes))
        if unknown:
            raise ValueError(
                f"no_prior.policy_num_codes = {prior.policy_num_codes} uses K = {unknown}, but no_prior.lam_num_codes = "
                f"{prior.lam_num_codes} trains no vanilla LAM for it; allowed: values of no_prior.lam_num_codes"
            )
        k = self.prompt_dtla.stitched_trajectories
        paper_recipe = self.prompt_dtla.paper_recipe_n_unlabelled or (prior.policy_num_codes and
                                                                      prior.prompt_dtla_n_unlabelled)
        if paper_recipe and pol.min_trajectories_per_task < k:
            # The paper's recipe stitches K trajectories of one task: a subset must hold them.
            raise ValueError(
                f"policies.min_trajectories_per_task = {pol.min_trajectories_per_task} leaves tasks with fewer "
                f"than prompt_dtla.stitched_trajectories = {k} trajectories, which the paper's recipe "
                f"(prompt_dtla.paper_recipe_n_unlabelled, no_prior.prompt_dtla_n_unlabelled) stitches within "
                f"one task; allowed: min_trajectories_per_task >= {k}, or both lists empty"
            )
        return self

    @model_validator(mode="after")
    def _validation_and_test_tasks(self) -> Params:
        fraction = self.env.validation_fraction
        for name, n_tasks in (("env.heldout_tasks", self.env.heldout_tasks), ("dataset.new_tasks", self.dataset.new_tasks)):
            n_validation = validation_count(n_tasks, fraction)
            if not 1 <= n_validation <= n_tasks - 1:
                raise ValueError(
                    f"env.validation_fraction = {fraction} of {name} = {n_tasks} tasks gives {n_validation} validation "
                    f"and {n_tasks - n_validation} test tasks; allowed: a fraction leaving at least one of each "
                    f"(each env needs >= 2 evaluation tasks)")
        return self

    @model_validator(mode="after")
    def _shift_models_trained(self) -> Params:
        missing = sorted(set(self.prompt_shift.prompt_dtla_n_unlabelled) - set(self.prompt_dtla.n_unlabelled))
        if missing:
            raise ValueError(f"prompt_shift.prompt_dtla_n_unlabelled has {missing}, which prompt_dtla does not train; "
                             f"allowed: values of prompt_dtla.n_unlabelled {self.prompt_dtla.n_unlabelled}")
        if not self.prompt_dtla.paper_recipe_n_unlabelled:
            raise ValueError("prompt_dtla.paper_recipe_n_unlabelled = [] leaves the shift conditions and their figure "
                             "without the paper's recipe; allowed: at least one N")
        return self

    @model_validator(mode="after")
    def _claims_in_the_grid(self) -> Params:
        claims = self.claims
        for name, values in (("claims.seeds", claims.seeds), ("claims.n_unlabelled", claims.n_unlabelled),
                             ("claims.prompt_shift_n_unlabelled", claims.prompt_shift_n_unlabelled)):
            if len(set(values)) != len(values):
                raise ValueError(f"{name} = {values} must not repeat a value")
        shared = sorted(set(claims.seeds) & set(self.seeds))
        if shared:
            raise ValueError(f"claims.seeds = {claims.seeds} repeats seeds {shared} of seeds = {self.seeds} (a seed is "
                             f"one replicate, trained once); allowed: seeds not in seeds")
        outside = sorted(set(claims.n_unlabelled) - set(self.policies.n_unlabelled))
        if outside:
            raise ValueError(f"claims.n_unlabelled = {claims.n_unlabelled} has N = {outside}, which is not a cell of "
                             f"the grid; allowed: values of policies.n_unlabelled {self.policies.n_unlabelled}")
        scored = sorted(set(claims.n_unlabelled) & set(self.prompt_shift.prompt_dtla_n_unlabelled))
        outside = sorted(set(claims.prompt_shift_n_unlabelled) - set(scored))
        if outside:
            raise ValueError(f"claims.prompt_shift_n_unlabelled = {claims.prompt_shift_n_unlabelled} has N = {outside}, "
                             f"where the claim seeds train no Prompt-DTLA or the shift study scores none; allowed: "
                             f"values in both claims.n_unlabelled and prompt_shift.prompt_dtla_n_unlabelled ({scored})")
        return self


    @model_validator(mode="after")
    def _reading_recipe_fits(self) -> Params:
        reading = self.prompt_dtla_reading
        if max(reading.n_unlabelled) > self.dataset.n_trajectories:
            raise ValueError(f"prompt_dtla_reading.n_unlabelled = {reading.n_unlabelled} asks for more than the "
                             f"dataset's dataset.n_trajectories = {self.dataset.n_trajectories}; allowed: each value "
                             f"in 2..{self.dataset.n_trajectories}")
        # The ball is removed from stored frames whose latents the LAM labelled with the ball: the
        # same latents only where the IDM sees o_t+1 - o_t, in which a static cell cancels.
        if reading.hidden_ball_share > 0 and self.lam.idm_input != "difference":
            raise ValueError(f"prompt_dtla_reading.hidden_ball_share = {reading.hidden_ball_share} needs "
                             f"lam.idm_input = difference (got {self.lam.idm_input!r}: its latents would see the "
                             f"ball's removal); allowed: hidden_ball_share 0, or idm_input difference")
        return self


def _format_error(error: ValidationError) -> str:
    """One line per problem: ``key = value: what is allowed``."""
    lines = []
    for item in error.errors():
        key = ".".join(str(part) for part in item["loc"])
        message = item["msg"].removeprefix("Value error, ")
        if item["type"] == "extra_forbidden":
            section = ".".join(str(part) for part in item["loc"][:-1]) or "params.yaml"
            lines.append(
                f"unknown key {key!r} = {item['input']!r} (a typo, or a param this code does not read); "
                f"allowed in {section}: {', '.join(_allowed_keys(item['loc'][:-1]))}"
            )
        elif key:
            lines.append(f"{key} = {item['input']!r}: {message}")
        else:
            lines.append(message)
    return "; ".join(lines)


def _allowed_keys(section: tuple) -> list[str]:
    """The keys that the section at ``section`` (a path into :class:`Params`) accepts."""
    model: type[BaseModel] = Params
    for part in section:
        model = model.model_fields[str(part)].annotation
    return list(model.model_fields)


def parse_params(raw: object) -> Params:
    """Validate an already-parsed params mapping."""
    if not isinstance(raw, dict):
        raise ParamsError(f"params.yaml must be a mapping of sections, got {type(raw).__name__}")
    try:
        params = Params.model_validate(raw)
    except ValidationError as error:
        raise ParamsError(f"invalid params.yaml: {_format_error(error)}") from None
    missing = _missing_keys(Params, raw)
    if missing:
        # The defaults above are for building configs in code; a run's params all come from
        # the file, so that dvc.lock records every value the code used.
        raise ParamsError(
            f"invalid params.yaml: missing key(s) {', '.join(missing)}; every param must be set "
            "in params.yaml (the committed params.yaml has them all)"
        )
    return params


def _missing_keys(section: type[BaseModel], raw: dict, prefix: str = "") -> list[str]:
    """Dotted names of the fields of ``section`` (recursively) that ``raw`` does not set."""
    missing = []
    for name, field in section.model_fields.items():
        if name not in raw:
            missing.append(prefix + name)
        elif isinstance(field.annotation, type) and issubclass(field.annotation, Section) and isinstance(raw[name], dict):
            missing += _missing_keys(field.annotation, raw[name], f"{prefix}{name}.")
    return missing


def load_params(path: str | Path = "params.yaml") -> Params:
    """Read and validate the whole params file; raise :class:`ParamsError` on any problem."""
    path = Path(path)
    if not path.is_file():
        raise ParamsError(f"{path} not found: run from the repository root")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ParamsError(f"{path} is not valid YAML{where}: {getattr(error, 'problem', error)}") from None
    return parse_params(raw)


def resolve_device(device: str) -> str:
    """``auto`` picks CUDA when present (kept device-agnostic for bigger hardware)."""
    import torch  # local: the config floor must stay importable without torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise ParamsError("device = 'cuda' but no CUDA device is available; allowed: auto, cpu")
    return device


def resolve_bf16_autocast(setting: str | bool, device: str) -> bool:
    """``auto``: bf16 autocast where ``device`` computes bf16 natively (CUDA with bf16; a CPU with
    AVX512-BF16 or AMX, as oneDNN reports it); emulated bf16 is many times slower than fp32."""
    import torch

    if setting != "auto":
        return bool(setting)
    if device == "cuda":
        return torch.cuda.is_bf16_supported()
    return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())


class Paths:
    """The roots the stages write under, relative to the repository root as in ``dvc.yaml``;
    each stage's own files are named in :mod:`dtla.training.outputs`."""

    data = Path("data")
    params_stamp = data / "params_valid.txt"
    reports = Path("reports")
    metrics = reports / "metrics"
    figures = reports / "figures"
