"""Stage ``la_policy@<N>``: the Latent Action Policy (LAPO-style; Table 4).

The seed's LAM (trained on all 10k trajectories) labels the N trajectories with latents
(``decoder.latent``: the same kind of latent the action decoders were trained on); the MLP
of ``bc`` regresses the latent from the observation (MSE, as LAPO); at run time the decoder
of ``decoder@<seed>-<L>`` maps it to an action. The latent policy does not depend on L, so
one is trained per seed and evaluated with the decoder of every L in ``policies.n_labelled``.
"""

from __future__ import annotations

import torch

from dtla.config import resolve_device
from dtla.stages import run_stage
from dtla.stages.decoder import label
from dtla.stages.policy_stage import (SeedResult, check_grid, load_decoder, load_lam, load_subset, parse_grid_point,
                                      run_policy_stage, train_store, cpu_state)
from dtla.training.action_models import TransitionSet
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
        transitions = TransitionSet(torch.from_numpy(data.observations), torch.from_numpy(data.next_observations),
                                    torch.zeros(len(data.observations), dtype=torch.long))
        latents, _ = label(load_lam(seed), transitions, params.decoder.latent)
        decoders = {l: load_decoder(seed, l) for l in params.policies.n_labelled}
        evaluators = {l: Evaluator(plan, lambda model, env, specs, prompt, d=d: MLPPolicy(model, d))
                      for l, d in decoders.items()}

        def on_checkpoint(step: int, model: torch.nn.Module) -> None:
            for evaluator in evaluators.values():
                evaluator(step, model)

        model = train_policy_mlp(data.observations, latents, config, seed, plan.checkpoint_steps, on_checkpoint,
                                 device)
        return SeedResult(seed, "la_policy", config.model_dump(), cpu_state(model), data.summary(),
                          {l: e.summary() for l, e in evaluators.items()})

    run_policy_stage("la_policy", params, n_unlabelled, None, job)


if __name__ == "__main__":
    main()
