"""What the ``decoder`` and ``idm`` stages share: Table 1's protocol around one model.

Both stages take the seed's n labelled trajectories of ``data/dataset/seed_<s>/train.npz`` (split
train / validation by :func:`dtla.training.action_models.labelled_split`), fit one model by
the same rule, and score it on every transition of the held-out prompt files of both envs
(``data/dataset/seed_<s>/prompts_<env>.npz``: trajectories of held-out tasks, never trained on).
Each stage is one n and fits every seed (``labelled.num_workers`` at a time); it writes
``data/<kind>/n<n>/seed_<s>.pt`` and ``reports/metrics/table1/<kind>_n<n>/seed_<s>.json``; the
no-prior twins (``decoder_no_prior@<K>-<n>``, ``idm_no_prior@<n>``) write the paths of their
:class:`~dtla.training.outputs.Variant`. ``--replicates all`` (every Table 1 stage of the DAG): the seeds of ``claims.seeds`` too, side by
side with those of ``seeds``, each on its own data, in the same layout under ``data/claims`` and
``reports/metrics/claims``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import torch
from torch import nn

from dtla.atomic import atomic_dir, write_json
from dtla.config import LabelledConfig, Params, load_params, resolve_device
from dtla.envs import ENV_NAMES
from dtla.training import outputs as out
from dtla.training.action_models import FitResult, TransitionSet, accuracy, labelled_split
from dtla.training.checkpoints import save_checkpoint
from dtla.training.parallel import map_jobs


# Table 1's method names in reports/results.csv.
METHODS = {"decoder": "lam_decoder", "idm": "vpt_idm"}


def parse_grid_point(description: str, on: str) -> tuple[Params, int, out.Variant, out.SeedLists]:
    """``--n-labelled``, the variant (``on``: see :func:`outputs.add_variant_argument`) and the seed
    lists (``--replicates``; ``params.seeds`` is every seed they hold) from the command line, checked
    against params.yaml (n of ``labelled.n_trajectories``, K of ``no_prior.lam_num_codes``)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--n-labelled", type=int, required=True)
    out.add_variant_argument(parser, on)
    out.add_replicates_argument(parser)
    args = parser.parse_args()
    lists = out.replicates_from(args)
    params = out.replicate_params(load_params(), lists)
    out.check_in_grid("n-labelled", args.n_labelled, params.labelled.n_trajectories)
    variant = out.variant_from(args, lambda: params.no_prior.lam_num_codes)
    return params, args.n_labelled, variant, lists


def load_table1_data(
    n_labelled: int, config: LabelledConfig, seed: int, replicates: out.Replicates = out.BASE,
) -> tuple[TransitionSet, TransitionSet, dict[str, TransitionSet], int]:
    """(train, validation) labelled transitions of the seed's split, each env's test set, and
    the number of trajectories in the dataset (the LAM's unlabelled data), all of the seed's own replicate."""
    store = out.train_store(seed, replicates)
    tests = {env: TransitionSet.from_store(out.prompt_store(env, seed, replicates)) for env in ENV_NAMES}
    split = labelled_split(len(store), n_labelled, config.validation_fraction, seed)
    train = TransitionSet.from_store(store.select(split.train))
    validation = TransitionSet.from_store(store.select(split.validation))
    return train, validation, tests, len(store)


@dataclass
class SeedModel:
    """One seed's fitted model and its metrics, handed back by a seed's job."""

    seed: int
    model_config: dict
    state_dict: dict[str, torch.Tensor]
    metrics: dict


def score(
    kind: str,
    variant: out.Variant,
    seed: int,
    n_labelled: int,
    fit: FitResult,
    model_config: dict,
    test_inputs: dict[str, Sequence[torch.Tensor]],
    tests: dict[str, TransitionSet],
    n_train: int,
    n_validation: int,
    n_unlabelled: int | None = None,
    extra: dict | None = None,
) -> SeedModel:
    """Score on each env's held-out transitions: the seed's model and its metrics."""
    scores = {env: accuracy(fit.model, test_inputs[env], tests[env].actions) for env in tests}
    # Tidy rows of reports/results.csv (the report stage only gathers them).
    results = [
        {"table": 1, "method": METHODS[kind], "env": env, "n_labelled": n_labelled,
         "n_unlabelled": n_unlabelled, "seed": seed, "metric": "accuracy", "value": value,
         "variant": variant.name}
        for env, value in scores.items()
    ]
    state = {name: tensor.detach().cpu() for name, tensor in fit.model.state_dict().items()}
    return SeedModel(seed, model_config, state, {
        "kind": kind,
        "variant": variant.name,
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


def run_table1_stage(kind: str, params: Params, n_labelled: int, variant: out.Variant,
                     job: Callable[[int], SeedModel], lists: out.SeedLists = out.SEEDS) -> None:
    """Fit every seed's model side by side (``labelled.num_workers``); write the models and the
    metrics of each seed list under its root, each folder atomically."""
    started = time.perf_counter()
    results = map_jobs(job, params.seeds, params.labelled.num_workers, resolve_device(params.device))
    for replicates, kept in out.by_list(lists, lists.layouts(params), results, lambda result: result.seed):
        with atomic_dir(out.action_model_dir(kind, n_labelled, variant, replicates)) as folder:
            for result in kept:
                save_checkpoint(folder / out.action_model(kind, result.seed, n_labelled, variant).name, kind,
                                result.model_config, result.state_dict)
        with atomic_dir(out.table1_metrics_dir(kind, n_labelled, variant, replicates)) as folder:
            for result in kept:
                write_json(folder / out.table1_metrics(kind, result.seed, n_labelled, variant).name, result.metrics)
    for result in results:
        m = result.metrics
        summary = ", ".join(f"{env} {value:.4f}" for env, value in m["accuracy"].items())
        print(f"{kind}{variant.suffix()}@{n_labelled} seed {result.seed}: {m['train_transitions']} + {m['validation_transitions']} "
              f"labelled transitions, best step {m['best_step']}/{m['steps_run']}, held-out accuracy {summary}")
    print(f"{kind}{variant.suffix()}@{n_labelled}: {time.perf_counter() - started:.0f} s, {len(results)} seeds -> "
          + ", ".join(str(out.action_model_dir(kind, n_labelled, variant, each)) for each in lists.lists))
