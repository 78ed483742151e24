"""Stage ``lam@<seed>``: train the latent action model on the unlabelled dataset.

Reads only observations (``TrajectoryStore.observations_only()``: no actions, no rewards)
of ``data/dataset/train.npz`` and writes
- ``data/lam/seed_<seed>/model.pt``: the LAM (IDM, quantiser, FDM) and its config;
- ``reports/lam/seed_<seed>/``: DVCLive curves (reconstruction loss, perplexity, codes in use);
- ``reports/metrics/lam/seed_<seed>.json``: the final values and the curves, for the report.
"""

from __future__ import annotations

import argparse
import time

import torch
from dvclive import Live

from dtla.atomic import write_json
from dtla.config import Paths, load_params, resolve_device
from dtla.data.trajectories import TrajectoryStore
from dtla.stages import run_stage
from dtla.stages import outputs as out
from dtla.training.checkpoints import save_checkpoint
from dtla.training.lam import train_lam

CURVE_KEYS = ("reconstruction_loss", "commitment_loss", "perplexity", "codes_in_use")


@run_stage
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, required=True)
    args = parser.parse_args()
    params = load_params()
    out.check_in_grid("seed", args.seed, params.seeds)
    config = params.lam
    device = resolve_device(params.device)
    # The unlabelled view only: the LAM's data path holds no actions.
    data = TrajectoryStore.load(Paths.train_trajectories).observations_only()
    torch.set_num_threads(config.num_threads)
    started = time.perf_counter()

    with Live(dir=str(out.lam_live_dir(args.seed)), dvcyaml=None, save_dvc_exp=False, report=None) as live:
        def log(row: dict[str, float]) -> None:
            live.step = int(row["step"])
            for key in CURVE_KEYS:
                live.log_metric(f"train/{key}", row[key])

        model, history = train_lam(data, config, seed=args.seed, on_log=log, device=device)

    save_checkpoint(out.lam_model(args.seed), "lam", config.model_dump(), model.cpu().state_dict())
    final = history.rows[-1]
    curves = [{key: row[key] for key in ("step", *CURVE_KEYS)} for row in history.rows]
    write_json(out.lam_metrics(args.seed), {
        "seed": args.seed,
        "transitions": int(data.lengths.sum()),
        "steps": config.train_steps,
        "final": {key: final[key] for key in CURVE_KEYS},
        "curves": curves,
    })
    seconds = time.perf_counter() - started
    print(
        f"lam@{args.seed}: {seconds:.0f} s, {config.train_steps} steps on {int(data.lengths.sum())} transitions, "
        f"reconstruction loss {final['reconstruction_loss']:.4f}, perplexity {final['perplexity']:.2f}, "
        f"{final['codes_in_use']} codes in use -> {out.lam_model(args.seed)}"
    )


if __name__ == "__main__":
    main()
