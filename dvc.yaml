# The paper's pipeline, one stage per module in src/dtla/stages/.
# Each stage lists exactly the params sections it reads, so only what depends on a changed
# value reruns. Every stage still validates the whole params.yaml before it starts.
stages:
  tasks_figure:
    cmd: python -m dtla.stages.tasks_figure
    deps:
      - src/dtla/envs
      - src/dtla/stages/tasks_figure.py
    outs:
      - reports/figures/tasks.png:
          cache: false

  expert:
    cmd: python -m dtla.stages.expert
    deps:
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
    plots:
      - reports/expert/plots/metrics:
          cache: false
          x: step

  dataset:
    cmd: python -m dtla.stages.dataset
    deps:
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
