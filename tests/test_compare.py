"""Two runs side by side (``scripts/compare_replicates.py``), on hand-built results rows."""

from __future__ import annotations

import math

import pytest

from dtla.config import parse_params
from conftest import default_params, load_script

compare = load_script("compare_replicates")
median_error_ratio, moved_verdicts, render, seed_spreads = (
    compare.median_error_ratio, compare.moved_verdicts, compare.render, compare.seed_spreads)


def rows(method: str, env: str, metric: str, values: list[float], n: int = 1000) -> list[dict]:
    return [{"table": 5, "method": method, "env": env, "n_labelled": None if method == "bc" else 20,
             "n_unlabelled": n, "seed": seed, "metric": metric, "value": value, "variant": ""}
            for seed, value in enumerate(values)]


PARAMS = parse_params(default_params())


def test_standard_errors_side_by_side():
    # before 0.5, 0.6, 0.7: mean 0.6, SE sqrt(0.01 / 3) = 0.0577; after 0.4, 0.6, 0.8: SE 0.1155
    before = rows("bc", "GoToDoorNew", "final_return", [0.5, 0.6, 0.7])
    after = rows("bc", "GoToDoorNew", "final_return", [0.4, 0.6, 0.8])
    (spread,) = seed_spreads(before, after, n_labelled=20, n_unlabelled=1000)
    assert spread.before == pytest.approx((0.6, math.sqrt(0.01 / 3)))
    assert spread.after == pytest.approx((0.6, math.sqrt(0.04 / 3)))
    assert spread.error_ratio == pytest.approx(2.0)
    assert median_error_ratio([spread]) == pytest.approx(2.0)
    text = render(before, after, PARAMS, "one", "two", 1000)
    assert "| BC | GoToDoorNew | final return | 0.600 ± 0.058 | 0.600 ± 0.115 | 2.00 | 3 |" in text
    # A fourth seed after (0.6) is left out: over all four the SE would be sqrt((0.08 / 3) / 4) = 0.082.
    more = rows("bc", "GoToDoorNew", "final_return", [0.4, 0.6, 0.8, 0.6])
    assert "| 0.600 ± 0.058 | 0.600 ± 0.115 | 2.00 | 3 |" in render(before, more, PARAMS, "one", "two", 1000)


def test_only_what_both_runs_hold_and_only_the_chosen_n():
    before = rows("bc", "GoToDoorNew", "final_return", [0.5, 0.6, 0.7]) + rows("bc", "GoToDoorRandom", "final_return", [0.5] * 3)
    after = rows("bc", "GoToDoorNew", "final_return", [0.4, 0.6, 0.8]) + rows("bc", "GoToDoorNew", "final_return", [0.1] * 3, n=100)
    assert [(s.env, s.metric) for s in seed_spreads(before, after, 20, 1000)] == [("GoToDoorNew", "final_return")]


def test_a_verdict_that_moved_is_named():
    # Prompt-DTLA's right prompt at 0.70 +- 0.01; the wrong prompt as good before (per seed −0.03, +0.03,
    # 0: an interval across 0, not resolved), 0.30 worse after (per seed 0.27, 0.33, 0.30, its interval
    # above 0 even after Bonferroni over the family's four: reproduces).
    def prompt_rows(wrong: float) -> list[dict]:
        found = []
        for env in ("GoToDoorRandom", "GoToDoorNew"):
            found += rows("prompt_dtla", env, "final_return", [0.70, 0.71, 0.69])
            found += rows("prompt_dtla", env, "final_return_no_prompt", [0.40, 0.41, 0.39])
            found += rows("prompt_dtla", env, "final_return_wrong_prompt", [wrong + 0.03, wrong - 0.02, wrong - 0.01])
        return found

    shared, moved = moved_verdicts(prompt_rows(0.70), prompt_rows(0.40), PARAMS)
    assert shared == 4  # two envs x (wrong, no prompt)
    assert [(m.setting, m.before, m.after) for m in moved] == [
        ("env = GoToDoorRandom, N = 1000, prompt = wrong", "not resolved", "reproduces"),
        ("env = GoToDoorNew, N = 1000, prompt = wrong", "not resolved", "reproduces"),
    ]
    assert "Verdicts that moved: 2 of the 4 claims both runs hold." in render(
        prompt_rows(0.70), prompt_rows(0.40), PARAMS, "one", "two", 1000)
