"""Stage ``vpt_bc@<L>-<N>``: VPT-BC (Baker et al. 2022; Table 3).

The seed's VPT IDM trained on L labelled trajectories (stage ``idm@<seed>-<L>``) labels the
N unlabelled trajectories with actions; then BC on those labels, with the same MLP and
recipe as ``bc``. Also records how many of the IDM's labels are right (the subset's true
actions are used for nothing else).
"""

from __future__ import annotations

import torch

from dtla.config import resolve_device
from dtla.stages import run_stage
from dtla.stages.policy_stage import (SeedResult, check_grid, load_idm, load_subset, parse_grid_point,
                                      run_policy_stage, train_store, cpu_state)
from dtla.training.action_models import predict
from dtla.training.evaluation import Evaluator, evaluation_plan
from dtla.training.policies import MLPPolicy, train_policy_mlp


@run_stage
def main() -> None:
    params, n_unlabelled, n_labelled = parse_grid_point(__doc__.splitlines()[0], labelled=True)
    check_grid(params, n_unlabelled, params.policies.n_unlabelled, n_labelled)
    config = params.policy_mlp
    store = train_store()
    device = resolve_device(params.device)
    plan = evaluation_plan(params, config.steps_for(n_unlabelled))

    def job(seed: int) -> SeedResult:
        data = load_subset(store, params, seed, n_unlabelled)
        idm = load_idm(seed, n_labelled)
        labels = predict(idm, [torch.from_numpy(data.observations), torch.from_numpy(data.next_observations)])
        label_accuracy = float((labels.numpy() == data.store.actions).mean())
        evaluator = Evaluator(plan, lambda model, env, specs, prompt: MLPPolicy(model))
        model = train_policy_mlp(data.observations, labels, config, seed, plan.checkpoint_steps, evaluator,
                                 device)
        return SeedResult(seed, "vpt_bc", config.model_dump(), cpu_state(model), data.summary(),
                          {n_labelled: evaluator.summary()}, {"idm_label_accuracy": label_accuracy})

    run_policy_stage("vpt_bc", params, n_unlabelled, n_labelled, job)


if __name__ == "__main__":
    main()
