"""The README quotes no result by hand: each number it gives as a result of the default run is
read here from the file the DAG writes (``reports/metrics/headline.json``) or the benchmark
writes (``reports/metrics/benchmark.json``), and must be the same (issue: one source per number).

The README marks each such block with an HTML comment naming its source file, so a reader of
the rendered page sees nothing, and a number that drifts from its file fails this test.
"""

from __future__ import annotations

import json
import re

from conftest import REPO_ROOT
from dtla.report.tables import PAPER_TABLE5

README = (REPO_ROOT / "README.md").read_text()
HEADLINE = json.loads((REPO_ROOT / "reports/metrics/headline.json").read_text())
BENCHMARK = json.loads((REPO_ROOT / "reports/metrics/benchmark.json").read_text())
ENVS = ("GoToDoorRandom", "GoToDoorNew")
ROWS = {"BC": "bc", "VPT-BC (L = 20)": "vpt_bc", "LA policy (L = 20)": "la_policy", "Prompt-DTLA": "prompt_dtla",
        "Prompt-DTLA, paper's recipe": "prompt_dtla_paper"}


def block(source: str) -> str:
    """The README's lines after the marker ``<!-- from <source> -->``, up to the next blank line."""
    match = re.search(rf"<!-- from {re.escape(source)} -->\n(.*?)\n\s*\n", README, re.DOTALL)
    assert match, f"README.md has no block marked <!-- from {source} -->"
    return match.group(1)


def two(value: float) -> str:
    return f"{value:.2f}"


def test_the_results_table_is_the_headline_metrics():
    lines = [line for line in block("reports/metrics/headline.json").splitlines() if line.strip().startswith("|")]
    rows = {cells[0]: cells[1:] for cells in ([c.strip() for c in line.strip().strip("|").split("|")]
                                              for line in lines[2:])}
    assert set(rows) == set(ROWS)
    for label, method in ROWS.items():
        random_cell, random_paper, new_cell, new_paper = rows[label]
        for env, cell in zip(ENVS, (random_cell, new_cell)):
            best, final = (HEADLINE[f"table5/{env}/{method}/{metric}"] for metric in ("best_return", "final_return"))
            assert cell == f"{two(best)} / {two(final)}", (label, env)
        paper = PAPER_TABLE5[1000].get(method)
        assert (random_paper, new_paper) == ((two(paper[0][0]), two(paper[1][0])) if paper else ("", ""))


def test_the_prompt_controls_are_the_headline_metrics():
    text = block("reports/metrics/headline.json (prompts)")
    for method in ("prompt_dtla", "prompt_dtla_paper"):
        values = " / ".join(two(HEADLINE[f"prompts/GoToDoorNew/{method}/{kind}"]) for kind in ("right", "wrong", "none"))
        assert values in text, method


def test_the_wall_clock_lines_are_the_benchmark():
    text = block("reports/metrics/benchmark.json")
    assert f"**{BENCHMARK['dvc_repro_wall_s'] / 60:.1f} minutes**" in text
    assert f"mean busy cores {BENCHMARK['mean_busy_cores']:.2f}" in text
    assert f"**{BENCHMARK['lam_sweep_wall_s'] / 60:.1f} minutes**" in text
    assert f"{BENCHMARK['prompt_dtla_update_core_ms']:.1f} core-ms" in text


def test_the_update_breakdown_quoted_is_the_benchmark():
    text = " ".join(block("reports/metrics/benchmark.json (update)").split())
    totals = {label.split()[0]: times["total"] for label, times in BENCHMARK["update_breakdown_ms"].items()}
    before, after = totals["before"], totals["after"]
    assert f"from {before:.1f} to {after:.1f} ms" in text
