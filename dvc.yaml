# The paper's pipeline, one stage per module in src/dtla/stages/.
# Each stage lists exactly the params sections it reads, so only what depends on a changed
# value reruns. Every stage still validates the whole params.yaml before it starts.
stages:
  validate_params:
    # The gate: tracks the whole params.yaml, so a bad or unknown key anywhere stops
    # `dvc repro` here, before DVC deletes any other stage's outputs to rerun it.
    cmd: python -m dtla.stages.validate_params
    deps:
      - src/dtla/config.py
      - src/dtla/stages/validate_params.py
      - src/dtla/atomic.py
      - src/dtla/data
      - src/dtla/envs
    params:
      - params.yaml:
    outs:
      - data/params_valid.txt

  tasks_figure:
    cmd: python -m dtla.stages.tasks_figure
    deps:
      - data/params_valid.txt
      - src/dtla/envs
      - src/dtla/stages/tasks_figure.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/data
    outs:
      - reports/figures/tasks.png:
          cache: false

  expert:
    # One PPO expert per seed, side by side (expert.num_workers processes): every seed is a
    # replicate of the whole pipeline, from its own expert and dataset on. --replicates all: the
    # seeds of seeds and of claims.seeds (under data/claims/), the ten replicates of the claims' cells.
    cmd: python -m dtla.stages.expert --replicates all
    deps:
      - data/params_valid.txt
      - src/dtla/envs
      - src/dtla/models/expert.py
      - src/dtla/training/ppo.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/stages/expert.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/data
      - src/dtla/training/checkpoints.py
      - src/dtla/training/outputs.py
      - src/dtla/training/parallel.py
    params:
      - seeds
      - claims.seeds
      - device
      - env
      - dataset.new_tasks
      - expert
    outs:
      - data/expert
      - data/claims/expert
      - reports/metrics/expert.json:
          cache: false
      - reports/metrics/claims/expert.json:
          cache: false
    plots:
      - reports/expert:                  # each seed's DVCLive curves (reports/expert/seed_<s>)
          cache: false
          x: step
      - reports/claims/expert:
          cache: false
          x: step

  dataset:
    cmd: python -m dtla.stages.dataset --replicates all
    deps:
      - data/params_valid.txt
      - data/expert
      - data/claims/expert
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models/expert.py
      - src/dtla/training/rollout.py
      - src/dtla/stages/dataset.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/ppo.py
      - src/dtla/training/outputs.py
    params:
      - seeds
      - claims.seeds
      - env
      - dataset
    outs:
      - data/dataset
      - data/claims/dataset
      - reports/metrics/dataset.json:
          cache: false
      - reports/metrics/claims/dataset.json:
          cache: false

  minari_export:
    # The dataset as Minari datasets (minari.load_dataset with MINARI_DATASETS_PATH=data/minari).
    cmd: python -m dtla.stages.minari_export
    deps:
      - data/params_valid.txt
      - data/dataset
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/training/outputs.py
      - src/dtla/stages/minari_export.py
      - src/dtla/atomic.py
      - src/dtla/config.py
    params:
      - seeds
      - env.max_steps
    outs:
      - data/minari

  lam:
    # Every seed's LAM, side by side (lam.num_workers processes).
    cmd: python -m dtla.stages.lam --replicates all
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/claims/dataset
      - src/dtla/models/encoder.py
      - src/dtla/models/inverse_dynamics.py
      - src/dtla/models/lam.py
      - src/dtla/models/mlp.py
      - src/dtla/models/observation.py
      - src/dtla/models/quantiser.py
      - src/dtla/training/lam.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/parallel.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/lam.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/data
      - src/dtla/envs
    params:
      - seeds
      - claims.seeds
      - device
      - lam
    outs:
      - data/lam
      - data/claims/lam
      - reports/metrics/lam:
          cache: false
      - reports/metrics/claims/lam:
          cache: false
    plots:
      - reports/lam:
          cache: false
          x: step
      - reports/claims/lam:
          cache: false
          x: step

  # Table 1: one stage per labelled size n, every seed of seeds and claims.seeds inside, side by side
  # (labelled.num_workers at a time; each list's files under its root: data/, data/claims/).
  # A stage tracks its own n (in its cmd), not the list: a new n adds stages, reruns none.
  decoder:
    matrix:
      n: ${labelled.n_trajectories}
    cmd: python -m dtla.stages.decoder --n-labelled ${item.n} --replicates all
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/claims/dataset
      - data/lam
      - data/claims/lam
      - src/dtla/models/encoder.py
      - src/dtla/models/inverse_dynamics.py
      - src/dtla/models/lam.py
      - src/dtla/models/mlp.py
      - src/dtla/models/observation.py
      - src/dtla/models/quantiser.py
      - src/dtla/training/action_models.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/action_stage.py
      - src/dtla/stages/decoder.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/data
      - src/dtla/envs
      - src/dtla/models/policy.py
      - src/dtla/models/transformer.py
      - src/dtla/training/loading.py
    params: &decoder_params
      - seeds
      - claims.seeds
      - device
      - labelled.validation_fraction
      - labelled.max_steps
      - labelled.eval_every
      - labelled.patience
      - labelled.batch_size
      - labelled.num_workers
      - decoder
    outs:
      - data/decoder/n${item.n}
      - data/claims/decoder/n${item.n}
      - reports/metrics/table1/decoder_n${item.n}:
          cache: false
      - reports/metrics/claims/table1/decoder_n${item.n}:
          cache: false

  idm:
    matrix:
      n: ${labelled.n_trajectories}
    cmd: python -m dtla.stages.idm --n-labelled ${item.n} --replicates all
    deps: &idm_deps
      - data/params_valid.txt
      - data/dataset
      - data/claims/dataset
      - src/dtla/models/encoder.py
      - src/dtla/models/inverse_dynamics.py
      - src/dtla/models/mlp.py
      - src/dtla/models/observation.py
      - src/dtla/training/action_models.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/parallel.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/action_stage.py
      - src/dtla/stages/idm.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/data
      - src/dtla/envs
    params:
      - seeds
      - claims.seeds
      - device
      - labelled.validation_fraction
      - labelled.max_steps
      - labelled.eval_every
      - labelled.patience
      - labelled.batch_size
      - labelled.num_workers
      - idm
    outs:
      - data/idm/n${item.n}
      - data/claims/idm/n${item.n}
      - reports/metrics/table1/idm_n${item.n}:
          cache: false
      - reports/metrics/claims/table1/idm_n${item.n}:
          cache: false

  # --- the policy half (Tables 3-5, Figure 2): one stage per grid point, every seed inside; BC, VPT-BC
  # and the LA policy (Tables 3-4) train seeds and claims.seeds side by side, Prompt-DTLA seeds (its
  # claim seeds: prompt_dtla_claims below) ---
  control_prompts:
    # Same-room, wrong-target demonstrations for the Prompt-DTLA controls.
    cmd: python -m dtla.stages.control_prompts --replicates all
    deps:
      - data/params_valid.txt
      - data/expert
      - data/claims/expert
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models/expert.py
      - src/dtla/training/ppo.py
      - src/dtla/training/rollout.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/control_prompts.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/checkpoints.py
    params:
      - seeds
      - claims.seeds
      - env
      - dataset.new_tasks
      - dataset.rollout_batch
      - policies.eval_seed
    outs:
      - data/control_prompts
      - data/claims/control_prompts

  bc:
    matrix:
      n: ${policies.n_unlabelled}
    cmd: python -m dtla.stages.bc --n-unlabelled ${item.n} --replicates all
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/claims/dataset
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/augmentation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/bc.py
      - src/dtla/atomic.py
      - src/dtla/config.py
    params:
      - seeds
      - claims.seeds
      - device
      - env
      - dataset.new_tasks
      - policies.min_trajectories_per_task
      - policies.eval_checkpoints
      - policies.eval_episodes
      - policies.final_eval_episodes
      - policies.eval_seed
      - policies.num_workers
      - policy_mlp
    outs:
      - data/policies/bc_n${item.n}
      - data/claims/policies/bc_n${item.n}
      - reports/metrics/policies/bc_n${item.n}.json:
          cache: false
      - reports/metrics/claims/policies/bc_n${item.n}.json:
          cache: false

  vpt_bc:
    matrix:
      l: ${policies.n_labelled}
      n: ${policies.n_unlabelled}
    cmd: python -m dtla.stages.vpt_bc --n-labelled ${item.l} --n-unlabelled ${item.n} --replicates all
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/claims/dataset
      - data/idm/n${item.l}
      - data/claims/idm/n${item.l}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/vpt_bc.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/loading.py
    params: &mlp_eval_params
      - seeds
      - claims.seeds
      - device
      - env
      - dataset.new_tasks
      - policies.min_trajectories_per_task
      - policies.eval_checkpoints
      - policies.eval_episodes
      - policies.final_eval_episodes
      - policies.eval_seed
      - policies.num_workers
      - policy_mlp
    outs:
      - data/policies/vpt_bc_l${item.l}_n${item.n}
      - data/claims/policies/vpt_bc_l${item.l}_n${item.n}
      - reports/metrics/policies/vpt_bc_l${item.l}_n${item.n}.json:
          cache: false
      - reports/metrics/claims/policies/vpt_bc_l${item.l}_n${item.n}.json:
          cache: false

  la_policy:
    # Trains the latent policy; la_policy_eval@<L>-<N> scores it with the decoder of each L.
    matrix:
      n: ${policies.n_unlabelled}
    cmd: python -m dtla.stages.la_policy --n-unlabelled ${item.n} --replicates all
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/claims/dataset
      - data/lam
      - data/claims/lam
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/la_policy.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/rollout.py
      - src/dtla/training/loading.py
    params: &la_policy_params
      - seeds
      - claims.seeds
      - device
      - env.heldout_tasks           # the augmentation keeps every sample off the held-out tasks
      - env.split_seed
      - decoder.latent
      - policies.min_trajectories_per_task
      - policies.eval_checkpoints
      - policies.num_workers
      - policy_mlp
    outs:
      - data/policies/la_policy_n${item.n}
      - data/claims/policies/la_policy_n${item.n}

  la_policy_eval:
    matrix:
      l: ${policies.n_labelled}
      n: ${policies.n_unlabelled}
    cmd: python -m dtla.stages.la_policy_eval --n-labelled ${item.l} --n-unlabelled ${item.n} --replicates all
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/claims/dataset
      - data/policies/la_policy_n${item.n}
      - data/claims/policies/la_policy_n${item.n}
      - data/decoder/n${item.l}
      - data/claims/decoder/n${item.l}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/checkpoints.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/la_policy_eval.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/lam.py
      - src/dtla/training/loading.py
    params:
      - seeds
      - claims.seeds
      - device
      - env
      - dataset.new_tasks
      - policies.min_trajectories_per_task
      - policies.eval_checkpoints
      - policies.eval_episodes
      - policies.final_eval_episodes
      - policies.eval_seed
      - policies.num_workers
      - policy_mlp
    outs:
      - data/policies/la_policy_l${item.l}_n${item.n}
      - data/claims/policies/la_policy_l${item.l}_n${item.n}
      - reports/metrics/policies/la_policy_l${item.l}_n${item.n}.json:
          cache: false
      - reports/metrics/claims/policies/la_policy_l${item.l}_n${item.n}.json:
          cache: false

  prompt_dtla:
    matrix:
      n: ${prompt_dtla.n_unlabelled}
    cmd: python -m dtla.stages.prompt_dtla --n-unlabelled ${item.n}
    deps: &prompt_dtla_deps
      - data/params_valid.txt
      - data/dataset
      - data/lam
      - data/decoder/n${policies.table5_n_labelled}
      - data/control_prompts
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/prompt_dtla.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/loading.py
    params: &prompt_dtla_params
      - seeds
      - device
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - policies.min_trajectories_per_task
      - policies.eval_checkpoints
      - policies.eval_episodes
      - policies.final_eval_episodes
      - policies.eval_seed
      - policies.num_workers
      # The recipe, key by key: not the grids (prompt_dtla.n_unlabelled names the stage), so that
      # a new N adds its stage and reruns no other.
      - prompt_dtla.stitched_trajectories
      - prompt_dtla.n_layers
      - prompt_dtla.n_heads
      - prompt_dtla.embedding_dim
      - prompt_dtla.feedforward_dim
      - prompt_dtla.dropout
      - prompt_dtla.weight_decay
      - prompt_dtla.batch_size
      - prompt_dtla.train_steps
      - prompt_dtla.min_train_steps
      - prompt_dtla.steps_per_trajectory
      - prompt_dtla.bf16_autocast
      - prompt_dtla.learning_rate
      - prompt_dtla.augmentation
      - prompt_dtla.stitch_across_tasks
    outs:
      - data/policies/prompt_dtla_n${item.n}
      - reports/metrics/policies/prompt_dtla_n${item.n}.json:
          cache: false

  prompt_dtla_paper:
    # The paper's recipe (no augmentation), the row beside ours in Table 5.
    matrix:
      n: ${prompt_dtla.paper_recipe_n_unlabelled}
    cmd: python -m dtla.stages.prompt_dtla --recipe paper --n-unlabelled ${item.n}
    deps: *prompt_dtla_deps
    params: &prompt_dtla_paper_params
      - seeds
      - device
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - policies.min_trajectories_per_task
      - policies.eval_checkpoints
      - policies.eval_episodes
      - policies.final_eval_episodes
      - policies.eval_seed
      - policies.num_workers
      # The recipe, key by key: not the grids (prompt_dtla.paper_recipe_n_unlabelled names the
      # stage), so that a new N adds its stage and reruns no other.
      - prompt_dtla.stitched_trajectories
      - prompt_dtla.n_layers
      - prompt_dtla.n_heads
      - prompt_dtla.embedding_dim
      - prompt_dtla.feedforward_dim
      - prompt_dtla.dropout
      - prompt_dtla.weight_decay
      - prompt_dtla.batch_size
      - prompt_dtla.train_steps
      - prompt_dtla.min_train_steps
      - prompt_dtla.steps_per_trajectory
      - prompt_dtla.bf16_autocast
      - prompt_dtla.paper_recipe_learning_rate  # the recipe's own; its augmentation and stitching are fixed
    outs:
      - data/policies/prompt_dtla_paper_n${item.n}
      - reports/metrics/policies/prompt_dtla_paper_n${item.n}.json:
          cache: false

  prompt_dtla_turned:
    # The turned recipe: ours, each stitched trajectory turned by its own random quarter turn, so
    # the prompt shares the target's colour but not its position (distribution shift, README).
    matrix:
      n: ${prompt_dtla.turned_recipe_n_unlabelled}
    cmd: python -m dtla.stages.prompt_dtla --recipe turned --n-unlabelled ${item.n}
    deps: *prompt_dtla_deps
    params:
      - seeds
      - device
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - policies.min_trajectories_per_task
      - policies.eval_checkpoints
      - policies.eval_episodes
      - policies.final_eval_episodes
      - policies.eval_seed
      - policies.num_workers
      - prompt_dtla.stitched_trajectories
      - prompt_dtla.n_layers
      - prompt_dtla.n_heads
      - prompt_dtla.embedding_dim
      - prompt_dtla.feedforward_dim
      - prompt_dtla.dropout
      - prompt_dtla.weight_decay
      - prompt_dtla.batch_size
      - prompt_dtla.train_steps
      - prompt_dtla.min_train_steps
      - prompt_dtla.steps_per_trajectory
      - prompt_dtla.bf16_autocast
      - prompt_dtla.learning_rate
      - prompt_dtla.augmentation
      - prompt_dtla.stitch_across_tasks
      - prompt_dtla.turned_recipe_turn_probability
      - prompt_dtla.turned_recipe_curriculum_fraction
      - prompt_dtla.turned_recipe_door_weight
    outs:
      - data/policies/prompt_dtla_turned_n${item.n}
      - reports/metrics/policies/prompt_dtla_turned_n${item.n}.json:
          cache: false

  # --- distribution shift: the trained Prompt-DTLA models prompted from other rooms and turned rooms ---
  prompt_shift:
    matrix:
      n: ${prompt_shift.prompt_dtla_n_unlabelled}
    cmd: python -m dtla.stages.prompt_shift --n-unlabelled ${item.n}
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/lam
      - data/decoder/n${policies.table5_n_labelled}
      - data/policies/prompt_dtla_n${item.n}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/prompt_dtla.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/shift.py
      - src/dtla/training/loading.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/stages/prompt_shift.py
      - src/dtla/atomic.py
      - src/dtla/config.py
    params:
      - seeds
      - device
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - policies.num_workers
      - prompt_shift.episodes
      - prompt_shift.seed
    outs:
      - reports/metrics/prompt_shift/prompt_dtla_n${item.n}.json:
          cache: false

  prompt_shift_paper:
    matrix:
      n: ${prompt_dtla.paper_recipe_n_unlabelled}
    cmd: python -m dtla.stages.prompt_shift --recipe paper --n-unlabelled ${item.n}
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/lam
      - data/decoder/n${policies.table5_n_labelled}
      - data/policies/prompt_dtla_paper_n${item.n}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/prompt_dtla.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/shift.py
      - src/dtla/training/loading.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/stages/prompt_shift.py
      - src/dtla/atomic.py
      - src/dtla/config.py
    params:
      - seeds
      - device
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - policies.num_workers
      - prompt_shift.episodes
      - prompt_shift.seed
    outs:
      - reports/metrics/prompt_shift/prompt_dtla_paper_n${item.n}.json:
          cache: false

  prompt_shift_turned:
    matrix:
      n: ${prompt_dtla.turned_recipe_n_unlabelled}
    cmd: python -m dtla.stages.prompt_shift --recipe turned --n-unlabelled ${item.n}
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/lam
      - data/decoder/n${policies.table5_n_labelled}
      - data/policies/prompt_dtla_turned_n${item.n}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/prompt_dtla.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/shift.py
      - src/dtla/training/loading.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/stages/prompt_shift.py
      - src/dtla/atomic.py
      - src/dtla/config.py
    params:
      - seeds
      - device
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - policies.num_workers
      - prompt_shift.episodes
      - prompt_shift.seed
    outs:
      - reports/metrics/prompt_shift/prompt_dtla_turned_n${item.n}.json:
          cache: false

  # --- the reading recipe: what makes Prompt-DTLA read its prompt (docs/deviations.md, "Does it read its prompt?") ---
  # The full recipe, and the study's leave-one-out variants: the same stage module with one lever
  # off (prompt_dtla_reading.leave_one_out), each model prompt_dtla_reading[_<variant>].
  prompt_dtla_reading:
    matrix:
      n: ${prompt_dtla_reading.n_unlabelled}
    cmd: python -m dtla.stages.prompt_dtla --recipe reading --n-unlabelled ${item.n}
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/lam
      - data/decoder/n${policies.table5_n_labelled}
      - data/control_prompts
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/prompt_dtla.py
      - src/dtla/training/reading.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/shift.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/loading.py
    params:
      - seeds
      - device
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - policies.min_trajectories_per_task
      - policies.eval_checkpoints
      - policies.eval_episodes
      - policies.final_eval_episodes
      - policies.eval_seed
      - policies.num_workers
      - prompt_dtla.stitched_trajectories
      - prompt_dtla.n_layers
      - prompt_dtla.n_heads
      - prompt_dtla.embedding_dim
      - prompt_dtla.feedforward_dim
      - prompt_dtla.dropout
      - prompt_dtla.batch_size
      - prompt_dtla.train_steps
      - prompt_dtla.min_train_steps
      - prompt_dtla.steps_per_trajectory
      - prompt_dtla.bf16_autocast
      - prompt_dtla_reading.learning_rate   # the recipe's own, in place of prompt_dtla.learning_rate
      - prompt_dtla.augmentation
      - prompt_dtla.stitch_across_tasks
      - prompt_dtla_reading.hidden_ball_share
      - prompt_dtla_reading.conflicting_ball_share
      - prompt_dtla_reading.colour_pairs
      - prompt_dtla_reading.prompted_loss
      - prompt_dtla_reading.colour_head_weight
      - prompt_dtla_reading.selection_conflict_weight
      - prompt_dtla_reading.weight_decay   # the recipe's own, in place of prompt_dtla.weight_decay
    outs:
      - data/policies/prompt_dtla_reading_n${item.n}
      - reports/metrics/policies/prompt_dtla_reading_n${item.n}.json:
          cache: false

  prompt_dtla_reading_study:
    matrix:
      variant: ${prompt_dtla_reading.leave_one_out}
      n: ${prompt_dtla_reading.n_unlabelled}
    cmd: python -m dtla.stages.prompt_dtla --recipe reading --leave-out ${item.variant} --n-unlabelled ${item.n}
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/lam
      - data/decoder/n${policies.table5_n_labelled}
      - data/control_prompts
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/prompt_dtla.py
      - src/dtla/training/reading.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/shift.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/loading.py
    params:
      - seeds
      - device
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - policies.min_trajectories_per_task
      - policies.eval_checkpoints
      - policies.eval_episodes
      - policies.final_eval_episodes
      - policies.eval_seed
      - policies.num_workers
      - prompt_dtla.stitched_trajectories
      - prompt_dtla.n_layers
      - prompt_dtla.n_heads
      - prompt_dtla.embedding_dim
      - prompt_dtla.feedforward_dim
      - prompt_dtla.dropout
      - prompt_dtla.batch_size
      - prompt_dtla.train_steps
      - prompt_dtla.min_train_steps
      - prompt_dtla.steps_per_trajectory
      - prompt_dtla.bf16_autocast
      - prompt_dtla_reading.learning_rate   # the recipe's own, in place of prompt_dtla.learning_rate
      - prompt_dtla.augmentation
      - prompt_dtla.stitch_across_tasks
      - prompt_dtla_reading.hidden_ball_share
      - prompt_dtla_reading.conflicting_ball_share
      - prompt_dtla_reading.colour_pairs
      - prompt_dtla_reading.prompted_loss
      - prompt_dtla_reading.colour_head_weight
      - prompt_dtla_reading.selection_conflict_weight
      - prompt_dtla_reading.weight_decay   # the recipe's own, in place of prompt_dtla.weight_decay
    outs:
      - data/policies/prompt_dtla_reading_${item.variant}_n${item.n}
      - reports/metrics/policies/prompt_dtla_reading_${item.variant}_n${item.n}.json:
          cache: false

  prompt_shift_reading:
    matrix:
      n: ${prompt_dtla_reading.n_unlabelled}
    cmd: python -m dtla.stages.prompt_shift --recipe reading --n-unlabelled ${item.n}
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/lam
      - data/decoder/n${policies.table5_n_labelled}
      - data/policies/prompt_dtla_reading_n${item.n}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/prompt_dtla.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/shift.py
      - src/dtla/training/loading.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/stages/prompt_shift.py
      - src/dtla/atomic.py
      - src/dtla/config.py
    params:
      - seeds
      - device
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - policies.num_workers
      - prompt_shift.episodes
      - prompt_shift.seed
    outs:
      - reports/metrics/prompt_shift/prompt_dtla_reading_n${item.n}.json:
          cache: false

  prompt_shift_reading_study:
    matrix:
      variant: ${prompt_dtla_reading.leave_one_out}
      n: ${prompt_dtla_reading.n_unlabelled}
    cmd: python -m dtla.stages.prompt_shift --recipe reading --leave-out ${item.variant} --n-unlabelled ${item.n}
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/lam
      - data/decoder/n${policies.table5_n_labelled}
      - data/policies/prompt_dtla_reading_${item.variant}_n${item.n}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/prompt_dtla.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/shift.py
      - src/dtla/training/loading.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/stages/prompt_shift.py
      - src/dtla/atomic.py
      - src/dtla/config.py
    params:
      - seeds
      - device
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - policies.num_workers
      - prompt_shift.episodes
      - prompt_shift.seed
    outs:
      - reports/metrics/prompt_shift/prompt_dtla_reading_${item.variant}_n${item.n}.json:
          cache: false

  # --- without the egocentric prior: Table 1's latent-action-space study and its rows of Tables 3-5 ---
  # The vanilla LAM is `lam` with invariant_idm false (LAPO's network) at each K of no_prior; the plain
  # VPT IDM is `idm` with invariant_idm false (the same network). Same data, seeds and rules as above;
  # a vanilla LAM tracks every lam key but the two it sets, so a lam.num_codes sweep leaves it alone.
  lam_no_prior:
    matrix:
      k: ${no_prior.lam_num_codes}
    cmd: python -m dtla.stages.lam --no-prior-codes ${item.k} --replicates all
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/claims/dataset
      - src/dtla/models/encoder.py
      - src/dtla/models/inverse_dynamics.py
      - src/dtla/models/lam.py
      - src/dtla/models/mlp.py
      - src/dtla/models/observation.py
      - src/dtla/models/quantiser.py
      - src/dtla/training/lam.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/parallel.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/lam.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/data
      - src/dtla/envs
    params:
      - seeds
      - claims.seeds
      - device
      - lam.encoder
      - lam.embedding_dim
      - lam.hidden_sizes
      - lam.code_dim
      - lam.beta
      - lam.commitment_weight
      - lam.ema_decay
      - lam.idm_input
      - lam.learning_rate
      - lam.warmup_steps
      - lam.train_steps
      - lam.batch_size
      - lam.max_grad_norm
      - lam.log_every
      - lam.num_workers
    outs:
      - data/lam_no_prior/k${item.k}
      - data/claims/lam_no_prior/k${item.k}
      - reports/metrics/lam_no_prior/k${item.k}:
          cache: false
      - reports/metrics/claims/lam_no_prior/k${item.k}:
          cache: false
    plots:
      - reports/lam_no_prior/k${item.k}:
          cache: false
          x: step
      - reports/claims/lam_no_prior/k${item.k}:
          cache: false
          x: step

  decoder_no_prior:
    matrix:
      k: ${no_prior.lam_num_codes}
      n: ${labelled.n_trajectories}
    cmd: python -m dtla.stages.decoder --no-prior-codes ${item.k} --n-labelled ${item.n} --replicates all
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/claims/dataset
      - data/lam_no_prior/k${item.k}
      - data/claims/lam_no_prior/k${item.k}
      - src/dtla/models/encoder.py
      - src/dtla/models/inverse_dynamics.py
      - src/dtla/models/lam.py
      - src/dtla/models/mlp.py
      - src/dtla/models/observation.py
      - src/dtla/models/quantiser.py
      - src/dtla/training/action_models.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/action_stage.py
      - src/dtla/stages/decoder.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/data
      - src/dtla/envs
      - src/dtla/models/policy.py
      - src/dtla/models/transformer.py
      - src/dtla/training/loading.py
    params: *decoder_params
    outs:
      - data/decoder_no_prior/k${item.k}/n${item.n}
      - data/claims/decoder_no_prior/k${item.k}/n${item.n}
      - reports/metrics/table1/decoder_no_prior_k${item.k}_n${item.n}:
          cache: false
      - reports/metrics/claims/table1/decoder_no_prior_k${item.k}_n${item.n}:
          cache: false

  idm_no_prior:
    matrix:
      n: ${labelled.n_trajectories}
    cmd: python -m dtla.stages.idm --no-prior --n-labelled ${item.n} --replicates all
    deps: *idm_deps
    params:
      - seeds
      - claims.seeds
      - device
      - labelled.validation_fraction
      - labelled.max_steps
      - labelled.eval_every
      - labelled.patience
      - labelled.batch_size
      - labelled.num_workers
      - idm.encoder
      - idm.embedding_dim
      - idm.hidden_sizes
      - idm.idm_input
      - idm.learning_rate
    outs:
      - data/idm_no_prior/n${item.n}
      - data/claims/idm_no_prior/n${item.n}
      - reports/metrics/table1/idm_no_prior_n${item.n}:
          cache: false
      - reports/metrics/claims/table1/idm_no_prior_n${item.n}:
          cache: false

  vpt_bc_no_prior:
    matrix:
      l: ${policies.n_labelled}
      n: ${policies.n_unlabelled}
    cmd: python -m dtla.stages.vpt_bc --no-prior --n-labelled ${item.l} --n-unlabelled ${item.n} --replicates all
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/claims/dataset
      - data/idm_no_prior/n${item.l}
      - data/claims/idm_no_prior/n${item.l}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/vpt_bc.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/loading.py
    params: *mlp_eval_params
    outs:
      - data/policies/vpt_bc_no_prior_l${item.l}_n${item.n}
      - data/claims/policies/vpt_bc_no_prior_l${item.l}_n${item.n}
      - reports/metrics/policies/vpt_bc_no_prior_l${item.l}_n${item.n}.json:
          cache: false
      - reports/metrics/claims/policies/vpt_bc_no_prior_l${item.l}_n${item.n}.json:
          cache: false

  la_policy_no_prior:
    matrix:
      k: ${no_prior.policy_num_codes}
      n: ${policies.n_unlabelled}
    cmd: python -m dtla.stages.la_policy --no-prior-codes ${item.k} --n-unlabelled ${item.n} --replicates all
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/claims/dataset
      - data/lam_no_prior/k${item.k}
      - data/claims/lam_no_prior/k${item.k}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/la_policy.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/rollout.py
      - src/dtla/training/loading.py
    params: *la_policy_params
    outs:
      - data/policies/la_policy_no_prior_k${item.k}_n${item.n}
      - data/claims/policies/la_policy_no_prior_k${item.k}_n${item.n}

  la_policy_eval_no_prior:
    matrix:
      k: ${no_prior.policy_num_codes}
      l: ${policies.n_labelled}
      n: ${policies.n_unlabelled}
    cmd: python -m dtla.stages.la_policy_eval --no-prior-codes ${item.k} --n-labelled ${item.l} --n-unlabelled ${item.n} --replicates all
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/claims/dataset
      - data/policies/la_policy_no_prior_k${item.k}_n${item.n}
      - data/claims/policies/la_policy_no_prior_k${item.k}_n${item.n}
      - data/decoder_no_prior/k${item.k}/n${item.l}
      - data/claims/decoder_no_prior/k${item.k}/n${item.l}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/checkpoints.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/la_policy_eval.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/lam.py
      - src/dtla/training/loading.py
    params: *mlp_eval_params
    outs:
      - data/policies/la_policy_no_prior_k${item.k}_l${item.l}_n${item.n}
      - data/claims/policies/la_policy_no_prior_k${item.k}_l${item.l}_n${item.n}
      - reports/metrics/policies/la_policy_no_prior_k${item.k}_l${item.l}_n${item.n}.json:
          cache: false
      - reports/metrics/claims/policies/la_policy_no_prior_k${item.k}_l${item.l}_n${item.n}.json:
          cache: false

  prompt_dtla_no_prior:
    # Table 5's 2 x 2: Prompt-DTLA (both recipes) on the vanilla LAM and its decoder.
    matrix:
      k: ${no_prior.policy_num_codes}
      n: ${no_prior.prompt_dtla_n_unlabelled}
    cmd: python -m dtla.stages.prompt_dtla --no-prior-codes ${item.k} --n-unlabelled ${item.n}
    deps: &prompt_dtla_no_prior_deps
      - data/params_valid.txt
      - data/dataset
      - data/lam_no_prior/k${item.k}
      - data/decoder_no_prior/k${item.k}/n${policies.table5_n_labelled}
      - data/control_prompts
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/prompt_dtla.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/loading.py
    params: *prompt_dtla_params
    outs:
      - data/policies/prompt_dtla_no_prior_k${item.k}_n${item.n}
      - reports/metrics/policies/prompt_dtla_no_prior_k${item.k}_n${item.n}.json:
          cache: false

  prompt_dtla_paper_no_prior:
    matrix:
      k: ${no_prior.policy_num_codes}
      n: ${no_prior.prompt_dtla_n_unlabelled}
    cmd: python -m dtla.stages.prompt_dtla --recipe paper --no-prior-codes ${item.k} --n-unlabelled ${item.n}
    deps: *prompt_dtla_no_prior_deps
    params: *prompt_dtla_paper_params
    outs:
      - data/policies/prompt_dtla_paper_no_prior_k${item.k}_n${item.n}
      - reports/metrics/policies/prompt_dtla_paper_no_prior_k${item.k}_n${item.n}.json:
          cache: false

  # --- Prompt-DTLA's claim cells over more seeds: claims.seeds, beside seeds (docs/pipeline.md) ---
  # Every stage above that a Table 1, 3 or 4 claim reads, and the expert, data and LAMs under them,
  # trains both seed lists side by side (--replicates all). Prompt-DTLA trains seeds at every N, and
  # claims.seeds at the claims' N only (claims.n_unlabelled; the shift scores of those models at
  # claims.prompt_shift_n_unlabelled): each stage here is its twin above with --replicates claims,
  # the same module and rules, files in the same layout under data/claims and reports/metrics/claims.
  # They track claims.seeds, never seeds, so a claim seed more reruns no Prompt-DTLA stage of seeds.
  prompt_dtla_claims:
    matrix:
      n: ${claims.n_unlabelled}
    cmd: python -m dtla.stages.prompt_dtla --n-unlabelled ${item.n} --replicates claims
    deps:
      - data/params_valid.txt
      - data/claims/dataset
      - data/claims/lam
      - data/claims/decoder/n${policies.table5_n_labelled}
      - data/claims/control_prompts
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/prompt_dtla.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/training/loading.py
    params:
      - claims.seeds
      - device
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - policies.min_trajectories_per_task
      - policies.eval_checkpoints
      - policies.eval_episodes
      - policies.final_eval_episodes
      - policies.eval_seed
      - policies.num_workers
      - prompt_dtla.stitched_trajectories
      - prompt_dtla.n_layers
      - prompt_dtla.n_heads
      - prompt_dtla.embedding_dim
      - prompt_dtla.feedforward_dim
      - prompt_dtla.dropout
      - prompt_dtla.weight_decay
      - prompt_dtla.batch_size
      - prompt_dtla.train_steps
      - prompt_dtla.min_train_steps
      - prompt_dtla.steps_per_trajectory
      - prompt_dtla.bf16_autocast
      - prompt_dtla.learning_rate
      - prompt_dtla.augmentation
      - prompt_dtla.stitch_across_tasks
    outs:
      - data/claims/policies/prompt_dtla_n${item.n}
      - reports/metrics/claims/policies/prompt_dtla_n${item.n}.json:
          cache: false

  prompt_shift_claims:
    matrix:
      n: ${claims.prompt_shift_n_unlabelled}
    cmd: python -m dtla.stages.prompt_shift --n-unlabelled ${item.n} --replicates claims
    deps:
      - data/params_valid.txt
      - data/claims/dataset
      - data/claims/lam
      - data/claims/decoder/n${policies.table5_n_labelled}
      - data/claims/policies/prompt_dtla_n${item.n}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training/action_models.py
      - src/dtla/training/augmentation.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/training/parallel.py
      - src/dtla/training/policies.py
      - src/dtla/training/prompt_dtla.py
      - src/dtla/training/rollout.py
      - src/dtla/training/optimisers.py
      - src/dtla/training/shift.py
      - src/dtla/training/loading.py
      - src/dtla/training/outputs.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/stages/prompt_shift.py
      - src/dtla/atomic.py
      - src/dtla/config.py
    params:
      - claims.seeds
      - device
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - policies.num_workers
      - prompt_shift.episodes
      - prompt_shift.seed
    outs:
      - reports/metrics/claims/prompt_shift/prompt_dtla_n${item.n}.json:
          cache: false

  rollout_figure:
    # Prompt-DTLA solving one GoToDoorNew task, its prompt beside it.
    cmd: python -m dtla.stages.rollout_figure
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/lam
      - data/decoder/n${policies.table5_n_labelled}
      - data/policies/prompt_dtla_n${policies.figure_n_unlabelled}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/stages/rollout_figure.py
      - src/dtla/atomic.py
      - src/dtla/config.py
    params:
      - seeds
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.figure_n_unlabelled
      - policies.table5_n_labelled
      - policies.eval_checkpoints
      - policies.eval_episodes
      - policies.final_eval_episodes
      - policies.eval_seed
    outs:
      - reports/figures/rollout_new.png:
          cache: false

  shift_figure:
    # One GoToDoorNew episode of condition (c) per Prompt-DTLA recipe, its prompt above it.
    cmd: python -m dtla.stages.shift_figure
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/lam
      - data/decoder/n${policies.table5_n_labelled}
      - data/policies/prompt_dtla_n${prompt_shift.prompt_dtla_n_unlabelled[0]}
      - data/policies/prompt_dtla_paper_n${prompt_dtla.paper_recipe_n_unlabelled[0]}
      - data/policies/prompt_dtla_turned_n${prompt_dtla.turned_recipe_n_unlabelled[0]}
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models
      - src/dtla/training
      - src/dtla/report/claims.py
      - src/dtla/report/results.py
      - src/dtla/report/shift.py
      - src/dtla/report/statistics.py
      - src/dtla/stages/policy_stage.py
      - src/dtla/stages/prompt_dtla.py
      - src/dtla/stages/prompt_shift.py
      - src/dtla/stages/rollout_figure.py
      - src/dtla/stages/shift_figure.py
      - src/dtla/atomic.py
      - src/dtla/config.py
    params:
      - seeds
      - env
      - dataset.new_tasks
      - decoder.latent
      - policies.table5_n_labelled
      - prompt_shift
      - prompt_dtla.paper_recipe_n_unlabelled
      - prompt_dtla.turned_recipe_n_unlabelled
    outs:
      - reports/figures/rollout_shift.png:
          cache: false

  report:
    # Reads exactly the metrics files of the current grid (derived from the params below,
    # never a folder's listing); the folders are its deps because dvc.yaml cannot list them.
    cmd: python -m dtla.stages.report
    deps:
      - data/params_valid.txt
      - reports/metrics/table1
      - reports/metrics/lam
      - reports/metrics/lam_no_prior
      - reports/metrics/policies
      - reports/metrics/prompt_shift
      - reports/metrics/claims
      - src/dtla/report
      - src/dtla/training/outputs.py
      - src/dtla/training/shift.py        # its CONDITIONS: what each shift file must hold
      - src/dtla/training/augmentation.py
      - src/dtla/training/evaluation.py
      - src/dtla/training/rollout.py
      - src/dtla/stages/report.py
      - src/dtla/atomic.py
      - src/dtla/config.py
      - src/dtla/data
      - src/dtla/envs
    params:             # the grid (which files to read) and Table 2's values
      - seeds
      - claims
      - labelled
      - policies
      - lam
      - decoder
      - prompt_dtla
      - policy_mlp
      - no_prior
      - prompt_shift
      - prompt_dtla_reading.n_unlabelled   # the reading study's files
      - prompt_dtla_reading.leave_one_out
    outs:
      - reports/results.csv:
          cache: false
      - reports/tables.md:
          cache: false
      - reports/figures/latent_actions.png:
          cache: false
      - reports/figures/lam_curves.png:
          cache: false
      - reports/figures/figure2.png:
          cache: false
      - reports/figures/claims.png:
          cache: false
      - reports/figures/destination_shares.png:
          cache: false
    metrics:            # the pipeline's only DVC metrics: the columns of `dvc exp show`; every other
      - reports/metrics/headline.json:   # metrics file is a plain out (README, comparing experiments)
          cache: false
    plots:
      - reports/plots/figure2.csv:    # Figure 2's points: one row per method, env, N and metric
          cache: false
          x: n_unlabelled
          y: return_mean
          template: linear
