# Default params: the reproduction that reports/ shows, sized to finish on a 2-core CPU.
# params-paper.yaml holds the paper's own budgets (Table 2) for bigger hardware.
# Every key is validated by src/dtla/config.py before any stage does work.

seeds: [0, 1, 2]          # one run of each learned stage per seed (paper: three seeds)
device: auto              # auto | cpu | cuda

env:                      # paper A.3
  max_steps: 30
  heldout_tasks: 190      # GoToDoorRandom tasks held out for evaluation (of 1440)
  split_seed: 0

expert:                   # goal-conditioned PPO oracle (paper section 4)
  seed: 0
  total_env_steps: 500000
  num_envs: 32
  rollout_steps: 64
  update_epochs: 4
  minibatches: 4
  learning_rate: 2.5e-3
  anneal_learning_rate: true
  gamma: 0.99
  gae_lambda: 0.95
  clip_coef: 0.2
  entropy_coef: 0.01
  value_coef: 0.5
  max_grad_norm: 0.5
  hidden_sizes: [64, 64]
  eval_episodes: 200

dataset:                  # 10k expert trajectories, grouped by task (paper section 4)
  seed: 0
  n_trajectories: 10000
  trajectories_per_task: 8
  prompts_per_task: 4
  new_tasks: 480
  rollout_batch: 256
