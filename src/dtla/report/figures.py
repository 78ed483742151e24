"""The report's PNG figures (``dvc plots`` HTML needs a CDN, so PNGs are shipped too)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from dtla.atomic import atomic_path  # noqa: E402
from dtla.envs import ACTION_NAMES  # noqa: E402

# Written with fixed metadata so that reruns give the same bytes.
_PNG_METADATA = {"Software": None}


def _save(fig: plt.Figure, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, metadata=_PNG_METADATA)
    plt.close(fig)


def latent_actions_figure(counts_by_seed: dict[int, dict[str, list[int]]], env: str, path: Path) -> None:
    """One panel per seed: for each latent code in use, the share of each true action."""
    seeds = sorted(counts_by_seed)
    fig, axes = plt.subplots(1, len(seeds), figsize=(4.2 * len(seeds), 3.6), squeeze=False)
    for ax, seed in zip(axes[0], seeds):
        counts = counts_by_seed[seed]
        codes = sorted(counts, key=int)
        matrix = np.array([counts[c] for c in codes], dtype=float)  # (codes, actions)
        shares = matrix / matrix.sum(axis=1, keepdims=True).clip(min=1)
        ax.imshow(shares, vmin=0, vmax=1, cmap="Blues", aspect="auto")
        for i, code in enumerate(codes):
            for j in range(matrix.shape[1]):
                if matrix[i, j]:
                    ax.text(j, i, f"{int(matrix[i, j])}", ha="center", va="center", fontsize=7,
                            color="white" if shares[i, j] > 0.5 else "black")
        ax.set_xticks(range(len(ACTION_NAMES)), ACTION_NAMES, rotation=45, ha="right", fontsize=8)
        ax.set_yticks(range(len(codes)), [f"code {c}" for c in codes], fontsize=8)
        ax.set_title(f"seed {seed}", fontsize=9)
    fig.suptitle(f"Which true action each LAM code stands for ({env} held-out transitions)", fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def lam_curves_figure(curves_by_seed: dict[int, list[dict[str, Any]]], path: Path) -> None:
    """The LAM's training curves: reconstruction loss, perplexity and codes in use, per seed."""
    keys = (("reconstruction_loss", "reconstruction loss (log)"), ("perplexity", "codebook perplexity"),
            ("codes_in_use", f"codes in use per logging window"))
    fig, axes = plt.subplots(1, len(keys), figsize=(12, 3.2))
    for seed, rows in sorted(curves_by_seed.items()):
        steps = [row["step"] for row in rows]
        for ax, (key, _) in zip(axes, keys):
            ax.plot(steps, [row[key] for row in rows], label=f"seed {seed}")
    for ax, (key, title) in zip(axes, keys):
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("step", fontsize=8)
        if key == "reconstruction_loss":
            ax.set_yscale("log")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)
