"""What the policy stages share: their grid point, the seed's data subset, the frozen models
they build on, running the seeds side by side, and writing one grid point's outputs.

Each policy stage is one grid point (method, N[, L]) of Tables 3-5 and trains every seed
(``policies.num_workers`` at a time). It writes ``data/policies/<name>/seed_<s>.pt`` (the
final checkpoint) and ``reports/metrics/policies/<name>.json``: the subsets, each seed's
evaluation curve and summary, and the tidy ``"results"`` rows of ``reports/results.csv``.
``--replicates all`` (every BC, VPT-BC and LA-policy stage of the DAG: Tables 3-4's cells) trains
the seeds of ``claims.seeds`` too, side by side with those of ``seeds``; ``--replicates claims`` (the
stages ``prompt_dtla_claims@<N>``) those alone. A list's files take the same layout under
``data/claims`` and ``reports/metrics/claims`` (one metrics file per grid point and list).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import torch

from dtla.atomic import atomic_dir, write_json
from dtla.config import Params, load_params, resolve_device
from dtla.data.subsets import policy_subset
from dtla.data.trajectories import TrajectoryStore
from dtla.training import outputs as out
from dtla.training.augmentation import HeldoutRooms
from dtla.training.checkpoints import save_checkpoint
from dtla.training.evaluation import EvaluationPlan, evaluation_plan
from dtla.training.parallel import map_jobs
from dtla.training.policies import train_policy_mlp


def parse_grid_point(description: str, labelled: bool, on: str | None = None,
                     extra: Callable[[argparse.ArgumentParser], None] | None = None,
                     ) -> tuple[Params, int, int | None, out.Variant, argparse.Namespace]:
    """``--n-unlabelled`` (and ``--n-labelled``, and the no-prior switch of a stage built ``on``
    the LAM or the IDM, see :func:`outputs.add_variant_argument`) from the command line; a no-prior
    K is checked against ``no_prior.policy_num_codes``; ``--replicates`` picks the seed lists
    (``params.seeds`` is every seed they hold: :func:`outputs.replicate_params`; ``outputs.replicates_from(args)``)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--n-unlabelled", type=int, required=True)
    if labelled:
        parser.add_argument("--n-labelled", type=int, required=True)
    if on is not None:
        out.add_variant_argument(parser, on)
    out.add_replicates_argument(parser)
    if extra is not None:
        extra(parser)
    args = parser.parse_args()
    params = out.replicate_params(load_params(), out.replicates_from(args))
    variant = out.variant_from(args, lambda: params.no_prior.policy_num_codes)
    return params, args.n_unlabelled, getattr(args, "n_labelled", None), variant, args


@dataclass(frozen=True)
class MLPStage:
    """What a BC / VPT-BC / LA-policy stage needs before its seeds run: its grid point (checked),
    the training data, the device and the budget whose evaluation plan each seed gets (:meth:`plan`)."""

    params: Params
    n_unlabelled: int
    n_labelled: int | None
    variant: out.Variant
    stores: dict[int, TrajectoryStore]  # each seed's own training trajectories (its replicate)
    device: str
    train_steps: int
    lists: out.SeedLists = out.SEEDS
    layouts: dict[int, out.Replicates] = field(default_factory=dict)  # seed -> the list holding its files

    @staticmethod
    def from_command_line(description: str, labelled: bool, on: str | None = None) -> MLPStage:
        params, n_unlabelled, n_labelled, variant, args = parse_grid_point(description, labelled, on)
        lists = out.replicates_from(args)
        check_grid(params, n_unlabelled, out.grid_for(lists, lambda: params.policies.n_unlabelled,
                                                      lambda: params.claims.n_unlabelled), n_labelled, lists)
        layouts = lists.layouts(params)
        return MLPStage(params, n_unlabelled, n_labelled, variant, train_stores(params, layouts),
                        resolve_device(params.device), params.policy_mlp.steps_for(n_unlabelled), lists, layouts)

    def plan(self, seed: int) -> EvaluationPlan:
        """Replicate ``seed``'s evaluation episodes, the same for every method of the replicate."""
        return evaluation_plan(self.params, self.train_steps, seed)

    def train(self, data: SubsetData, targets: torch.Tensor, seed: int,
              on_checkpoint: Callable[[int, torch.nn.Module], None]) -> torch.nn.Module:
        """The shared MLP recipe (``policy_mlp``) on the subset's observations -> ``targets``."""
        return train_policy_mlp(data.observations, targets, self.params.policy_mlp, seed,
                                self.plan(seed).checkpoint_steps, on_checkpoint, HeldoutRooms.of(self.params.env), self.device)

    def seed_result(self, seed: int, kind: str, model: torch.nn.Module, data: SubsetData,
                    evaluations: dict[int | None, dict], extra: dict[str, Any] | None = None) -> SeedResult:
        return SeedResult(seed, kind, self.params.policy_mlp.model_dump(), cpu_state(model), data.summary(),
                          evaluations, extra or {})

    def run(self, stage: str, job: Callable[[int], SeedResult]) -> None:
        run_policy_stage(stage, self.params, self.n_unlabelled, self.n_labelled, job, self.variant, self.lists)


