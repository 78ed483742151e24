"""Stage ``la_policy@<N>``: train the Latent Action Policy (LAPO-style; Table 4).

The seed's LAM (trained on all 10k trajectories) labels the N trajectories with latents
(``decoder.latent``: the same kind of latent the action decoders were trained on); the MLP
of ``bc`` regresses the latent from the observation (MSE, as LAPO). The latent policy does
not depend on L, so one is trained per seed, and its ``policies.eval_checkpoints``
checkpoints are kept (``data/policies/la_policy_n<N>/seed_<s>_checkpoints.pt``): stage
``la_policy_eval@<L>-<N>`` scores them with the decoder of L. Training apart from the
evaluation per L, each stage depends on exactly the models it loads. ``--no-prior-codes K``
(stage ``la_policy_no_prior@<K>-<N>``): the same on the vanilla LAM of K codes. ``--replicates all``
(both stages in the DAG): the seeds of ``claims.seeds`` too, beside those of ``seeds``, each list's
checkpoints under its root.
"""

from __future__ import annotations

import time

import torch

from dtla.atomic import atomic_dir
from dtla.config import resolve_device
from dtla.stages import run_stage
from dtla.training import outputs as out
from dtla.stages.policy_stage import cpu_state, load_subset, parse_grid_point, policy_workers, train_stores
from dtla.training.action_models import TransitionSet
from dtla.training.augmentation import HeldoutRooms
from dtla.training.checkpoints import save_checkpoint
from dtla.training.evaluation import checkpoint_steps
from dtla.training.loading import label, load_lam
from dtla.training.parallel import map_jobs
from dtla.training.policies import train_policy_mlp


@run_stage
def main() -> None:
    params, n_unlabelled, _, variant, args = parse_grid_point(__doc__.splitlines()[0], labelled=False, on="lam")
    lists = out.replicates_from(args)
    out.check_in_grid("n-unlabelled", n_unlabelled, out.grid_for(lists, lambda: params.policies.n_unlabelled,
                                                                  lambda: params.claims.n_unlabelled))
    layouts = lists.layouts(params)
    config = params.policy_mlp
    steps = checkpoint_steps(config.steps_for(n_unlabelled), params.policies.eval_checkpoints)
    stores = train_stores(params, layouts)
    started = time.perf_counter()

    def job(seed: int) -> dict[str, dict[str, torch.Tensor]]:
        data = load_subset(stores[seed], params, seed, n_unlabelled)
        transitions = TransitionSet(torch.from_numpy(data.observations), torch.from_numpy(data.next_observations),
                                    torch.zeros(len(data.observations), dtype=torch.long))
        latents, _ = label(load_lam(seed, variant, layouts[seed]), transitions, params.decoder.latent)
        kept: dict[str, dict[str, torch.Tensor]] = {}

        def keep(step: int, model: torch.nn.Module) -> None:
            # A copy: the optimiser updates the parameters in place after this checkpoint.
            kept[str(step)] = {name: tensor.clone() for name, tensor in cpu_state(model).items()}

        train_policy_mlp(data.observations, latents, config, seed, steps, keep, HeldoutRooms.of(params.env),
                         resolve_device(params.device))
        return kept

    results = dict(zip(params.seeds, map_jobs(job, params.seeds, *policy_workers(params))))
    for replicates, seeds in out.by_list(lists, layouts, params.seeds, int):
        with atomic_dir(out.la_policy_checkpoints(n_unlabelled, 0, variant, replicates).parent) as folder:
            for seed in seeds:
                save_checkpoint(folder / out.la_policy_checkpoints(n_unlabelled, seed, variant).name,
                                "la_policy_checkpoints", config.model_dump(), results[seed])
    print(f"la_policy{variant.suffix()}@{n_unlabelled}: {time.perf_counter() - started:.0f} s, {len(results)} seeds x "
          f"{len(steps)} checkpoints -> " + ", ".join(
              str(out.la_policy_checkpoints(n_unlabelled, 0, variant, each).parent) for each in lists.lists))


if __name__ == "__main__":
    main()
