"""Stage ``decoder@<n>``: the action decoder p(a | z) on each seed's LAM (paper Algorithm 1, lines 9-14).

Each seed's n labelled trajectories (of its own dataset) are labelled with latents by ``data/lam/seed_<seed>/model.pt``,
and an MLP learns the true action from the latent (``decoder.latent``: the quantised code,
as in Algorithm 1, or the latent before quantisation). Scored on the held-out transitions of
both envs (Table 1); also records which true actions each latent code stands for there, and
which of those codes no labelled training transition carries (``codes_without_labels``: the
decoder's action for them is a guess; docs/deviations.md).
``--no-prior-codes K`` (stage ``decoder_no_prior@<K>-<n>``): the same on the vanilla LAM of K codes.
``--replicates all`` (both stages in the DAG): the seeds of ``claims.seeds`` too, beside those of ``seeds``.
"""

from __future__ import annotations

import torch

from dtla.config import resolve_device
from dtla.envs import N_ACTIONS
from dtla.models.mlp import ActionDecoder
from dtla.stages import run_stage
from dtla.stages.action_stage import SeedModel, load_table1_data, parse_grid_point, run_table1_stage, score
from dtla.training.action_models import code_action_counts, codes_without_labels, fit_classifier
from dtla.training.loading import label, load_lam


@run_stage
def main() -> None:
    params, n_labelled, variant, lists = parse_grid_point(__doc__.splitlines()[0], on="lam")
    layouts = lists.layouts(params)
    config, labelled = params.decoder, params.labelled
    resolve_device(params.device)  # validated; the decoder is small enough for the CPU

    def job(seed: int) -> SeedModel:
        lam = load_lam(seed, variant, layouts[seed])
        train, validation, tests, n_dataset = load_table1_data(n_labelled, labelled, seed, layouts[seed])
        train_z, train_codes = label(lam, train, config.latent)
        validation_z, _ = label(lam, validation, config.latent)
        test_inputs, code_counts, unlabelled = {}, {}, {}
        for env, test in tests.items():
            test_z, codes = label(lam, test, config.latent)
            test_inputs[env] = [test_z]
            code_counts[env] = code_action_counts(codes, test.actions.numpy(), N_ACTIONS)
            unlabelled[env] = codes_without_labels(train_codes, codes)
        torch.manual_seed(seed)
        decoder = ActionDecoder(lam.config.code_dim, config.hidden_sizes, N_ACTIONS)
        decoder.fit_standardisation(train_z)
        fit = fit_classifier(decoder, [train_z], train.actions, [validation_z], validation.actions,
                             labelled, config.learning_rate, seed)
        return score("decoder", variant, seed, n_labelled, fit, {"latent_dim": lam.config.code_dim, **config.model_dump()},
                     test_inputs, tests, len(train), len(validation), n_unlabelled=n_dataset,
                     extra={"code_action_counts": code_counts, "codes_without_labels": unlabelled})

    run_table1_stage("decoder", params, n_labelled, variant, job, lists)


if __name__ == "__main__":
    main()
