"""Every stage's output paths, in one place: ``dvc.yaml``, the stages and the report agree on them.

Model files go under ``data/`` (DVC-cached); small metrics under ``reports/metrics/``
(committed). The report derives the exact files of the current grid from ``params.yaml``
(:func:`policy_metrics_files`), never from what a folder happens to hold. No stage writes
wall-clock: a rerun leaves the committed files byte-identical (``scripts/benchmark.py``
measures time).
"""

from __future__ import annotations

from pathlib import Path

from dtla.config import Params, ParamsError, Paths

# --- Table 1: the LAM, the action decoder and the VPT IDM -----------------------------------
TABLE1_METRICS = Paths.metrics / "table1"
LAM_METRICS = Paths.metrics / "lam"


LAM_MODELS = Paths.data / "lam"


def lam_model(seed: int) -> Path:
    return LAM_MODELS / f"seed_{seed}" / "model.pt"


def lam_live_dir(seed: int) -> Path:
    """DVCLive's folder of the LAM's training curves."""
    return Paths.reports / "lam" / f"seed_{seed}"


def lam_metrics(seed: int) -> Path:
    return LAM_METRICS / f"seed_{seed}.json"


def action_model_dir(kind: str, n_labelled: int) -> Path:
    """The output folder of stage ``<kind>@<n>`` (``kind``: ``decoder`` or ``idm``): every seed's model."""
    return Paths.data / kind / f"n{n_labelled}"


def action_model(kind: str, seed: int, n_labelled: int) -> Path:
    return action_model_dir(kind, n_labelled) / f"seed_{seed}.pt"


def table1_metrics_dir(kind: str, n_labelled: int) -> Path:
    return TABLE1_METRICS / f"{kind}_n{n_labelled}"


def table1_metrics(kind: str, seed: int, n_labelled: int) -> Path:
    return table1_metrics_dir(kind, n_labelled) / f"seed_{seed}.json"


def check_in_grid(name: str, value: int, allowed: list[int]) -> None:
    """A command-line grid value must be one that params.yaml lists (dvc.yaml's matrix)."""
    if value not in allowed:
        raise ParamsError(f"--{name} {value} is not in params.yaml's list {allowed}; allowed: one of those")


# --- Tables 3-5: the policies ----------------------------------------------------------------
POLICY_METRICS = Paths.metrics / "policies"
POLICY_MODELS = Paths.data / "policies"
CONTROL_PROMPTS = Paths.data / "control_prompts"

# Policy stage -> (results.csv method, paper table of its rows).
POLICY_STAGES = {
    "bc": ("bc", 5),
    "vpt_bc": ("vpt_bc", 3),
    "la_policy": ("la_policy", 4),
    "prompt_dtla": ("prompt_dtla", 5),
    "prompt_dtla_paper": ("prompt_dtla_paper", 5),
}


def policy_stage_name(stage: str, n_unlabelled: int, n_labelled: int | None = None) -> str:
    """``bc_n1000``, ``vpt_bc_l20_n1000``: the name of one grid point's files."""
    if stage not in POLICY_STAGES:
        raise ValueError(f"unknown policy stage {stage!r}; allowed: {', '.join(POLICY_STAGES)}")
    labelled = f"_l{n_labelled}" if n_labelled is not None else ""
    return f"{stage}{labelled}_n{n_unlabelled}"


def policy_metrics(stage: str, n_unlabelled: int, n_labelled: int | None = None) -> Path:
    return POLICY_METRICS / f"{policy_stage_name(stage, n_unlabelled, n_labelled)}.json"


def policy_model(stage: str, n_unlabelled: int, n_labelled: int | None, seed: int) -> Path:
    return POLICY_MODELS / policy_stage_name(stage, n_unlabelled, n_labelled) / f"seed_{seed}.pt"


def la_policy_checkpoints(n_unlabelled: int, seed: int) -> Path:
    """Every evaluation checkpoint of one seed's latent policy (stage ``la_policy@<N>``)."""
    return POLICY_MODELS / f"la_policy_n{n_unlabelled}" / f"seed_{seed}_checkpoints.pt"


def control_prompts(env_name: str) -> Path:
    """Same-room, wrong-target demonstrations for the Prompt-DTLA controls."""
    return CONTROL_PROMPTS / f"{env_name}.npz"


def policy_grid(params: Params) -> list[tuple[str, int, int | None]]:
    """(stage, N, L) of every policy stage of the current DAG (``dvc.yaml``'s matrices)."""
    pol = params.policies
    grid: list[tuple[str, int, int | None]] = [("bc", n, None) for n in pol.n_unlabelled]
    grid += [("vpt_bc", n, l) for l in pol.n_labelled for n in pol.n_unlabelled]
    grid += [("la_policy", n, l) for l in pol.n_labelled for n in pol.n_unlabelled]
    grid += [("prompt_dtla", n, None) for n in params.prompt_dtla.n_unlabelled]
    grid += [("prompt_dtla_paper", n, None) for n in params.prompt_dtla.paper_recipe_n_unlabelled]
    return grid


def policy_metrics_files(params: Params) -> list[Path]:
    """The metrics file of every policy stage of the current DAG."""
    return [policy_metrics(stage, n, l) for stage, n, l in policy_grid(params)]



# --- Minari export: the dataset for offline-RL code outside this repository -------------------
MINARI_DIR = Paths.data / "minari"  # MINARI_DATASETS_PATH for minari.load_dataset


def minari_datasets() -> dict[str, tuple[Path, str]]:
    """Minari dataset id (``namespace/name-vN``) -> (the trajectory file it holds, its env)."""
    return {
        "dtla/gotodoor-random-expert-v0": (Paths.train_trajectories, "GoToDoorRandom"),
        "dtla/gotodoor-random-prompts-v0": (Paths.prompt_trajectories("GoToDoorRandom"), "GoToDoorRandom"),
        "dtla/gotodoor-new-prompts-v0": (Paths.prompt_trajectories("GoToDoorNew"), "GoToDoorNew"),
    }
