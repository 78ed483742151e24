"""Stage ``la_policy_eval@<L>-<N>``: the Latent Action Policy scored with the decoder of L (Table 4).

Each checkpoint of ``la_policy@<N>`` (one latent policy per seed) acts through the decoder
of ``decoder@<L>`` (its latent snapped to the nearest code, then decoded to an action),
on the evaluation protocol of every policy (paper A.2). Writes the grid point's results as
every policy stage does (``data/policies/la_policy_l<L>_n<N>``: the final models).
``--no-prior-codes K`` (stage ``la_policy_eval_no_prior@<K>-<L>-<N>``): the vanilla LAM's policy and decoders.
``--replicates all`` (both stages in the DAG): the seeds of ``claims.seeds`` too, beside those of ``seeds``.
"""

from __future__ import annotations

from dtla.models.policy import ObservationMLP
from dtla.stages import run_stage
from dtla.training import outputs as out
from dtla.stages.policy_stage import MLPStage, SeedResult, load_subset
from dtla.training.checkpoints import load_checkpoint
from dtla.training.evaluation import Evaluator
from dtla.training.loading import load_decoder
from dtla.training.policies import MLPPolicy


@run_stage
def main() -> None:
    stage = MLPStage.from_command_line(__doc__.splitlines()[0], labelled=True, on="lam")
    config = stage.params.policy_mlp

    def job(seed: int) -> SeedResult:
        data = load_subset(stage.stores[seed], stage.params, seed, stage.n_unlabelled)
        kept = load_checkpoint(out.la_policy_checkpoints(stage.n_unlabelled, seed, stage.variant, stage.layouts[seed]),
                               "la_policy_checkpoints")
        decoder = load_decoder(seed, stage.n_labelled, stage.variant, stage.layouts[seed])
        plan = stage.plan(seed)
        evaluator = Evaluator(plan, lambda model, env, specs, prompt: MLPPolicy(model, decoder))
        for step in plan.checkpoint_steps:
            state = kept["state_dict"][str(step)]
            model = ObservationMLP(config.hidden_sizes, state["latents.mean"].shape[0], config.dropout, latent=True)
            model.load_state_dict(state)
            evaluator(step, model.eval())
        return stage.seed_result(seed, "la_policy", evaluator.last_model, data,
                                 {stage.n_labelled: evaluator.summary()})

    stage.run("la_policy", job)


if __name__ == "__main__":
    main()
