"""The report's PNG figures (``dvc plots`` HTML needs a CDN, so PNGs are shipped too)."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
import numpy as np  # noqa: E402

from dtla.atomic import atomic_path  # noqa: E402
from dtla.envs import ACTION_NAMES  # noqa: E402
from dtla.report.claims import Family, setting_words  # noqa: E402
from dtla.report.paper import PAPER_TABLE5  # noqa: E402
from dtla.report.results import ENVS, mean_and_standard_error  # noqa: E402
from dtla.report.shift import COLUMN_NAMES, WENT, chance_shares, condition_values, recipe_name  # noqa: E402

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


# Figure 2's lines (paper: BC, VPT-BC, LA Policy, Prompt-DTLA), then the paper's recipe as markers.
FIGURE2_METHODS = ("bc", "vpt_bc", "la_policy", "prompt_dtla", "prompt_dtla_paper")
FIGURE2_LABELS = {"bc": "BC", "vpt_bc": "VPT-BC", "la_policy": "LA Policy", "prompt_dtla": "Prompt-DTLA",
                  "prompt_dtla_paper": "Prompt-DTLA, paper's recipe"}
FIGURE2_COLUMNS = ("method", "env", "n_unlabelled", "return_mean", "return_stderr", "metric", "seeds")


def figure2_series(table5: dict[tuple, list[float]]) -> list[dict[str, Any]]:
    """Figure 2's points from Table 5's values ((method, env, N, metric) -> values over seeds):
    one tidy row per (method, env, N, metric), final return before best, 4 decimals, with the
    number of seeds behind each mean (a point of one seed, such as a single run on all 10,000
    trajectories, is labelled so in the figure)."""
    series = []
    for method in FIGURE2_METHODS:
        for env in ENVS:
            for metric in ("final_return", "best_return"):
                for n in sorted(k[2] for k in table5 if k[:2] == (method, env) and k[3] == metric):
                    mean, error = mean_and_standard_error(table5[(method, env, n, metric)])
                    series.append({"method": method, "env": env, "n_unlabelled": n, "return_mean": round(mean, 4),
                                   "return_stderr": round(error, 4), "metric": metric,
                                   "seeds": len(table5[(method, env, n, metric)])})
    return series


def series_csv(series: list[dict[str, Any]]) -> str:
    """``reports/plots/figure2.csv``, the same points for ``dvc plots``."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=FIGURE2_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(series)
    return buffer.getvalue()


def paper_points(paper: dict[int, dict[str, tuple]] = PAPER_TABLE5) -> list[dict[str, Any]]:
    """The paper's own Figure 2 / Table 5 values (best checkpoint, L = 20) as points:
    (method, env, N, return_mean), from :data:`dtla.report.paper.PAPER_TABLE5`."""
    return [{"method": method, "env": env, "n_unlabelled": n, "return_mean": by_env[ENVS.index(env)][0]}
            for method in FIGURE2_METHODS for env in ENVS for n in sorted(paper)
            if (by_env := paper[n].get(method)) is not None]


