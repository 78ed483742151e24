# The paper's whole recipe at its own budgets (Table 2, appendix A.2; reference notes), for bigger hardware:
#   cp params-paper.yaml params.yaml && dvc repro        (device: auto picks CUDA when present)
# What differs from params.yaml: the step counts and the evaluation schedule; the paper's recipe
# (no augmentation, stitching within one task, Table 2's transformer learning rate), so that
# prompt_dtla is the paper's recipe here, as prompt_dtla_paper is; and a 20M-step PPO expert.
# tests/test_params_paper.py checks that nothing else does.

seeds:                    # one run of each learned stage per seed (paper: three seeds)
- 0
- 1
- 2
claims:                   # where the report's claims are decided (more replicates: docs/pipeline.md) and how (docs/statistics.md)
  seeds:                  # trained beside seeds in every Table 1, 3, 4 cell and Prompt-DTLA's here: 10 seeds
  - 3                     # (the whole DAG's cost with them: docs/performance.md)
  - 4
  - 5
  - 6
  - 7
  - 8
  - 9
  n_unlabelled:           # N of their policies (L = policies.table5_n_labelled): the grid's smallest and largest
  - 50
  - 1000
  prompt_shift_n_unlabelled:   # N of their Prompt-DTLA that the shift study scores too
  - 1000
  alpha: 0.05             # family-wise error rate within a claim family (Bonferroni): each one-sided test at alpha / (2 k)
  power: 0.8              # "seeds needed": the seeds per arm that resolve an open setting at this power
  max_seeds_needed: 50    # beyond it, "> 50"
  # The smallest difference that matters of each claim family, fixed before the results are seen:
  margin_accuracy: 0.03        # Table 1's decoding accuracy: ~1 action of a 30-step episode
  margin_return: 0.05          # a return (Tables 3-5, the prompt controls): about the paper's own standard errors
  margin_ratio_contrast: 0.05  # Prompt-DTLA - 1.4 x a baseline (Insight #2), in return units
  margin_shift_return: 0.05    # a shift condition's return against (a) or no prompt; the turned recipe against ours
  margin_share: 0.05           # a share of episodes (cue conflict's first door reached): 25 of 500 episodes

device: auto              # auto | cpu | cuda

env:                      # paper A.3
  max_steps: 30
  heldout_tasks: 190      # GoToDoorRandom tasks held out for evaluation (of 1440)
  split_seed: 0
  validation_fraction: 0.25   # of each env's evaluation tasks: validation (checkpoint choice, every recipe
  validation_seed: 0          # choice); the rest are test tasks, which every score and claim reads

expert:                   # goal-conditioned PPO oracle (paper section 4), one per seed of seeds
  seed: 0                 # base of every seed's PPO seed (config.replicate_seed)
  total_env_steps: 20000000   # authors: 20M frames
  num_envs: 32
  rollout_steps: 64
  update_epochs: 4
  minibatches: 4
  learning_rate: 2.5e-3
  anneal_learning_rate: true
  gamma: 0.99
  gae_lambda: 0.95
  clip_coef: 0.2
  entropy_coef: 0.05       # the authors' oracle's; at 0.01 most first PPO runs miss the bar (docs/deviations.md)
  value_coef: 0.5
  max_grad_norm: 0.5
  hidden_sizes:
  - 64
  - 64
  eval_episodes: 200
  min_success_rate: 0.99          # every seed's expert, on both envs, or the stage stops
  min_fraction_of_optimal: 0.97
  max_attempts: 10         # a seed below the bar trains again from a new PPO seed, at most 10 runs in all
  num_workers: auto       # seeds side by side, one process each (dtla.training.parallel.resolve_workers)

dataset:                  # 10k expert trajectories, grouped by task (paper section 4), one per seed
  seed: 0                 # base of every seed's rollout seed (config.replicate_seed)
  n_trajectories: 10000
  trajectories_per_task: 8
  prompts_per_task: 4
  new_tasks: 480
  rollout_batch: 256

lam:                      # latent action model (paper section 3, Table 2; docs/deviations.md)
  encoder:                # Table 2 image encoder / decoder
    channels:
    - 16
    - 32
    - 32
    - 64
    kernel_sizes:
    - 3
    - 3
    - 2
    - 2
  embedding_dim: 256
  hidden_sizes:
  - 128
  - 128
  num_codes: 60
  code_dim: 64
  beta: 0.05              # commitment cost
  commitment_weight: 1.0
  ema_decay: 0.999
  idm_input: difference   # the IDM sees o_t+1 - o_t (authors' code); or "pair"
  invariant_idm: true     # agent's frame, change centred, bottleneck pooled (deviation)
  learning_rate: 3.0e-4
  warmup_steps: 10000     # Table 2
  train_steps: 50000      # Table 2
  batch_size: 128
  max_grad_norm: 2.0      # LAPO
  log_every: 20
  num_workers: auto        # seeds side by side (spawned processes on a GPU; docs/performance.md)

labelled:                 # Table 1's labelled subsets and the rule decoder and IDM share
  n_trajectories:
  - 10
  - 15
  - 20
  - 50
  - 75
  validation_fraction: 0.2
  max_steps: 10000        # Table 2: 10k decoder updates
  eval_every: 50
  patience: 200          # = max_steps / eval_every: all 10k updates run, the best checkpoint is kept
  batch_size: 128
  num_workers: auto        # seeds side by side (spawned processes on a GPU; docs/performance.md)

decoder:                  # action decoder p(a | z) (Table 2)
  hidden_sizes:
  - 128
  - 128
  learning_rate: 3.0e-4
  latent: quantised       # the code z_t of Algorithm 1; or "continuous"