def check_grid(params: Params, n_unlabelled: int, allowed_n: list[int], n_labelled: int | None = None,
               lists: out.SeedLists = out.SEEDS) -> None:
    """The grid point against params.yaml: N in ``allowed_n``; L in ``policies.n_labelled`` (the
    claims' own stages: ``policies.table5_n_labelled``)."""
    out.check_in_grid("n-unlabelled", n_unlabelled, allowed_n)
    if n_labelled is not None:
        out.check_in_grid("n-labelled", n_labelled, out.grid_for(
            lists, lambda: params.policies.n_labelled, lambda: [params.policies.table5_n_labelled]))


@dataclass
class SubsetData:
    """The seed's N trajectories of its own ``train.npz`` and their transitions."""

    store: TrajectoryStore
    observations: np.ndarray  # (M, 9, 9, 3) o_t of each transition
    next_observations: np.ndarray  # (M, 9, 9, 3) o_t+1

    def summary(self) -> dict[str, int]:
        return {"trajectories": len(self.store), "tasks": int(len(np.unique(self.store.task_index))),
                "transitions": len(self.observations)}


def load_subset(store: TrajectoryStore, params: Params, seed: int, n_unlabelled: int) -> SubsetData:
    """One subset per (seed, N), the same for every method (:mod:`dtla.data.subsets`)."""
    subset = store.select(policy_subset(store.task_index, n_unlabelled, seed, params.policies.min_trajectories_per_task))
    starts, nexts = subset.observations_only().transition_indices()
    return SubsetData(subset, subset.observations[starts], subset.observations[nexts])


@dataclass
class SeedResult:
    """What one seed's job hands back to the stage."""

    seed: int
    model_kind: str
    model_config: dict[str, Any]
    state_dict: dict[str, torch.Tensor]
    subset: dict[str, int]
    # Evaluator summaries, keyed by the L of the decoder / IDM used (None: no labels).
    evaluations: dict[int | None, dict]
    extra: dict[str, Any] = field(default_factory=dict)


RESULT_METRICS = ("best_return", "final_return", "best_fraction_of_optimal", "final_fraction_of_optimal",
                  "best_test_return", "best_test_fraction_of_optimal", "final_return_wrong_prompt", "final_return_no_prompt",
                  "teacher_forced_code_accuracy", "teacher_forced_action_accuracy")


def result_rows(stage: str, n_unlabelled: int, result: SeedResult, variant: out.Variant) -> list[dict[str, Any]]:
    method, table = out.POLICY_STAGES[stage]
    rows = []
    for n_labelled, summary in result.evaluations.items():
        for env, scores in summary["envs"].items():
            rows += [{"table": table, "method": method, "env": env, "n_labelled": n_labelled,
                      "n_unlabelled": n_unlabelled, "seed": result.seed, "metric": metric, "value": scores[metric],
                      "variant": variant.name}
                     for metric in RESULT_METRICS if scores.get(metric) is not None]
    return rows


def run_policy_stage(
    stage: str, params: Params, n_unlabelled: int, n_labelled: int | None, job: Callable[[int], SeedResult],
    variant: out.Variant = out.DEFAULT, lists: out.SeedLists = out.SEEDS,
) -> None:
    """Run ``job`` for every seed side by side; write each seed list's models and metrics under its
    root, atomically."""
    started = time.perf_counter()
    results = map_jobs(job, params.seeds, *policy_workers(params))
    for replicates, kept in out.by_list(lists, lists.layouts(params), results, lambda result: result.seed):
        model_dir = out.policy_model(stage, n_unlabelled, n_labelled, 0, variant, replicates).parent
        with atomic_dir(model_dir) as folder:
            for result in kept:
                save_checkpoint(folder / f"seed_{result.seed}.pt", result.model_kind, result.model_config,
                                result.state_dict)
        write_json(out.policy_metrics(stage, n_unlabelled, n_labelled, variant, replicates), {
            "stage": stage,
            "variant": variant.name,
            "n_unlabelled": n_unlabelled,
            "n_labelled": n_labelled,
            "seeds": {str(r.seed): {"subset": r.subset, "evaluations": {str(k): v for k, v in r.evaluations.items()},
                                    **r.extra} for r in kept},
            "results": [row for result in kept for row in result_rows(stage, n_unlabelled, result, variant)],
        })
    rows = [row for result in results for row in result_rows(stage, n_unlabelled, result, variant)]
    finals = {}
    for row in rows:
        if row["metric"] == "final_return":
            finals.setdefault((row["env"], row["n_labelled"]), []).append(row["value"])
    summary = ", ".join(f"{env}{'' if l is None else f' L={l}'} {np.mean(v):.3f}" for (env, l), v in finals.items())
    print(f"{out.policy_stage_name(stage, n_unlabelled, n_labelled, variant)}{lists.stage_suffix()}: "
          f"{time.perf_counter() - started:.0f} s, "
          f"{len(results)} seeds; final return (mean over seeds) {summary}")


def policy_workers(params: Params) -> tuple[int | str, str]:
    """The processes for a grid point's seeds and the device they train on: ``map_jobs``'s
    ``workers`` and ``device`` (spawned processes on CUDA)."""
    return params.policies.num_workers, resolve_device(params.device)


def cpu_state(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    """The model's state on the CPU (checkpoints are device-free)."""
    return {name: tensor.detach().cpu() for name, tensor in model.state_dict().items()}


def train_stores(params: Params, layouts: dict[int, out.Replicates]) -> dict[int, TrajectoryStore]:
    """Every seed's training trajectories (``layouts``: seed -> its list), read before any seed
    trains (a missing file stops the stage first)."""
    return {seed: out.train_store(seed, layouts[seed]) for seed in params.seeds}