def figure2(series: list[dict[str, Any]], path: Path, paper: list[dict[str, Any]] | None = None) -> None:
    """Paper Figure 2: return against unlabelled trajectories N (log x), one panel per env.

    Solid lines with standard-error bars are the final checkpoint (the honest number), faint
    dashed lines the best checkpoint (the paper's protocol); the paper's recipe of
    Prompt-DTLA is drawn as markers only. The paper's own values (``paper``, by default
    :func:`paper_points`: its best checkpoint) are open squares on dotted lines in each
    method's colour, to be read against our dashed lines. A mean of a single seed is
    labelled "1 seed".
    """
    paper = paper_points() if paper is None else paper
    fig, axes = plt.subplots(1, len(ENVS), figsize=(10, 3.8), sharey=True)
    for ax, env in zip(axes, ENVS):
        for colour, method in enumerate(FIGURE2_METHODS):
            theirs = [p for p in paper if (p["method"], p["env"]) == (method, env)]
            if theirs:
                ax.plot([p["n_unlabelled"] for p in theirs], [p["return_mean"] for p in theirs], color=f"C{colour}",
                        linestyle=":", marker="s", markersize=5, markerfacecolor="none", linewidth=1, alpha=0.8)
            for metric, style in (("final_return", {}), ("best_return", {"linestyle": "--", "alpha": 0.35})):
                points = [p for p in series if (p["method"], p["env"], p["metric"]) == (method, env, metric)]
                if not points:
                    continue
                if method == "prompt_dtla_paper":
                    style = {**style, "linestyle": "none", "marker": "D"}
                ax.errorbar([p["n_unlabelled"] for p in points], [p["return_mean"] for p in points],
                            yerr=[p["return_stderr"] for p in points], color=f"C{colour}", capsize=3,
                            marker=style.pop("marker", "o"), markersize=4,
                            label=FIGURE2_LABELS[method] if metric == "final_return" else None, **style)
                for p in points:
                    if p.get("seeds") == 1:
                        ax.annotate("1 seed", (p["n_unlabelled"], p["return_mean"]), textcoords="offset points",
                                    xytext=(-5, -11 if metric == "final_return" else 5), ha="right", fontsize=7,
                                    color=f"C{colour}")
        ax.set_xscale("log")
        ns = sorted({p["n_unlabelled"] for p in series + paper})
        if ns:
            ax.set_xticks(ns, [str(n) for n in ns])
            ax.minorticks_off()
        ax.set_title(env, fontsize=10)
        ax.set_xlabel("unlabelled trajectories N", fontsize=9)
        ax.grid(alpha=0.3)
        if not series:
            ax.text(0.5, 0.5, "no policy results yet", ha="center", va="center", transform=ax.transAxes)
    axes[0].set_ylabel("return (solid: final checkpoint; dashed: best)", fontsize=9)
    handles = {label: handle for ax in axes for handle, label in zip(*ax.get_legend_handles_labels())}
    if handles and paper:
        handles["the paper (Table 5, best)"] = Line2D(
            [], [], color="grey", linestyle=":", marker="s", markersize=5, markerfacecolor="none")
    if handles:
        fig.legend(handles.values(), handles.keys(), loc="lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    _save(fig, path)


# The verdicts' colours in claims.png: the paper's side, the other side, no difference that
# matters, undecided.
VERDICT_COLOURS = {"reproduces": "#1a9850", "contradicted": "#d73027", "no difference that matters": "#4575b4"}
UNDECIDED_COLOUR = "#7f7f7f"


def claims_figure(families: Sequence[Family], path: Path) -> None:
    """reports/figures/claims.png: for each claim family, the number to remember
    (:attr:`Family.headline_claim`) with its interval at the verdict's level (:attr:`Claim.bounds`) against the line that separates the
    claim's side (shaded) from the other, the way rliable draws interval estimates; one row per
    family, each on its own scale, coloured and labelled by its verdict."""
    rows = max(len(families), 1)
    fig, axes = plt.subplots(rows, 1, figsize=(11, 0.62 * rows + 0.9), squeeze=False)
    for ax, found in zip(axes[:, 0], families):
        claim = found.headline_claim
        interval, threshold = claim.interval, claim.threshold
        bound_low, bound_high = claim.bounds
        finite = [v for v in (bound_low, bound_high, interval.estimate, threshold) if math.isfinite(v)]
        span = (max(finite) - min(finite)) or (abs(threshold) or 1.0) * 0.1
        left, right = min(finite) - 0.25 * span, max(finite) + 0.25 * span
        colour = VERDICT_COLOURS.get(claim.verdict, UNDECIDED_COLOUR)
        ax.axvspan(threshold, right, color="#d9f0d3", zorder=0)
        ax.axvline(threshold, color="black", linestyle="--", linewidth=1, zorder=1)
        low, high = (max(bound_low, left), min(bound_high, right))
        ax.plot([low, high], [0, 0], color=colour, linewidth=6, solid_capstyle="butt", alpha=0.8, zorder=2)
        ax.plot([interval.estimate], [0], marker="|", color="black", markersize=14, markeredgewidth=2, zorder=3)
        ax.set_xlim(left, right)
        ax.set_ylim(-1, 1)
        ax.set_yticks([])
        ax.tick_params(axis="x", labelsize=7, pad=1)
        for side in ("left", "right", "top"):
            ax.spines[side].set_visible(False)
        ax.text(-0.01, 0.5, found.title, transform=ax.transAxes, ha="right", va="center", fontsize=8, wrap=True)
        ax.text(1.01, 0.5, claim.verdict, transform=ax.transAxes, ha="left", va="center", fontsize=8,
                color=colour, fontweight="bold")
        same = (" (every seed the same)" if interval.low == interval.high else
                "" if math.isfinite(interval.low) else f" (no interval: {interval.seeds} seed{'s' * (interval.seeds != 1)})")
        ax.set_title(f"{claim.quantity}, {setting_words(claim.where)} ({claim.interval.seeds} seeds, "
                     f"{100 * claim.confidence:.3g}% interval){same}", fontsize=7, loc="left", pad=2)
    fig.suptitle("Each claim's number to remember: its paired interval over seeds at the level of its verdict "
                 "(Bonferroni within the claim), the claim's side shaded", fontsize=9)
    fig.subplots_adjust(left=0.37, right=0.81, top=1 - 0.5 / (0.62 * rows + 0.9), bottom=0.35 / (0.62 * rows + 0.9),
                        hspace=1.6)
    _save(fig, path)


# The destination-shares figure: one colour per destination (dtla.training.shift.DESTINATIONS).
DESTINATION_COLOURS = {"target": "#1a9850", "prompt_colour": "#4575b4", "prompt_position": "#f46d43",
                       "other_door": "#9e9e9e", "no_door": "#e0e0e0"}
DESTINATION_LABELS = {"target": "the target (the ball's colour; under (f) the prompt's)",
                      "prompt_colour": "the prompt's colour (under (e))",
                      "prompt_position": "the prompt's position", "other_door": "another door", "no_door": "no door"}
CHANCE_LABEL = "chance (a door at random)"


def destination_share_rows(shift: dict[tuple[str, int], dict[str, Any] | None]) -> list[dict[str, Any]]:
    """The figure's numbers, one tidy row per (model, env, condition, destination): the mean share
    over the model's seeds (``seeds`` of them) and the share a door drawn at random would have; a
    destination the condition does not separate from the target (:data:`dtla.report.shift.WENT`) is
    left out, as in the shift table. Models whose metrics are missing, and conditions a file lacks,
    give no rows."""
    rows = []
    for (stage, n), metrics in shift.items():
        if not metrics:
            continue
        for env in ENVS:
            for condition in WENT:
                chance = chance_shares(condition)
                for key in WENT[condition]:
                    if values := condition_values(metrics, env, condition, key):
                        rows.append({"model": f"{recipe_name(stage)}, N = {n}", "env": env, "condition": condition,
                                     "destination": key, "share": float(np.mean(values)), "chance": chance[key],
                                     "seeds": len(values)})
    return rows


def _colour_destination(condition: str) -> str:
    """The destination of the door of the prompt's target colour: its own under (e), else the
    target's (the prompt's colour is the target's, or there is no prompt)."""
    return "prompt_colour" if condition == "cue_conflict" else "target"


def destination_shares_figure(rows: list[dict[str, Any]], path: Path) -> None:
    """``reports/figures/destination_shares.png``: where the shift episodes went, one panel per env
    (rows) and condition (columns), a stacked bar of mean destination shares per model, the door of
    the prompt's colour first, under a hatched bar of chance (a door at random) in each panel, a
    dotted line at that door's chance; from :func:`destination_share_rows`."""
    conditions = [c for c in WENT if any(r["condition"] == c for r in rows)] or list(WENT)
    models = list(dict.fromkeys(r["model"] for r in rows))
    share = {(r["model"], r["env"], r["condition"], r["destination"]): r["share"] for r in rows}
    height = 0.32 * (len(models) + 1) + 0.9
    fig, axes = plt.subplots(len(ENVS), len(conditions), figsize=(2.3 * len(conditions) + 2.2, height * len(ENVS) + 0.8),
                             squeeze=False, sharex=True)
    labels = [CHANCE_LABEL] + models
    for i, env in enumerate(ENVS):
        for j, condition in enumerate(conditions):
            ax = axes[i][j]
            chance = chance_shares(condition)
            # The door of the prompt's colour first (under (e) before the ball's), so that its bar
            # starts at 0 and reads against its chance, the dotted line.
            order = sorted(WENT[condition], key=lambda key: key != _colour_destination(condition))
            for y, model in enumerate(labels):
                left = 0.0
                for key in order:
                    value = chance[key] if y == 0 else share.get((model, env, condition, key), np.nan)
                    if not np.isfinite(value):
                        continue
                    ax.barh(y, value, left=left, color=DESTINATION_COLOURS[key], edgecolor="white", linewidth=0.5,
                            hatch="///" if y == 0 else None, alpha=0.55 if y == 0 else 1.0)
                    left += value
            # The chance of the condition's colour door, the share a reader of its prompt must beat.
            ax.axvline(chance[_colour_destination(condition)], color="black", linestyle=":", linewidth=0.8)
            ax.set_xlim(0, 1)
            ax.set_ylim(len(labels) - 0.5, -0.5)
            ax.set_yticks(range(len(labels)), labels if j == 0 else [""] * len(labels), fontsize=7)
            ax.tick_params(axis="x", labelsize=7)
            if i == 0:
                ax.set_title(COLUMN_NAMES[condition], fontsize=8)
            if j == 0:
                ax.text(-0.02, 1.02, env, transform=ax.transAxes, ha="right", fontsize=8, fontweight="bold")
            if not models:
                ax.text(0.5, 0.5, "no shift results yet", ha="center", va="center", transform=ax.transAxes, fontsize=7)
    handles = [Line2D([], [], color=DESTINATION_COLOURS[key], linewidth=6, label=DESTINATION_LABELS[key])
               for key in DESTINATION_COLOURS]
    handles.append(Line2D([], [], color="black", linestyle=":", label="chance of the door of the prompt's colour (first bar)"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=7, frameon=False)
    fig.suptitle("Where the shift episodes went: mean share over seeds per model and condition "
                 "(top bar of each panel, hatched: chance, a door at random)", fontsize=9)
    fig.tight_layout(rect=(0, 0.05, 1, 0.96))
    _save(fig, path)
