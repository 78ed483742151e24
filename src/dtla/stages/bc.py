"""Stage ``bc@<N>``: behaviour cloning on the true actions of N trajectories (Table 5, Figure 2).

The only method that sees the subset's actions: the MLP of :mod:`dtla.models.policy` learns
o_t -> a_t by cross-entropy; evaluated by rollouts as in paper A.2. ``--replicates all``
(every ``bc@<N>`` of the DAG): the seeds of ``claims.seeds`` too, beside those of ``seeds``.
"""

from __future__ import annotations

import torch

from dtla.stages import run_stage
from dtla.stages.policy_stage import MLPStage, SeedResult, load_subset
from dtla.training.evaluation import Evaluator
from dtla.training.policies import MLPPolicy


@run_stage
def main() -> None:
    stage = MLPStage.from_command_line(__doc__.splitlines()[0], labelled=False)

    def job(seed: int) -> SeedResult:
        data = load_subset(stage.stores[seed], stage.params, seed, stage.n_unlabelled)
        actions = torch.from_numpy(data.store.actions.astype("int64"))
        evaluator = Evaluator(stage.plan(seed), lambda model, env, specs, prompt: MLPPolicy(model))
        model = stage.train(data, actions, seed, evaluator)
        return stage.seed_result(seed, "bc", model, data, {None: evaluator.summary()})

    stage.run("bc", job)


if __name__ == "__main__":
    main()
