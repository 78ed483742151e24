"""Stage ``lam``: train each seed's latent action model on the unlabelled dataset (side by side).

Reads only observations (``TrajectoryStore.observations_only()``: no actions, no rewards)
of ``data/dataset/train.npz`` and writes
- ``data/lam/seed_<seed>/model.pt``: the LAM (IDM, quantiser, FDM) and its config;
- ``reports/lam/seed_<seed>/``: DVCLive curves (reconstruction loss, perplexity, codes in use);
- ``reports/metrics/lam/seed_<seed>.json``: the final values and the curves, for the report.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import torch
from dvclive import Live

from dtla.atomic import atomic_dir, write_json
from dtla.config import Paths, load_params, resolve_device
from dtla.data.trajectories import TrajectoryStore
from dtla.stages import run_stage
from dtla.stages import outputs as out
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
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    params = load_params()
    config = params.lam
    device = resolve_device(params.device)
    # The unlabelled view only: the LAM's data path holds no actions.
    data = TrajectoryStore.load(Paths.train_trajectories).observations_only()

    def job(seed: int) -> SeedLAM:
        started = time.perf_counter()
        # DVCLive writes its curves as it goes; the folder is the stage's (DVC cleared it).
        with Live(dir=str(out.lam_live_dir(seed)), dvcyaml=None, save_dvc_exp=False, report=None) as live:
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

    # CUDA cannot be used in forked workers: on a GPU the seeds run one after another.
    results = map_jobs(job, params.seeds, 1 if device == "cuda" else config.num_workers)
    with atomic_dir(out.LAM_MODELS) as folder:
        for result in results:
            path = folder / out.lam_model(result.seed).relative_to(out.LAM_MODELS)
            path.parent.mkdir(parents=True)
            save_checkpoint(path, "lam", config.model_dump(), result.state_dict)
    with atomic_dir(out.LAM_METRICS) as folder:
        for result in results:
            write_json(folder / out.lam_metrics(result.seed).name, result.metrics)
    for result in results:
        final = result.metrics["final"]
        print(
            f"lam seed {result.seed}: {result.seconds:.0f} s, {config.train_steps} steps on "
            f"{result.metrics['transitions']} transitions, reconstruction loss {final['reconstruction_loss']:.4f}, "
            f"perplexity {final['perplexity']:.2f}, {final['codes_in_use']} codes in use -> {out.lam_model(result.seed)}"
        )


if __name__ == "__main__":
    main()
