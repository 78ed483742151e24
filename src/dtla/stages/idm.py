"""Stage ``idm@<n>``: the VPT inverse dynamics model (Baker et al. 2022), Table 1's baseline.

The same network as the LAM's IDM (:class:`dtla.models.inverse_dynamics.TransitionEncoder`,
the Table 2 encoder with the same input and invariances), ending in 6 action logits instead
of a latent, trained on (o_t, o_t+1) -> a_t of the same n labelled trajectories, with the same
split and checkpoint rule as the decoder, and scored on the same held-out transitions.
``--no-prior`` (stage ``idm_no_prior@<n>``): the plain network (``invariant_idm: false``), the
vanilla LAM's IDM network, for the fair pairing without the prior. ``--replicates all``
(both stages in the DAG): the seeds of ``claims.seeds`` too, beside those of ``seeds``.
"""

from __future__ import annotations

import torch

from dtla.config import resolve_device
from dtla.envs import N_ACTIONS
from dtla.models.inverse_dynamics import TransitionEncoder
from dtla.stages import run_stage
from dtla.stages.action_stage import SeedModel, load_table1_data, parse_grid_point, run_table1_stage, score
from dtla.training.action_models import fit_classifier


@run_stage
def main() -> None:
    params, n_labelled, variant, lists = parse_grid_point(__doc__.splitlines()[0], on="idm")
    layouts = lists.layouts(params)
    config, labelled = params.idm, params.labelled
    if not variant.prior:
        config = config.model_copy(update={"invariant_idm": False})
    device = resolve_device(params.device)

    def job(seed: int) -> SeedModel:
        train, validation, tests, _ = load_table1_data(n_labelled, labelled, seed, layouts[seed])
        torch.manual_seed(seed)
        model = TransitionEncoder(
            config.encoder.channels, config.encoder.kernel_sizes, config.embedding_dim, config.hidden_sizes,
            N_ACTIONS, config.idm_input, config.invariant_idm,
        ).to(device)
        fit = fit_classifier(model, [train.obs.to(device), train.next_obs.to(device)], train.actions.to(device),
                             [validation.obs.to(device), validation.next_obs.to(device)],
                             validation.actions.to(device), labelled, config.learning_rate, seed)
        fit.model.cpu()
        test_inputs = {env: [t.obs, t.next_obs] for env, t in tests.items()}
        return score("idm", variant, seed, n_labelled, fit, config.model_dump(), test_inputs, tests, len(train), len(validation))

    run_table1_stage("idm", params, n_labelled, variant, job, lists)


if __name__ == "__main__":
    main()
