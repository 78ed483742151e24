"""What the ``decoder`` and ``idm`` stages share: Table 1's protocol around one model.

Both stages take the seed's n labelled trajectories of ``data/dataset/train.npz`` (split
train / validation by :func:`dtla.training.action_models.labelled_split`), fit one model by
the same rule, and score it on every transition of the held-out prompt files of both envs
(``data/dataset/prompts_<env>.npz``: trajectories of held-out tasks, never trained on).
Each writes its model and ``reports/metrics/table1/<kind>_seed<s>_n<n>.json``.
"""

from __future__ import annotations

import argparse
import time
from typing import Callable, Sequence

import torch
from torch import nn

from dtla.atomic import write_json
from dtla.config import LabelledConfig, Params, Paths, load_params
from dtla.data.trajectories import TrajectoryStore
from dtla.envs import ENV_NAMES
from dtla.stages import outputs as out
from dtla.training.action_models import FitResult, TransitionSet, accuracy, labelled_split
from dtla.training.checkpoints import save_checkpoint


# Table 1's method names in reports/results.csv.
METHODS = {"decoder": "lam_decoder", "idm": "vpt_idm"}


def parse_grid_point(description: str) -> tuple[Params, int, int]:
    """``--seed`` and ``--n-labelled`` from the command line, checked against params.yaml."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--n-labelled", type=int, required=True)
    args = parser.parse_args()
    params = load_params()
    out.check_in_grid("seed", args.seed, params.seeds)
    out.check_in_grid("n-labelled", args.n_labelled, params.labelled.n_trajectories)
    return params, args.seed, args.n_labelled


def load_table1_data(
    n_labelled: int, config: LabelledConfig, seed: int
) -> tuple[TransitionSet, TransitionSet, dict[str, TransitionSet], int]:
    """(train, validation) labelled transitions of the seed's split, each env's test set, and
    the number of trajectories in the dataset (the LAM's unlabelled data)."""
    store = TrajectoryStore.load(Paths.train_trajectories)
    tests = {env: TransitionSet.from_store(TrajectoryStore.load(Paths.prompt_trajectories(env))) for env in ENV_NAMES}
    split = labelled_split(len(store), n_labelled, config.validation_fraction, seed)
    train = TransitionSet.from_store(store.select(split.train))
    validation = TransitionSet.from_store(store.select(split.validation))
    return train, validation, tests, len(store)


def finish(
    kind: str,
    seed: int,
    n_labelled: int,
    fit: FitResult,
    model_config: dict,
    test_inputs: dict[str, Sequence[torch.Tensor]],
    tests: dict[str, TransitionSet],
    n_train: int,
    n_validation: int,
    started: float,
    n_unlabelled: int | None = None,
    extra: dict | None = None,
) -> None:
    """Score on each env's held-out transitions; write the model and the metrics."""
    scores = {env: accuracy(fit.model, test_inputs[env], tests[env].actions) for env in tests}
    # Tidy rows of reports/results.csv (the report stage only gathers them).
    results = [
        {"table": 1, "method": METHODS[kind], "env": env, "n_labelled": n_labelled,
         "n_unlabelled": n_unlabelled, "seed": seed, "metric": "accuracy", "value": value}
        for env, value in scores.items()
    ]
    save_checkpoint(out.action_model(kind, seed, n_labelled), kind, model_config, fit.model.state_dict())
    write_json(out.table1_metrics(kind, seed, n_labelled), {
        "kind": kind,
        "seed": seed,
        "n_labelled": n_labelled,
        "train_transitions": n_train,
        "validation_transitions": n_validation,
        "best_step": fit.best_step,
        "steps_run": fit.steps_run,
        "validation_accuracy": fit.validation_accuracy,
        "accuracy": scores,
        "results": results,
        "test_transitions": {env: len(t) for env, t in tests.items()},
        **(extra or {}),
    })
    seconds = time.perf_counter() - started
    summary = ", ".join(f"{env} {value:.4f}" for env, value in scores.items())
    print(
        f"{kind}@{seed}-{n_labelled}: {seconds:.0f} s, {n_train} + {n_validation} labelled transitions, "
        f"best step {fit.best_step}/{fit.steps_run}, held-out accuracy {summary}"
    )
