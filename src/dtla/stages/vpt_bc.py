"""Stage ``vpt_bc@<L>-<N>``: VPT-BC (Baker et al. 2022; Table 3).

The seed's VPT IDM trained on L labelled trajectories (stage ``idm@<seed>-<L>``) labels the
N unlabelled trajectories with actions; then BC on those labels, with the same MLP and
recipe as ``bc``. Also records how many of the IDM's labels are right (the subset's true
actions are used for nothing else). ``--no-prior`` (stage ``vpt_bc_no_prior@<L>-<N>``): on the
plain VPT IDM's labels (``idm_no_prior@<L>``). ``--replicates all`` (both stages in the DAG):
the seeds of ``claims.seeds`` too, beside those of ``seeds``.
"""

from __future__ import annotations

import torch

from dtla.stages import run_stage
from dtla.stages.policy_stage import MLPStage, SeedResult, load_subset
from dtla.training.action_models import predict
from dtla.training.evaluation import Evaluator
from dtla.training.loading import load_idm
from dtla.training.policies import MLPPolicy


@run_stage
def main() -> None:
    stage = MLPStage.from_command_line(__doc__.splitlines()[0], labelled=True, on="idm")

    def job(seed: int) -> SeedResult:
        data = load_subset(stage.stores[seed], stage.params, seed, stage.n_unlabelled)
        idm = load_idm(seed, stage.n_labelled, stage.variant, stage.layouts[seed])
        labels = predict(idm, [torch.from_numpy(data.observations), torch.from_numpy(data.next_observations)])
        label_accuracy = float((labels.numpy() == data.store.actions).mean())
        evaluator = Evaluator(stage.plan(seed), lambda model, env, specs, prompt: MLPPolicy(model))
        model = stage.train(data, labels, seed, evaluator)
        return stage.seed_result(seed, "vpt_bc", model, data, {stage.n_labelled: evaluator.summary()},
                                 {"idm_label_accuracy": label_accuracy})

    stage.run("vpt_bc", job)


if __name__ == "__main__":
    main()