idm:                      # VPT inverse dynamics model: the LAM's IDM network on labels
  encoder:
    channels:
    - 16
    - 32
    - 32
    - 64
    kernel_sizes:
    - 3
    - 3
    - 2
    - 2
  embedding_dim: 256
  hidden_sizes:
  - 128
  - 128
  idm_input: difference
  invariant_idm: true
  learning_rate: 3.0e-4

policies:                 # shared by BC, VPT-BC, LA policy and Prompt-DTLA (Tables 3-5, paper A.2)
  n_unlabelled:                        # N
  - 50
  - 100
  - 500
  - 1000
  n_labelled:             # L of the VPT IDM / action decoder (Tables 3-4)
  - 10
  - 20
  table5_n_labelled: 20   # L of Table 5 and of Prompt-DTLA's decoder
  min_trajectories_per_task: 2   # a subset spreads over as many tasks as it can (docs/deviations.md)
  eval_checkpoints: 20    # paper A.2: 20 evaluations x 50 rollouts
  eval_episodes: 50
  final_eval_episodes: 500   # the final checkpoint, per env: the numbers the README quotes
  eval_seed: 0
  num_workers: auto       # seeds side by side (spawned processes on a GPU; docs/performance.md)
  figure_n_unlabelled: 1000   # the Prompt-DTLA of reports/figures/rollout_new.png

policy_mlp:               # BC, VPT-BC and LA policy share this recipe (docs/deviations.md)
  hidden_sizes:
  - 128
  - 128
  dropout: 0.0
  learning_rate: 3.0e-3
  weight_decay: 0.05
  batch_size: 128
  train_steps: 25000      # paper A.2: 25k policy updates for every N
  min_train_steps: 25000
  steps_per_trajectory: 1000.0   # large: every N reaches train_steps
  augmentation:           # off: the paper trains without it
    colour_permutation: false
    rotation: false

prompt_dtla:              # the causal transformer (paper section 3, Table 2)
  stitched_trajectories: 2   # K
  n_layers: 1
  n_heads: 4              # paper: 3, which does not divide embedding_dim 128
  embedding_dim: 128
  feedforward_dim: 128
  dropout: 0.1
  learning_rate: 3.0e-4   # Table 2 (params.yaml: 8e-3 with augmentation, docs/deviations.md)
  weight_decay: 0.0
  batch_size: 128
  train_steps: 50000      # paper A.2: 50k transformer updates for every N
  min_train_steps: 50000
  steps_per_trajectory: 1000.0   # large: every N reaches train_steps
  stitch_across_tasks: false  # the paper stitches trajectories of one task
  bf16_autocast: auto       # training's products in bf16 where the CPU has it natively (docs/performance.md)
  augmentation:           # off: the paper trains without it
    colour_permutation: false
    rotation: false
  n_unlabelled:           # N of its stages: every N of policies.n_unlabelled, and all 10,000
  - 50
  - 100
  - 500
  - 1000
  - 10000
  paper_recipe_n_unlabelled:          # here the same recipe as prompt_dtla (augmentation off in both)
  - 1000
  paper_recipe_learning_rate: 3.0e-4  # Table 2's learning rate
  turned_recipe_n_unlabelled:         # the turned recipe beside ours: each stitched trajectory
  - 1000                              # turned by its own 1-3 quarter turns (docs/deviations.md)
  turned_recipe_turn_probability: 0.5     # the share of stitched trajectories turned
  turned_recipe_curriculum_fraction: 0.0  # the share of updates over which it ramps up from 0
  turned_recipe_door_weight: 1.0      # auxiliary target: which door is the target (0: none)

no_prior:                 # the pipeline without the egocentric prior, beside the default (docs/deviations.md)
  lam_num_codes:          # K of the vanilla LAMs: lam with invariant_idm false (LAPO's network)
  - 60                    # LAPO's and the paper's K
  - 6                     # |A|, Genie's choice (paper section 2)
  policy_num_codes:       # the vanilla LAMs under the LA policy and Prompt-DTLA (Tables 4-5)
  - 60
  prompt_dtla_n_unlabelled:   # N of the no-prior Prompt-DTLA, both recipes (Table 5's 2 x 2)
  - 1000

prompt_shift:             # Prompt-DTLA's prompts under distribution shift, on the trained models (docs/deviations.md)
  episodes: 500           # per env and condition: (a) same room, (b) other room same wall, (c) other
  seed: 0                 # room other wall, (d) its own task turned, (e) cue conflict, no prompt
  prompt_dtla_n_unlabelled:   # N of the default recipe scored; the paper's and the turned recipe: their own N
  - 1000
  - 10000

prompt_dtla_reading:      # the reading recipe: ours with five levers that leave the prompt as the only cue (docs/deviations.md)
  n_unlabelled:           # N of the full recipe and of each leave-one-out variant
  - 1000
  hidden_ball_share: 0.5  # (i) share of sequences whose prompted trajectory shows no ball
  conflicting_ball_share: 0.0  # (i') share whose prompted trajectory's ball has another door's colour
  colour_pairs: true      # (ii) prompts from other rooms: only the target's colour shared, the target at another door
  prompted_loss: true     # (iii) the latent loss on the last (prompted) trajectory only
  colour_head_weight: 0.5 # (iv) auxiliary head: the prompt's target colour from its tokens (0: off)
  selection_conflict_weight: 1.0  # (v) best checkpoint: return + this x cue-conflict prompt-colour share (0: return)
  weight_decay: 0.05      # AdamW (Singh et al. 2023)
  learning_rate: 2.0e-3   # its own (its pilot's), in place of prompt_dtla.learning_rate
  leave_one_out:          # the study's variants, each the full recipe with one lever off: ball, door_pairs,
  - ball                  # full_loss, no_colour_head, return_selection (stage prompt_dtla_reading_<variant>)
  - door_pairs
  - full_loss
