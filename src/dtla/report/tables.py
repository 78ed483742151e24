"""``reports/tables.md``: each paper table, our mean +- standard error over seeds beside the
paper's value, and a line saying whether its claim reproduces.

Each table is one render function registered in :data:`TABLES`; Tables 3-5 slot in as
further functions of the same shape (rows of results.csv in, Markdown out).
"""

from __future__ import annotations

from typing import Any, Callable

from dtla.report.results import ENVS, aggregate, mean_and_standard_error

# Paper Table 1: action decoding accuracy, mean +- standard error over three seeds.
PAPER_TABLE1 = {
    10: {"vpt_idm": (0.81, 0.01), "lam_decoder": (0.97, 0.01)},
    15: {"vpt_idm": (0.82, 0.01), "lam_decoder": (0.97, 0.01)},
    20: {"vpt_idm": (0.84, 0.01), "lam_decoder": (0.98, 0.01)},
    50: {"vpt_idm": (0.91, 0.02), "lam_decoder": (0.99, 0.01)},
    75: {"vpt_idm": (0.95, 0.02), "lam_decoder": (1.00, 0.00)},
}


def cell(values: list[float] | None) -> str:
    if not values:
        return "—"
    mean, error = mean_and_standard_error(values)
    return f"{mean:.3f} ± {error:.3f} ({len(values)})"


def paper_cell(value: tuple[float, float] | None) -> str:
    return "—" if value is None else f"{value[0]:.2f} ± {value[1]:.2f}"


def _table1_values(rows: list[dict[str, Any]]) -> dict[tuple[str, str, int], list[float]]:
    """{(method, env, n_labelled): accuracies over seeds} of Table 1."""
    return {
        (method, env, n): values
        for (table, method, env, n, _, metric), values in aggregate(rows).items()
        if table == 1 and metric == "accuracy"
    }


def table1_verdict(values: dict[tuple[str, str, int], list[float]], env: str) -> list[str]:
    """The claim (Insight #1) and the bars of issue 3, checked on one env's numbers."""
    ns = sorted({n for (_, e, n) in values if e == env})
    decoder = {n: mean_and_standard_error(values[("lam_decoder", env, n)])[0]
               for n in ns if ("lam_decoder", env, n) in values}
    idm = {n: mean_and_standard_error(values[("vpt_idm", env, n)])[0] for n in ns if ("vpt_idm", env, n) in values}
    both = [n for n in ns if n in decoder and n in idm]
    lines = []
    if both:
        better = [n for n in both if decoder[n] > idm[n]]
        gaps = ", ".join(f"n={n}: {decoder[n] - idm[n]:+.3f}" for n in both)
        if len(better) == len(both):
            verdict = "**reproduces**: the decoder is more accurate at every n"
        elif not better:
            verdict = "**does not reproduce**: the decoder is not more accurate than the VPT IDM at any n"
        else:
            verdict = f"**reproduces in part**: the decoder is more accurate at n = {', '.join(map(str, better))} only"
        lines.append(f"Claim (Insight #1, a LAM + decoder beats an IDM trained on the same labels): {verdict} "
                     f"(decoder − IDM: {gaps}).")
    paper = {n: PAPER_TABLE1[n]["lam_decoder"][0] for n in decoder if n in PAPER_TABLE1}
    if paper:
        meets = [n for n in paper if round(decoder[n], 2) >= paper[n]]
        status = "met" if len(meets) == len(paper) else f"not met at n = {', '.join(str(n) for n in paper if n not in meets)}"
        lines.append(f"Bar (decoder ≥ the paper's value to two decimals at every n): {status}.")
    return lines


def render_table1(rows: list[dict[str, Any]]) -> str:
    values = _table1_values(rows)
    if not values:
        return ""
    parts = [
        "## Table 1: action decoding accuracy, VPT IDM vs LAM + action decoder",
        "",
        "Accuracy on every transition of held-out trajectories (held-out tasks, never trained on), "
        "mean ± standard error over seeds (number of seeds in brackets). "
        "The paper reports one set of numbers (its GoToDoorRandom data); we show them beside both envs. "
        "Our VPT IDM is the LAM's own IDM network (the same encoder and input) trained on the labels, "
        "so that the baseline is not handicapped (README, deviations).",
    ]
    for env in ENVS:
        ns = sorted({n for (_, e, n) in values if e == env})
        if not ns:
            continue
        parts += ["", f"### {env}", "",
                  "| labelled trajectories | VPT IDM (ours) | VPT IDM (paper) | action decoder (ours) | action decoder (paper) |",
                  "|---:|---:|---:|---:|---:|"]
        for n in ns:
            paper = PAPER_TABLE1.get(n, {})
            parts.append(
                f"| {n} | {cell(values.get(('vpt_idm', env, n)))} | {paper_cell(paper.get('vpt_idm'))} "
                f"| {cell(values.get(('lam_decoder', env, n)))} | {paper_cell(paper.get('lam_decoder'))} |"
            )
        parts += [""] + table1_verdict(values, env)
    return "\n".join(parts) + "\n"


# Table number -> renderer; Tables 3-5 are added here by the stages that produce them.
TABLES: dict[int, Callable[[list[dict[str, Any]]], str]] = {1: render_table1}


def render_tables(rows: list[dict[str, Any]]) -> str:
    sections = [render(rows) for _, render in sorted(TABLES.items())]
    body = "\n".join(s for s in sections if s)
    header = ("# Results\n\nGenerated by the `report` stage from `reports/results.csv`; "
              "do not edit by hand.\n\n")
    return header + (body or "No results yet.\n")
