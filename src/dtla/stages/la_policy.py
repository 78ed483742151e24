"""Stage ``la_policy@<N>``: the Latent Action Policy (LAPO-style; Table 4).

The seed's LAM (trained on all 10k trajectories) labels the N trajectories with latents
(``decoder.latent``: the same kind of latent the action decoders were trained on); the MLP
of ``bc`` regresses the latent from the observation (MSE, as LAPO); at run time the decoder
of ``decoder@<seed>-<L>`` maps it to an action. The latent policy does not depend on L, so
one is trained per seed and evaluated with the decoder of every L in ``policies.n_labelled``.
"""

from __future__ import annotations

import torch

from dtla.stages import run_stage
from dtla.stages.decoder import label
from dtla.stages.policy_stage import MLPStage, SeedResult, load_decoder, load_lam, load_subset
from dtla.training.action_models import TransitionSet
from dtla.training.evaluation import Evaluator
from dtla.training.policies import MLPPolicy


@run_stage
def main() -> None:
    stage = MLPStage.from_command_line(__doc__.splitlines()[0], labelled=False)
    params = stage.params

    def job(seed: int) -> SeedResult:
        data = load_subset(stage.store, params, seed, stage.n_unlabelled)
        transitions = TransitionSet(torch.from_numpy(data.observations), torch.from_numpy(data.next_observations),
                                    torch.zeros(len(data.observations), dtype=torch.long))
        latents, _ = label(load_lam(seed), transitions, params.decoder.latent)
        decoders = {l: load_decoder(seed, l) for l in params.policies.n_labelled}
        evaluators = {l: Evaluator(stage.plan, lambda model, env, specs, prompt, d=d: MLPPolicy(model, d))
                      for l, d in decoders.items()}

        def on_checkpoint(step: int, model: torch.nn.Module) -> None:
            for evaluator in evaluators.values():
                evaluator(step, model)

        model = stage.train(data, latents, seed, on_checkpoint)
        return stage.seed_result(seed, "la_policy", model, data, {l: e.summary() for l, e in evaluators.items()})

    stage.run("la_policy", job)


if __name__ == "__main__":
    main()
