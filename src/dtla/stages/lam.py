"""Stage ``lam``: train each seed's latent action model on the unlabelled dataset (side by side).

Reads only observations (``TrajectoryStore.observations_only()``: no actions, no rewards)
of the seed's own ``data/dataset/seed_<seed>/train.npz`` and writes
- ``data/lam/seed_<seed>/model.pt``: the LAM (IDM, quantiser, FDM) and its config;
- ``reports/lam/seed_<seed>/``: DVCLive curves (reconstruction loss, perplexity, codes in use);
- ``reports/metrics/lam/seed_<seed>.json``: the final values and the curves, for the report.

``--no-prior-codes K`` (stage ``lam_no_prior@<K>``) trains the vanilla LAM instead: ``lam`` with
``invariant_idm: false`` (the IDM sees the whole frame, flatten head: LAPO's network) and K codes,
into ``data/lam_no_prior/k<K>``, ``reports/lam_no_prior/k<K>`` and ``reports/metrics/lam_no_prior/k<K>``.
``--replicates all`` (the DAG's ``lam`` and ``lam_no_prior@<K>``): the seeds of ``claims.seeds`` too, side by
side with those of ``seeds``, in the same layout under ``data/claims``, ``reports/claims`` and ``reports/metrics/claims``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import torch
from dvclive import Live

from dtla.atomic import atomic_dir, write_json
from dtla.config import load_params, resolve_device
from dtla.stages import run_stage
from dtla.training import outputs as out
from dtla.training.checkpoints import save_checkpoint
from dtla.training.lam import train_lam
from dtla.training.parallel import map_jobs

CURVE_KEYS = ("reconstruction_loss", "commitment_loss", "perplexity", "codes_in_use")


@dataclass
class SeedLAM:
    seed: int
    state_dict: dict[str, torch.Tensor]
    metrics: dict
    seconds: float


@run_stage
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    out.add_variant_argument(parser, on="lam")
    out.add_replicates_argument(parser)
    args = parser.parse_args()
    lists = out.replicates_from(args)
    params = out.replicate_params(load_params(), lists)
    layouts = lists.layouts(params)
    variant = out.variant_from(args, lambda: params.no_prior.lam_num_codes)
    config = params.lam
    if not variant.prior:
        config = config.model_copy(update={"invariant_idm": False, "num_codes": variant.num_codes})
    device = resolve_device(params.device)
    # The unlabelled view only: the LAM's data path holds no actions. Each seed its own replicate's.
    stores = {seed: out.train_store(seed, layouts[seed]).observations_only() for seed in params.seeds}

    def job(seed: int) -> SeedLAM:
        started = time.perf_counter()
        data = stores[seed]
        # DVCLive writes its curves as it goes; the folder is the stage's (DVC cleared it).
        with Live(dir=str(out.lam_live_dir(seed, variant, layouts[seed])), dvcyaml=None, save_dvc_exp=False, report=None) as live:
            def log(row: dict[str, float]) -> None:
                live.step = int(row["step"])
                for key in CURVE_KEYS:
                    live.log_metric(f"train/{key}", row[key])
            model, history = train_lam(data, config, seed=seed, on_log=log, device=device)
        final = history.rows[-1]
        return SeedLAM(seed, {k: v.detach().cpu() for k, v in model.state_dict().items()}, {
            "seed": seed,
            "transitions": int(data.lengths.sum()),
            "steps": config.train_steps,
            "final": {key: final[key] for key in CURVE_KEYS},
            "curves": [{key: row[key] for key in ("step", *CURVE_KEYS)} for row in history.rows],
        }, time.perf_counter() - started)

    results = map_jobs(job, params.seeds, config.num_workers, device)
    for replicates, kept in out.by_list(lists, layouts, results, lambda result: result.seed):
        models = out.lam_models_dir(variant, replicates)
        with atomic_dir(models) as folder:
            for result in kept:
                path = folder / out.lam_model(result.seed, variant, replicates).relative_to(models)
                path.parent.mkdir(parents=True)
                save_checkpoint(path, "lam", config.model_dump(), result.state_dict)
        with atomic_dir(out.lam_metrics_dir(variant, replicates)) as folder:
            for result in kept:
                write_json(folder / out.lam_metrics(result.seed, variant, replicates).name, result.metrics)
        out.lam_live_dir(0, variant, replicates).parent.mkdir(parents=True, exist_ok=True)  # an out, even of no seed
    for result in results:
        final = result.metrics["final"]
        print(
            f"lam{variant.suffix()} seed {result.seed}: {result.seconds:.0f} s, {config.train_steps} steps on "
            f"{result.metrics['transitions']} transitions, reconstruction loss {final['reconstruction_loss']:.4f}, "
            f"perplexity {final['perplexity']:.2f}, {final['codes_in_use']} codes in use -> {out.lam_model(result.seed, variant, layouts[result.seed])}"
        )


if __name__ == "__main__":
    main()
