"""Where the LAM, decoder and IDM stages write (``dvc.yaml`` names the same paths).

Model files go under ``data/`` (DVC-cached); small metrics under ``reports/metrics/``
(committed), wall-clock under ``reports/timings/`` (kept apart from the metrics because it
differs between reruns; the metrics are byte-identical).
"""

from __future__ import annotations

from pathlib import Path

from dtla.config import Paths, ParamsError

TABLE1_METRICS = Paths.metrics / "table1"
LAM_METRICS = Paths.metrics / "lam"
TIMINGS = Paths.reports / "timings"


def lam_model(seed: int) -> Path:
    return Paths.data / "lam" / f"seed_{seed}" / "model.pt"


def lam_live_dir(seed: int) -> Path:
    """DVCLive's folder of the LAM's training curves."""
    return Paths.reports / "lam" / f"seed_{seed}"


def lam_metrics(seed: int) -> Path:
    return LAM_METRICS / f"seed_{seed}.json"


def action_model(kind: str, seed: int, n_labelled: int) -> Path:
    """``kind`` is ``decoder`` or ``idm``."""
    return Paths.data / kind / f"seed_{seed}_n{n_labelled}" / "model.pt"


def table1_metrics(kind: str, seed: int, n_labelled: int) -> Path:
    return TABLE1_METRICS / f"{kind}_seed{seed}_n{n_labelled}.json"


def timing(stage: str) -> Path:
    return TIMINGS / f"{stage}.json"


def check_in_grid(name: str, value: int, allowed: list[int]) -> None:
    """A command-line grid value must be one that params.yaml lists (dvc.yaml's matrix)."""
    if value not in allowed:
        raise ParamsError(f"--{name} {value} is not in params.yaml's list {allowed}; allowed: one of those")
