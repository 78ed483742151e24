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
    outs:
      - reports/figures/tasks.png:
          cache: false

  expert:
    cmd: python -m dtla.stages.expert
    deps:
      - data/params_valid.txt
      - src/dtla/envs
      - src/dtla/models/expert.py
      - src/dtla/training/ppo.py
      - src/dtla/training/rollout.py
      - src/dtla/stages/expert.py
    params:
      - device
      - env
      - expert
    outs:
      - data/expert
    metrics:
      - reports/metrics/expert.json:
          cache: false
      - reports/expert/metrics.json:     # DVCLive's summary of the last PPO update
          cache: false
    plots:
      - reports/expert/plots/metrics:
          cache: false
          x: step

  dataset:
    cmd: python -m dtla.stages.dataset
    deps:
      - data/params_valid.txt
      - data/expert
      - src/dtla/envs
      - src/dtla/data
      - src/dtla/models/expert.py
      - src/dtla/training/rollout.py
      - src/dtla/stages/dataset.py
    params:
      - env
      - dataset
    outs:
      - data/dataset
    metrics:
      - reports/metrics/dataset.json:
          cache: false

  lam:
    matrix:
      seed: ${seeds}
    cmd: python -m dtla.stages.lam --seed ${item.seed}
    deps:
      - data/params_valid.txt
      - data/dataset
      - src/dtla/models/encoder.py
      - src/dtla/models/inverse_dynamics.py
      - src/dtla/models/lam.py
      - src/dtla/models/mlp.py
      - src/dtla/models/observation.py
      - src/dtla/models/quantiser.py
      - src/dtla/training/lam.py
      - src/dtla/training/checkpoints.py
      - src/dtla/stages/table1_outputs.py
      - src/dtla/stages/lam.py
    params:
      - device
      - lam
    outs:
      - data/lam/seed_${item.seed}
      - reports/timings/lam_seed${item.seed}.json:
          cache: false
    metrics:
      - reports/metrics/lam/seed_${item.seed}.json:
          cache: false
    plots:
      - reports/lam/seed_${item.seed}/plots/metrics:
          cache: false
          x: step

  decoder:
    matrix:
      seed: ${seeds}
      n: ${labelled.n_trajectories}
    cmd: python -m dtla.stages.decoder --seed ${item.seed} --n-labelled ${item.n}
    deps:
      - data/params_valid.txt
      - data/dataset
      - data/lam/seed_${item.seed}
      - src/dtla/models/encoder.py
      - src/dtla/models/inverse_dynamics.py
      - src/dtla/models/lam.py
      - src/dtla/models/mlp.py
      - src/dtla/models/observation.py
      - src/dtla/models/quantiser.py
      - src/dtla/training/action_models.py
      - src/dtla/training/checkpoints.py
      - src/dtla/training/lam.py
      - src/dtla/stages/table1_outputs.py
      - src/dtla/stages/action_stage.py
      - src/dtla/stages/decoder.py
    params:
      - device
      - labelled
      - decoder
    outs:
      - data/decoder/seed_${item.seed}_n${item.n}
      - reports/timings/decoder_seed${item.seed}_n${item.n}.json:
          cache: false
    metrics:
      - reports/metrics/table1/decoder_seed${item.seed}_n${item.n}.json:
          cache: false

  idm:
    matrix:
      seed: ${seeds}
      n: ${labelled.n_trajectories}
    cmd: python -m dtla.stages.idm --seed ${item.seed} --n-labelled ${item.n}
    deps:
      - data/params_valid.txt
      - data/dataset
      - src/dtla/models/encoder.py
      - src/dtla/models/inverse_dynamics.py
      - src/dtla/models/mlp.py
      - src/dtla/models/observation.py
      - src/dtla/training/action_models.py
      - src/dtla/training/checkpoints.py
      - src/dtla/stages/table1_outputs.py
      - src/dtla/stages/action_stage.py
      - src/dtla/stages/idm.py
    params:
      - device
      - labelled
      - idm
    outs:
      - data/idm/seed_${item.seed}_n${item.n}
      - reports/timings/idm_seed${item.seed}_n${item.n}.json:
          cache: false
    metrics:
      - reports/metrics/table1/idm_seed${item.seed}_n${item.n}.json:
          cache: false

  report:
    cmd: python -m dtla.stages.report
    deps:
      - data/params_valid.txt
      - reports/metrics/table1
      - reports/metrics/lam
      - src/dtla/report
      - src/dtla/stages/table1_outputs.py
      - src/dtla/stages/report.py
    params:
      - seeds
    outs:
      - reports/results.csv:
          cache: false
      - reports/tables.md:
          cache: false
      - reports/figures/latent_actions.png:
          cache: false
      - reports/figures/lam_curves.png:
          cache: false
