"""Stage ``bc@<N>``: behaviour cloning on the true actions of N trajectories (Table 5, Figure 2).

The only method that sees the subset's actions: the MLP of :mod:`dtla.models.policy` learns
o_t -> a_t by cross-entropy; evaluated by rollouts as in paper A.2.
"""

from __future__ import annotations

import torch

from dtla.config import resolve_device
from dtla.stages import run_stage
from dtla.stages.policy_stage import SeedResult, check_grid, load_subset, parse_grid_point, run_policy_stage, train_store, cpu_state
from dtla.training.evaluation import Evaluator, evaluation_plan
from dtla.training.policies import MLPPolicy, train_policy_mlp


@run_stage
def main() -> None:
    params, n_unlabelled, _ = parse_grid_point(__doc__.splitlines()[0], labelled=False)
    check_grid(params, n_unlabelled, params.policies.n_unlabelled)
    config = params.policy_mlp
    store = train_store()
    device = resolve_device(params.device)
    plan = evaluation_plan(params, config.steps_for(n_unlabelled))

    def job(seed: int) -> SeedResult:
        data = load_subset(store, params, seed, n_unlabelled)
        actions = torch.from_numpy(data.store.actions.astype("int64"))
        evaluator = Evaluator(plan, lambda model, env, specs, prompt: MLPPolicy(model))
        model = train_policy_mlp(data.observations, actions, config, seed, plan.checkpoint_steps, evaluator,
                                 device)
        return SeedResult(seed, "bc", config.model_dump(), cpu_state(model), data.summary(),
                          {None: evaluator.summary()})

    run_policy_stage("bc", params, n_unlabelled, None, job)


if __name__ == "__main__":
    main()
