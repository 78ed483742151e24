"""results.csv and tables.md: tidy rows, mean +- standard error by hand, the claims' intervals and
verdicts by hand, their families, the glance table and claims.png, Figure 2's points and the
paper's beside them."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest
import yaml

from dtla.config import LAMConfig, Params
from dtla.report import claims
from dtla.report import families as fam
from dtla.report.claims import Claim, Family
from dtla.report.figures import claims_figure, figure2, figure2_series, paper_points, series_csv
from dtla.report.results import (
    COLUMNS, ResultsError, check_row, gather_results, headline_metrics, mean_and_standard_error, read_csv,
    table1_values, table5_values, to_csv,
)
from dtla.report.tables import (
    prompt_bar, render_family, render_glance, render_sensitivity, render_tables, table1_bar, table5_bars,
)
from dtla.stages import report as report_stage
from dtla.training.outputs import lam_metrics, policy_metrics, shift_metrics, table1_metrics

REPO_ROOT = Path(__file__).resolve().parents[1]


def row(method, n, seed, value, env="GoToDoorRandom", n_unlabelled=None, variant=""):
    return {"table": 1, "method": method, "env": env, "n_labelled": n, "n_unlabelled": n_unlabelled,
            "seed": seed, "metric": "accuracy", "value": value, "variant": variant}


def test_mean_and_standard_error_by_hand():
    # mean 0.9; sample variance ((0.1)^2 + 0 + (0.1)^2) / 2 = 0.01; SE = sqrt(0.01 / 3).
    mean, error = mean_and_standard_error([0.8, 0.9, 1.0])
    assert mean == pytest.approx(0.9) and error == pytest.approx((0.01 / 3) ** 0.5)
    assert mean_and_standard_error([0.5]) == (0.5, 0.0)


def test_csv_round_trip_has_the_fixed_columns_and_empty_cells():
    rows = [row("vpt_idm", 10, 0, 0.75), row("lam_decoder", 10, 0, 0.5, n_unlabelled=10000)]
    text = to_csv(rows)
    assert text.splitlines()[0] == ",".join(COLUMNS)
    assert text.splitlines()[1] == "1,vpt_idm,GoToDoorRandom,10,,0,accuracy,0.75,"  # the default: variant empty
    assert read_csv(text) == rows


def test_gather_results_reads_the_listed_files_sorts_and_checks_names(tmp_path):
    (tmp_path / "a.json").write_text(json.dumps({"results": [row("vpt_idm", 20, 1, 0.9), row("lam_decoder", 10, 0, 1.0)]}))
    (tmp_path / "stale.json").write_text(json.dumps({"results": [row("vpt_idm", 75, 0, 0.1)]}))
    rows, missing = gather_results([tmp_path / "a.json", tmp_path / "c.json"])
    assert [(r["method"], r["n_labelled"]) for r in rows] == [("lam_decoder", 10), ("vpt_idm", 20)]
    assert missing == [tmp_path / "c.json"]
    with pytest.raises(ResultsError, match="method = 'lam'"):
        check_row(row("lam", 10, 0, 1.0), "x.json")


def test_a_listed_file_without_results_rows_stops_gathering_and_names_the_file(tmp_path):
    # A stage of the list that wrote no "results" would otherwise add no rows without a word.
    (tmp_path / "a.json").write_text(json.dumps({"results": [row("vpt_idm", 20, 1, 0.9)]}))
    (tmp_path / "b.json").write_text(json.dumps({"no_results": 1}))
    with pytest.raises(ResultsError, match=re.escape(f"{tmp_path / 'b.json'}: lacks 'results'; it holds 'no_results'")):
        gather_results([tmp_path / "a.json", tmp_path / "b.json"])
    (tmp_path / "b.json").write_text(json.dumps({"results": {"value": 0.9}}))
    with pytest.raises(ResultsError, match=re.escape(f"{tmp_path / 'b.json'}: \"results\" is a dict")):
        gather_results([tmp_path / "b.json"])
    (tmp_path / "b.json").write_text(json.dumps([row("vpt_idm", 20, 1, 0.9)]))
    with pytest.raises(ResultsError, match=re.escape(f"{tmp_path / 'b.json'}: holds a list, not a JSON object")):
        gather_results([tmp_path / "b.json"])


# --- The claims' intervals and verdicts (dtla.report.claims), worked out by hand --------------
# t quantile (97.5%) at 2 degrees of freedom: 4.302653; there F(t) = 1/2 + t / (2 sqrt(2 + t²)).
# The statistics themselves are tests/test_statistics.py's; here, how the claims use them.

def by_seed(values) -> dict[int, float]:
    return dict(enumerate(values))


def test_a_claim_is_paired_over_seeds_and_corrected_in_its_family():
    # Decoder − IDM per seed: [0.98 − 0.80, 0.97 − 0.82, 0.99 − 0.81] = [0.18, 0.15, 0.18]: mean 0.17, sd
    # sqrt((0.0001 + 0.0004 + 0.0001) / 2) = 0.017321, SE 0.01: 0.17 ± 0.043027. Unpaired (Welch) it
    # would be ± 0.022670 here, narrower, as the arms' seeds happen to be anti-correlated: the
    # pairing is the design, not a choice by result.
    test = claims.difference(by_seed([0.98, 0.97, 0.99]), by_seed([0.80, 0.82, 0.81]), 0.0, 0.03)
    assert (test.estimate, test.low, test.high) == pytest.approx((0.17, 0.126973, 0.213027), abs=1e-6)
    # p of "above 0": t = 17, 1 − F(17) = 1/2 − 17 / (2 sqrt 291) = 0.001721.
    assert test.p_above == pytest.approx(0.5 - 17 / (2 * math.sqrt(291)), abs=1e-9)
    lone = Claim("a claim", "q", (claims.difference(by_seed([0.5, 0.6, 0.7]), by_seed([0.4, 0.4, 0.55]), 0.0, 0.05),))
    # [0.1, 0.2, 0.15]: mean 0.15, sd 0.05, p above 0: t = 5.196152, 1 − F = 0.017549 < 0.025 alone.
    assert lone.raw.above == pytest.approx(0.5 - math.sqrt(27) / (2 * math.sqrt(29)), abs=1e-9)
    assert lone.verdict == "reproduces"
    # In a family of three, Bonferroni multiplies every p by 3, whatever the others are: 0.052647, not
    # resolved, beside two clear settings (p 0) or two vague ones, with the seeds that would resolve it.
    clear = Claim("a claim", "q", (claims.difference(by_seed([0.5] * 3), by_seed([0.1] * 3), 0.0, 0.05),))
    vague = Claim("a claim", "q", (claims.difference(by_seed([0.5, 0.1, 0.3]), by_seed([0.3] * 3), 0.0, 0.05),))
    together = claims.family("k", "t", [lone, clear, clear])
    assert [c.verdict for c in together.claims] == ["not resolved", "reproduces", "reproduces"]
    apart = claims.family("k", "t", [lone, vague, vague])
    assert apart.claims[0].adjusted.above == pytest.approx(3 * lone.raw.above)
    assert apart.counts == {"reproduces": 0, "contradicted": 0, "no difference that matters": 0, "not resolved": 3}
    # Its interval at the verdict's level, 1 − 0.05 / 3: t(1 − 0.025 / 3, 2) = 7.6489 (scipy), 0.15 ± 7.6489 ·
    # 0.05 / sqrt 3 = 0.15 ± 0.220805: it holds 0, as the verdict says (uncorrected, 95%: 0.15 ± 0.124209 does not).
    assert apart.claims[0].bounds == pytest.approx((0.15 - 0.220805, 0.15 + 0.220805), abs=1e-5)
    assert apart.claims[0].confidence == pytest.approx(1 - 0.05 / 3)
    # Seeds needed for the first at 80% power, at 0.025 / 3: effect 0.15, sd 0.05 (d = 3); the estimate 0.15 is
    # outside the margin 0.05, so only the directional route.
    from statsmodels.stats.power import TTestPower
    n = TTestPower().solve_power(effect_size=3.0, alpha=0.025 / 3, power=0.8, alternative="larger")
    assert apart.claims[0].seeds_needed == f"{math.ceil(n)} (holds)" == "5 (holds)"
    # Mean 0: no direction to detect; no difference within 0.05 with sd 0.2 needs > 50 seeds.
    assert apart.claims[1].seeds_needed == "> 50"


def verdict_of(line: str) -> str:
    """The verdict a detail table's row holds (the cell before the last, in bold; one of the four)."""
    cells = line.strip("|").split(" | ")
    assert cells[-2].startswith("**") and cells[-2].endswith("**"), line
    verdict = cells[-2].strip("*")
    assert verdict in ("reproduces", "contradicted", "no difference that matters", "not resolved"), line
    return verdict


def only(families: list[Family], key: str) -> Family:
    (found,) = [f for f in families if f.key == key]
    return found


def test_table1_claims_and_rendering():
    rows = [row("lam_decoder", 10, s, v) for s, v in enumerate([0.98, 0.97, 0.99])]
    rows += [row("vpt_idm", 10, s, v) for s, v in enumerate([0.80, 0.82, 0.81])]
    rows += [row("lam_decoder", 20, s, 0.95) for s in range(3)] + [row("vpt_idm", 20, s, 0.96) for s in range(3)]
    text = render_tables(rows, Params())
    assert "| 10 | 0.810 ± 0.006 (3) | 0.81 ± 0.01 | 0.980 ± 0.006 (3) | 0.97 ± 0.01 |" in text
    found = fam.table1_families(rows, Params())
    assert [f.key for f in found] == ["insight-1-fair-prior"]  # no results without the prior: no such family
    ten, twenty = found[0].claims
    # n = 10: 0.17 ± 0.043027 paired (above); p 0.001721, Bonferroni over the family's two: 0.003442 < 0.025;
    # its interval at 1 − 0.05 / 2: 0.17 ± t(0.9875, 2) · 0.01 = 0.17 ± 0.062053.
    # n = 20: −0.01 on every seed: the point, below 0 (and inside ±0.03: the direction first).
    assert ten.where == (("env", "GoToDoorRandom"), ("n", "10")) and ten.verdict == "reproduces"
    assert ten.adjusted.above == pytest.approx(2 * (0.5 - 17 / (2 * math.sqrt(291))))
    assert (ten.interval.estimate, ten.interval.low, ten.interval.high) == pytest.approx((0.17, 0.126973, 0.213027),
                                                                                        abs=1e-6)
    assert twenty.verdict == "contradicted"
    lines = render_family(found[0]).splitlines()
    assert lines[2] == ("### Claim: Insight #1, a LAM + decoder beats an IDM trained on the same labels "
                        "(the same network, with the prior)")
    assert lines[4] == ("| env | n | decoder − VPT IDM accuracy (claimed: > 0) | CI at the verdict's level | arms' means "
                        "| seeds | verdict (Bonferroni) | seeds needed (80% power) |")
    assert lines[6] == ("| GoToDoorRandom | 10 | +0.170 | 97.5% [+0.108, +0.232] | 0.980 / 0.810 | 3 | **reproduces** "
                        "|  |")
    assert lines[7] == ("| GoToDoorRandom | 20 | -0.010 | 97.5% [-0.010, -0.010] (every seed the same) | 0.950 / 0.960 "
                        "| 3 | **contradicted** |  |")
    assert [verdict_of(line) for line in lines[6:]] == ["reproduces", "contradicted"]
    assert table1_bar(table1_values(rows), "GoToDoorRandom") == [
        "Bar (decoder ≥ the paper's value to two decimals at every n): not met at n = 20."]
    assert "GoToDoorNew" not in text  # no rows, no section
    # A seed one arm lacks: the contrast uses the two both have, the arms' means are over those two
    # (0.975, 0.81), and the row says so.
    short = [r for r in rows if not (r["method"] == "vpt_idm" and r["seed"] == 2)]
    row10 = render_family(fam.table1_families(short, Params())[0]).splitlines()[6]
    assert "| 0.975 / 0.810 | 2 shared (arms: 3, 2) |" in row10


SPANS = {"r": [0.15] * 3, "c": [-0.15] * 3, "u": [-0.1, 0.0, 0.1], "n": [-0.005, 0.0, 0.005]}


def claim(setting: tuple, verdict: str) -> Claim:
    """A claim whose per-seed contrasts give ``verdict`` (r, c, u; n: 0 ± 0.0124, inside the margin 0.03)."""
    test = claims.difference(by_seed(SPANS[verdict]), by_seed([0.0] * 3), 0.0, 0.03)
    return Claim("a claim", "a quantity", (test,), setting)


def grid_family(verdicts: dict[tuple[str, str], str]) -> Family:
    """A family over env x n whose claim at each (env, n) has the verdict given (r, c or u)."""
    return Family("key", "title", tuple(claim((("env", env), ("n", n)), v) for (env, n), v in verdicts.items()))


def test_verdict_summary_names_the_settings_of_each_verdict():
    ns = ("10", "15", "20", "50", "75")
    # The paper's likely pairing: reproduces at the three smallest n on both envs, undecided above.
    papers = grid_family({(env, n): "r" if n in ns[:3] else "u" for env in ("A", "B") for n in ns})
    assert claims.verdict_summary(papers) == "reproduces at n = 10-20 (6 of 10); not resolved at n = 50-75 (4 of 10)"
    # One verdict everywhere; one env only and n not consecutive; a group no box describes.
    assert claims.verdict_summary(grid_family({("A", n): "c" for n in ns})) == "contradicted everywhere (5 of 5)"
    split = grid_family({(env, n): "c" if (env, n) in (("A", "10"), ("A", "50")) else "u" for env in "AB" for n in ns})
    assert claims.verdict_summary(split) == "contradicted at A, n = 10, 50 (2 of 10); not resolved elsewhere (8 of 10)"
    # Undecided at (A, 10) only: listed; the contradicted rest is no box, so "elsewhere".
    one = grid_family({(env, n): "u" if (env, n) == ("A", "10") else "c" for env in "AB" for n in ns})
    assert claims.verdict_summary(one) == "contradicted elsewhere (9 of 10); not resolved at A, n = 10 (1 of 10)"
    # Two verdicts scattered over more than LISTED cells each: counted only; the third is a box.
    cells = {("A", "10"): "r", ("A", "20"): "r", ("B", "15"): "r", ("B", "50"): "r", ("A", "15"): "c",
             ("A", "50"): "c", ("B", "10"): "c", ("B", "20"): "c", ("A", "75"): "n", ("B", "75"): "n"}
    assert claims.verdict_summary(grid_family(cells)) == (
        "reproduces (4 of 10); contradicted (4 of 10); no difference that matters at n = 75 (2 of 10)")


def test_verdict_summary_joins_values_that_are_not_numbers_with_or():
    # The shift study's models are names with commas of their own: no range, no comma list.
    models = ("M, N = 1", "M, N = 2", "P, N = 1", "T, N = 1")
    found = Family("key", "title", tuple(claim((("model", m), ("env", env)), "c" if m.startswith("M") else "u")
                                         for m in models for env in ("A", "B")))
    assert claims.verdict_summary(found) == ("contradicted at model = M, N = 1 or M, N = 2 (4 of 8); "
                                             "not resolved at model = P, N = 1 or T, N = 1 (4 of 8)")


def test_a_claim_without_a_setting_carries_it_in_its_statement():
    # [0.0, 0.1, 0.2]: 0.1 ± 0.248414.
    lone = Claim("A study's claim; shift = 2, env X", "q",
                 (claims.difference(by_seed([0.0, 0.1, 0.2]), by_seed([0.0] * 3), 0.0, 0.05),))
    assert lone.wording == "A study's claim" and lone.where == (("setting", "shift = 2, env X"),)
    found = claims.family("study", "A study", [lone])
    assert render_family(found).splitlines()[2] == "### Claim: A study's claim"
    # Seeds needed at 80% power, one-sided 2.5%: d = 0.1 / 0.1 = 1, 10 seeds (tests/test_statistics.py); the
    # estimate is outside the margin 0.05, so no TOST route.
    assert ("| shift = 2, env X | +0.100 | 95% [-0.148, +0.348] | 0.100 / 0.000 | 3 | **not resolved** | 10 (holds) |"
            in render_family(found))


def test_glance_table_is_the_families_and_opens_tables_md():
    rows = table5_rows() + seeds("prompt_dtla", "GoToDoorNew", 1000, "final_return", [0.5] * 3, n_labelled=20)
    rows += seeds("prompt_dtla", "GoToDoorNew", 1000, "final_return_wrong_prompt", [0.2, 0.3, 0.4], n_labelled=20)
    found = fam.claim_families(rows, Params())
    assert [f.key for f in found] == ["insight-2-ratio", "insight-2-scaling", "prompt-is-used"]
    # Insight #2 and the prompt claims again without seed 0 (the seed our recipe was chosen on), beside them.
    again = fam.without_tuning_seed(rows, Params())
    assert [f.key for f in again] == ["insight-2-ratio-without-seed-0", "insight-2-scaling-without-seed-0",
                                      "prompt-is-used-without-seed-0"]
    assert again[0].title.endswith("(without seed 0, the seed our recipe was chosen on)")
    assert [t.seeds for c in again[0].claims for t in c.tests] == [2, 2]
    assert render_family(again[0]).splitlines()[2].endswith("(without seed 0, the seed our recipe was chosen on)")
    text = render_tables(rows, Params(), families=found)
    lines = text.splitlines()
    start = lines.index("## The paper's claims at a glance")
    end = lines.index("", start + 4)  # the table ends at the first blank line after it starts
    glance = lines[start + 6:end]
    assert end < 40 and len(glance) == len(found)  # every family, within the first 40 lines
    assert lines[start + 4].startswith("| claim | reproduces | contradicted | no difference that matters | not resolved |")
    # The prompt: per seed 0.5 − [0.2, 0.3, 0.4] = [0.3, 0.2, 0.1]: 0.2 ± 0.248414, undecided; d = 2 at
    # 2.5%: 5 seeds. No "none" prompt results.
    assert glance[2] == ("| Ours: Prompt-DTLA uses its prompt | 0 | 0 | 0 | 1 | not resolved everywhere (1 of 1) | "
                         "right-prompt − control-prompt return at GoToDoorNew, N = 1000, wrong (seeds: 3): **+0.200** "
                         "95% [-0.048, +0.448] (claimed: > 0) | [1 setting](#prompt-is-used) |")
    for f in found:  # each link leads to its detail table
        assert f'<a id="{f.key}"></a>' in text and f"](#{f.key})" in glance[found.index(f)]
    assert "![Each claim's number to remember with its interval at the verdict's level](figures/claims.png)" in text
    assert "so that the chance of any wrong verdict (reproduces, contradicted or no difference) in a family is at most 5%" in text
    assert "[docs/statistics.md](../docs/statistics.md)" in text  # the claims note links the method
    assert "- Claim (" not in text  # no claim sentence: every claim is a table row
    assert render_glance([]) == ""


def test_claims_figure_is_written_and_repeatable(tmp_path):
    found = fam.claim_families(table5_rows(), Params())
    claims_figure(found, tmp_path / "a.png")
    claims_figure(found, tmp_path / "b.png")
    assert (tmp_path / "a.png").stat().st_size > 1000
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()


# --- Tables 3-5, the prompt controls, Table 2, headline.json, Figure 2 -----------------------

def prow(method, env, n, seed, metric, value, table=5, n_labelled=None, variant=""):
    return {"table": table, "method": method, "env": env, "n_labelled": n_labelled, "n_unlabelled": n,
            "seed": seed, "metric": metric, "value": value, "variant": variant}


def seeds(method, env, n, metric, values, table=5, n_labelled=None, variant=""):
    """One row per seed 0, 1, 2, ... of ``values``."""
    return [prow(method, env, n, s, metric, v, table, n_labelled, variant) for s, v in enumerate(values)]


def table5_rows(prompt_new=(0.40, 0.50, 0.60), la_new=(0.30, 0.30, 0.30), bc_random=(0.70, 0.60, 0.65),
                metrics=("best_return", "best_test_return")):
    """Table 5 at N = 50 and 1000 on GoToDoorNew, BC on GoToDoorRandom at 1000: the best checkpoint,
    the same numbers by the paper's protocol and re-scored (the claims read the latter)."""
    rows = []
    for metric in metrics:
        rows += seeds("prompt_dtla", "GoToDoorNew", 1000, metric, prompt_new, n_labelled=20)
        rows += seeds("prompt_dtla", "GoToDoorNew", 50, metric, [0.2] * 3, n_labelled=20)
        rows += seeds("la_policy", "GoToDoorNew", 1000, metric, la_new, table=4, n_labelled=20)
        rows += seeds("la_policy", "GoToDoorNew", 50, metric, [0.1] * 3, table=4, n_labelled=20)
        rows += seeds("la_policy", "GoToDoorNew", 1000, metric, [0.9] * 3, table=4, n_labelled=10)  # L=10: not Table 5
        rows += seeds("bc", "GoToDoorNew", 1000, metric, [0.25] * 3)
        rows += seeds("bc", "GoToDoorRandom", 1000, metric, bc_random)
    return rows


def test_table5_cell_is_mean_and_standard_error_over_seeds():
    text = render_tables(table5_rows(), Params())
    # [0.4, 0.5, 0.6]: mean 0.5, sample std 0.1, SE 0.1 / sqrt(3) = 0.0577.
    line = next(l for l in text.splitlines() if l.startswith("| 1000 | Prompt-DTLA |"))
    assert line == ("| 1000 | Prompt-DTLA | — | — | — | 0.61 ± 0.01 | 0.500 ± 0.058 (3) | 0.500 ± 0.058 (3) | — "
                    "| 0.40 ± 0.03 |")
    assert ("| GoToDoorRandom best, paper's protocol (ours) | best, re-scored (ours) | final (ours) | best (paper) "
            "| GoToDoorNew best, paper's protocol (ours) |") in text
    # VPT-BC and the LA policy come from Tables 3-4 at L = 20, not 10.
    assert ("| 1000 | Latent Action Policy | — | — | — | 0.59 ± 0.01 | 0.300 ± 0.000 (3) | 0.300 ± 0.000 (3) | — "
            "| 0.22 ± 0.04 |") in text
    assert "| 1000 | Prompt-DTLA, paper's recipe | — | — | — | 0.61 ± 0.01 | — | — | — | 0.40 ± 0.03 |" in text
    # A run that did not re-score its best checkpoint: the column shows —.
    old = render_tables(table5_rows(metrics=("best_return",)), Params())
    assert "| 1000 | Prompt-DTLA | — | — | — | 0.61 ± 0.01 | 0.500 ± 0.058 (3) | — | — | 0.40 ± 0.03 |" in old
    assert "| 100 | Prompt-DTLA, paper's recipe |" not in text  # only at paper_recipe_n_unlabelled


def test_table5_claims_and_bars_on_both_sides():
    values = table5_values(table5_rows(), 20)
    ratio, gain = (only(fam.table5_families(table5_rows(), Params()), key).claims
                   for key in ("insight-2-ratio", "insight-2-scaling"))
    assert len(ratio) == len(gain) == 1  # the re-scored best checkpoint only: no final returns
    # Against each baseline, per seed PD − 1.4 B: the LA policy (0.3; the L=10 row's 0.9 is not Table
    # 5's): [0.4, 0.5, 0.6] − 0.42 = [−0.02, 0.08, 0.18], 0.08 ± 0.248414, p above 0 1 − F(1.385641) =
    # 0.150073; BC (0.25): [0.05, 0.15, 0.25], p 1 − F(2.598076) = 0.060845. Both must hold: the larger
    # p, so the LA policy binds. Its ratio 0.5 / 0.3 with Fieller's interval (B constant: a's
    # interval over 0.3): [0.251586 / 0.3, 0.748414 / 0.3] = [0.838620, 2.494713].
    (claim,) = ratio
    assert claim.where == (("N", "1000"), ("checkpoint", "best checkpoint, re-scored"))
    assert claim.against == ("BC", "Latent Action Policy") and claim.against_shown == "Latent Action Policy"
    assert [t.estimate for t in claim.tests] == pytest.approx([0.15, 0.08])
    assert (claim.interval.low, claim.interval.high) == pytest.approx((-0.168414, 0.328414), abs=1e-6)
    assert claim.raw.above == pytest.approx(0.5 - 1.385641 / (2 * math.sqrt(3.92)), abs=1e-6)
    assert claim.ratio == pytest.approx((5 / 3, 0.838620, 2.494713), abs=1e-6)
    assert claim.verdict == "not resolved"
    # Shown at the verdict's levels: the lower end one-sided 97.5% (every baseline must be cleared: no
    # correction), the upper end 98.75% (Bonferroni over the 2 baselines): 0.08 + t(0.9875, 2) · 0.057735 = 6.205347 · 0.057735 =
    # 0.438266. The smallest ratio of means over the baselines: 0.5 / 0.3 (BC's 0.5 / 0.25 = 2).
    assert claim.bounds == pytest.approx((-0.168414, 0.438266), abs=1e-6)
    assert ("| 1000 | best checkpoint, re-scored | Latent Action Policy | +0.080 | 97.5% / 98.8% one-sided "
            "[-0.168, +0.438] | 0.500 / 0.300 | 3 | 1.67× [0.84×, 2.49×]; smallest 1.67× (Latent Action Policy) "
            "| **not resolved** |") in render_tables(table5_rows(), Params())
    # The gain 0.2 -> 0.5 per seed [0.2, 0.3, 0.4]: 0.3 ± 0.248414, p 1 − F(5.196152) = 0.017549 < 0.025.
    assert gain[0].where == (("N", "50→1000"), ("checkpoint", "best checkpoint, re-scored"))
    assert (gain[0].interval.low, gain[0].interval.high, gain[0].verdict) == (
        pytest.approx(0.051586, abs=1e-6), pytest.approx(0.548414, abs=1e-6), "reproduces")
    # Only the paper's protocol in the results: no claim reads it, so there is none.
    assert fam.table5_families(table5_rows(metrics=("best_return",)), Params()) == []
    # The bars read the re-scored best against every baseline: without VPT-BC's they are not evaluated.
    assert "not evaluated (results missing)" in table5_bars(values)[0]
    vpt = seeds("vpt_bc", "GoToDoorNew", 1000, "best_test_return", [0.2] * 3, table=3, n_labelled=20)
    bars = table5_bars(table5_values(table5_rows() + vpt, 20))
    assert bars[0].endswith(": met (0.500; BC 0.250 (2.00×), VPT-BC 0.200 (2.50×), Latent Action Policy 0.300 (1.67×); "
                            "smallest ratio 1.67× (Latent Action Policy)).")
    assert bars[1] == "Bar (BC's best return, re-scored, on GoToDoorRandom at N=1000 ≥ 0.64): met (0.650)."
    # The paper's protocol's number (best_return) alone meets no bar: it is not read.
    assert "not evaluated" in table5_bars(table5_values(table5_rows(metrics=("best_return",)) + vpt, 20))[1]
    # Prompt-DTLA 0.39 < 0.40 (ratio 1.3 < 1.4 too); BC 0.63 < 0.64.
    values = table5_values(table5_rows(prompt_new=(0.39,) * 3, bc_random=(0.63,) * 3) + vpt, 20)
    # Constant seeds: 0.39 − 0.42 = −0.03 on every seed against the LA policy: contradicted against
    # one baseline is enough; the ratio's interval is the point 1.30.
    low = table5_rows(prompt_new=(0.39,) * 3, bc_random=(0.63,) * 3)
    assert ("| Latent Action Policy | -0.030 | 97.5% / 98.8% one-sided [-0.030, -0.030] (every seed the same) "
            "| 0.390 / 0.300 | 3 | 1.30× [1.30×, 1.30×]; smallest 1.30× (Latent Action Policy) | **contradicted** |  |"
            ) in render_tables(low, Params())
    bars = table5_bars(values)
    assert ": not met (0.390; BC 0.250 (1.56×), VPT-BC 0.200 (1.95×), Latent Action Policy 0.300 (1.30×);" in bars[0]
    assert bars[1].endswith("not met (0.630).")
    # Exactly 1.4x and exactly 0.40 meet their bars (0.42 / 0.30 = 1.4).
    values = table5_values(table5_rows(prompt_new=(0.42,) * 3) + vpt, 20)
    assert ": met (0.420;" in table5_bars(values)[0]
    values = table5_values(table5_rows(prompt_new=(0.41,) * 3, la_new=(0.30,) * 3) + vpt, 20)
    assert ": not met (0.410;" in table5_bars(values)[0]  # 1.37x
    assert "not evaluated (results missing)" in table5_bars({})[0]


def test_insight_2_holds_against_every_baseline_not_the_best_mean_one():
    # Prompt-DTLA [0.70, 0.71, 0.72]. The LA policy has the best mean (0.45) and is beaten clearly:
    # per seed [0.07, 0.08, 0.09], t = 0.08 / (0.01 / sqrt 3) = 13.856, p 0.0026. VPT-BC's mean is lower
    # (0.267) but noisy: 0.70 − 0.14, 0.71 − 0.70, 0.72 − 0.28 = [0.56, 0.01, 0.44], p ~0.1. Against the
    # best-mean baseline alone it would reproduce; against every baseline VPT-BC binds: not resolved.
    rows = seeds("prompt_dtla", "GoToDoorNew", 1000, "final_return", [0.70, 0.71, 0.72], n_labelled=20)
    rows += seeds("la_policy", "GoToDoorNew", 1000, "final_return", [0.45] * 3, table=4, n_labelled=20)
    rows += seeds("vpt_bc", "GoToDoorNew", 1000, "final_return", [0.1, 0.5, 0.2], table=3, n_labelled=20)
    (claim,) = only(fam.table5_families(rows, Params()), "insight-2-ratio").claims
    la, vpt = claim.tests[claim.against.index("Latent Action Policy")], claim.tests[claim.against.index("VPT-BC")]
    assert la.p_above == pytest.approx(0.5 - 13.856406 / (2 * math.sqrt(2 + 13.856406 ** 2)), abs=1e-6)
    assert la.p_above < 0.025 < vpt.p_above
    assert claim.against_shown == "VPT-BC" and claim.verdict == "not resolved"
    assert claim.raw.above == vpt.p_above


def test_prompt_controls_table_and_bar():
    rows = []
    for metric, values in (("final_return", [0.5, 0.5, 0.5]), ("final_return_wrong_prompt", [0.4, 0.4, 0.4]),
                           ("final_return_no_prompt", [0.44, 0.46, 0.45])):
        rows += seeds("prompt_dtla", "GoToDoorNew", 1000, metric, values, n_labelled=20)
    text = render_tables(rows, Params())
    assert "| Prompt-DTLA | 1000 | — | — | — | 0.500 ± 0.000 (3) | 0.400 ± 0.000 (3) | 0.450 ± 0.006 (3) |" in text
    bar = prompt_bar(table5_values(rows, 20))
    # 0.5 >= 0.4 + 0.10 (exactly) and 0.5 >= 0.45 + 0.05 (exactly): met.
    assert bar.endswith(": met (right 0.500, wrong 0.400 (+0.100), none 0.450 (+0.050)).")
    rows = [r if r["metric"] != "final_return_wrong_prompt" else {**r, "value": 0.45} for r in rows]
    assert ": not met (right 0.500, wrong 0.450 (+0.050)" in prompt_bar(table5_values(rows, 20))


def test_tables34_claims_on_constructed_numbers():
    rows = []
    for n, vpt, la in ((50, 0.20, 0.25), (1000, 0.40, (0.5, 0.6, 0.7))):
        rows += seeds("vpt_bc", "GoToDoorRandom", n, "best_test_return", [vpt] * 3, table=3, n_labelled=20)
        rows += seeds("la_policy", "GoToDoorRandom", n, "best_test_return", la if isinstance(la, tuple) else [la] * 3,
                      table=4, n_labelled=20)
    params = Params(policies={"n_unlabelled": [50, 1000], "n_labelled": [10, 20]})
    beats, scales = (only(fam.tables34_families(rows, params), key).claims
                     for key in ("insight-1-downstream-prior", "insight-1-scaling-prior"))
    assert len(beats) == 2 and len(scales) == 1  # best checkpoint at L = 20 only: no results at L = 10
    # N = 50: +0.05 on every seed. N = 1000: per seed [0.1, 0.2, 0.3], 0.2 ± 0.248414, p 0.037090, which
    # Bonferroni over the family's two makes 0.074180: not resolved.
    assert beats[0].where == (("L", "20"), ("N", "50"), ("env", "GoToDoorRandom"),
                              ("checkpoint", "best checkpoint, re-scored"))
    assert (beats[0].interval.low, beats[0].interval.high) == (pytest.approx(0.05), pytest.approx(0.05))
    assert beats[0].verdict == "reproduces"
    assert (beats[1].interval.low, beats[1].verdict) == (pytest.approx(-0.048414, abs=1e-6), "not resolved")
    # Gains per seed: LA [0.25, 0.35, 0.45] − VPT-BC 0.2 = [0.05, 0.15, 0.25]: 0.15 ± 0.248414.
    assert scales[0].where[1] == ("N", "50→1000")
    assert (scales[0].interval.estimate, scales[0].interval.high) == (pytest.approx(0.15), pytest.approx(0.398414, abs=1e-6))
    swapped = [{**r, "value": 1 - r["value"]} for r in rows]  # VPT-BC above, and LA loses more
    assert [c.verdict for f in fam.tables34_families(swapped, params) for c in f.claims] == [
        "contradicted", "not resolved", "not resolved"]
    # The paper's protocol alone (best_return) makes no claim.
    assert fam.tables34_families([{**r, "metric": "best_return"} for r in rows], params) == []
    text = render_tables(rows, Params())
    assert "| 20 | 1000 | — | 0.400 ± 0.000 (3) | — | 0.44 ± 0.01 | — | — | — |" in text  # Table 3
    assert "| 20 | 50 | — | 0.250 ± 0.000 (3) | — | 0.26 ± 0.03 | — | — | — |" in text   # Table 4


def test_table5_shows_a_point_off_the_grid_and_says_1_seed():
    # Prompt-DTLA on all 10,000 trajectories, one seed, where a grid adds it: its own row, "1 seed".
    rows = table5_rows() + seeds("prompt_dtla", "GoToDoorNew", 10000, "best_return", [0.8], n_labelled=20)
    text = render_tables(rows, Params())
    assert "| 10000 | Prompt-DTLA | — | — | — | — | 0.800 (1 seed) | — | — | — |" in text
    assert "| 10000 | BC |" not in text  # the baselines' grid is unchanged
    # Insight #2's claims stay on the baselines' grid (N = 50-1000), where every method has three seeds.
    gain = only(fam.table5_families(rows, Params()), "insight-2-scaling").claims
    assert [c.where[0] for c in gain] == [("N", "50→1000")]


def test_table2_reads_params_and_explains_only_differences():
    text = render_tables([], Params())
    assert ("| Transformer | num attention heads | 3 | 4 | `prompt_dtla.n_heads` "
            "| 3 does not divide the embedding dimension 128 |") in text
    assert "| Latent action model | num latent codes | 60 | 60 | `lam.num_codes` |  |" in text
    assert "| Latent action model | num gradient updates | 50000 | 400 | `lam.train_steps` | CPU budget" in text
    paper_lam = Params(lam=LAMConfig(train_steps=50_000, warmup_steps=10_000, num_codes=30))
    text = render_tables([], paper_lam)
    assert "| Latent action model | num gradient updates | 50000 | 50000 | `lam.train_steps` |  |" in text
    assert "| Latent action model | num latent codes | 60 | 30 | `lam.num_codes` | this run's params.yaml |" in text
    # clip(6 N, 1500, 6000) over N = 50, 100, 500, 1000: 1500, 1500, 3000, 6000.
    assert "| 50000 | 1500 to 6000: clip(6 N, 1500, 6000) |" in text


def test_headline_metrics_keys_and_values():
    rows = [row("lam_decoder", 10, s, v) for s, v in enumerate([0.9, 1.0, 0.95])] + [row("vpt_idm", 20, 0, 0.5)]
    rows += table5_rows()
    rows += seeds("prompt_dtla", "GoToDoorNew", 1000, "final_return", [0.6, 0.7, 0.8], n_labelled=20)
    rows += seeds("prompt_dtla", "GoToDoorNew", 1000, "final_return_no_prompt", [0.3], n_labelled=20)
    rows += seeds("la_policy", "GoToDoorNew", 1000, "final_return", [0.2] * 3, table=4, n_labelled=20)
    rows += seeds("la_policy", "GoToDoorNew", 1000, "final_return", [0.9] * 3, table=4, n_labelled=10)  # L=10
    rows += seeds("bc", "GoToDoorRandom", 50, "final_return", [0.4] * 3)  # another N
    headline = headline_metrics(rows, 20, 1000, 10)
    assert len(headline) == 2 * 4 + 2 + 2  # the same keys whatever has run
    assert set(headline) == set(headline_metrics([], 20, 1000, 10))
    assert headline["table1/lam"] == 0.95
    assert headline["table1/idm"] is None  # n=20 only
    assert headline["new/dtla"] == 0.7  # final return: (0.6 + 0.7 + 0.8) / 3
    assert headline["new/dtla_none"] == 0.3
    assert headline["new/dtla_wrong"] is None
    assert headline["new/la_policy"] == 0.2  # L = 20, not 10
    assert headline["random/bc"] is None  # N = 50 only; best returns are not headline numbers
    assert headline_metrics(rows, 20, 50, 10)["random/bc"] == 0.4
    assert headline_metrics(rows, 20, 1000, 20)["table1/idm"] == 0.5
    # Short keys: `dvc exp show` prints one column per key (README, "Change a parameter and compare").
    assert max(map(len, headline)) <= 16


def test_figure2_points_csv():
    values = table5_values(table5_rows(), 20)
    text = series_csv(figure2_series(values))
    assert text.splitlines() == [
        "method,env,n_unlabelled,return_mean,return_stderr,metric,seeds",
        "bc,GoToDoorRandom,1000,0.65,0.0289,best_return,3",   # [0.7, 0.6, 0.65]: SE 0.05 / sqrt(3)
        "bc,GoToDoorNew,1000,0.25,0.0,best_return,3",
        "la_policy,GoToDoorNew,50,0.1,0.0,best_return,3",
        "la_policy,GoToDoorNew,1000,0.3,0.0,best_return,3",
        "prompt_dtla,GoToDoorNew,50,0.2,0.0,best_return,3",
        "prompt_dtla,GoToDoorNew,1000,0.5,0.0577,best_return,3",
    ]


def test_figure2_marks_the_papers_values_and_a_lone_seed(tmp_path):
    points = paper_points()
    # The paper's Table 5: 4 methods (its Prompt-DTLA, not our paper's-recipe row) x 2 envs x 4 N.
    assert len(points) == 4 * 2 * 4
    assert points[0] == {"method": "bc", "env": "GoToDoorRandom", "n_unlabelled": 50, "return_mean": 0.31}
    assert {"method": "prompt_dtla", "env": "GoToDoorNew", "n_unlabelled": 1000, "return_mean": 0.40} in points
    # One seed at N = 10,000 beside three elsewhere: drawn, with the paper's points, without failing.
    rows = table5_rows() + seeds("prompt_dtla", "GoToDoorNew", 10000, "best_return", [0.8], n_labelled=20)
    series = figure2_series(table5_values(rows, 20))
    assert series[-1] == {"method": "prompt_dtla", "env": "GoToDoorNew", "n_unlabelled": 10000, "return_mean": 0.8,
                          "return_stderr": 0.0, "metric": "best_return", "seeds": 1}
    figure2(series, tmp_path / "figure2.png")
    assert (tmp_path / "figure2.png").stat().st_size > 1000


# The report stage's inputs, complete or refused: tests/test_report_inputs.py.


# --- The shift study's claims (dtla.report.shift), paired over one model's seeds --------------

def shift_file(by_condition: dict[str, dict[str, list[float]]], env: str = "GoToDoorNew") -> dict:
    """A prompt_shift metrics file: metrics["seeds"][seed][env][condition][key], three seeds."""
    return {"seeds": {str(s): {env: {condition: {key: values[s] for key, values in keys.items()}
                                     for condition, keys in by_condition.items()}} for s in range(3)}}


def test_reads_task_under_shift_also_needs_the_no_prompt_return():
    from dtla.report.shift import reads_task_under_shift, shift_families

    conditions = {"same_room": {"return": [0.70, 0.70, 0.70]}, "other_wall": {"return": [0.66, 0.65, 0.67]}}
    # (c) − (a) per seed [−0.04, −0.05, −0.03]: mean −0.04, sd 0.01; against −0.10, t = 0.06 / 0.005774 =
    # 10.392305, p = 1/2 − 10.392305 / (2 sqrt 110) = 0.004576 < 0.025: reproduces on its own.
    alone = reads_task_under_shift(shift_file(conditions), "m", "GoToDoorNew", "other_wall")
    assert alone.against == ("(a) same room",) and alone.verdict == "reproduces"
    assert alone.raw.above == pytest.approx(0.5 - 10.392305 / (2 * math.sqrt(110)), abs=1e-6)
    # With no prompt scored, (c) must also beat it: [0.66 − 0.60, 0.65 − 0.70, 0.67 − 0.62] = [0.06, −0.05,
    # 0.05], mean 0.02, sd 0.060828: p 0.32, so the claim is not resolved, no prompt binding.
    both = reads_task_under_shift(shift_file({**conditions, "no_prompt": {"return": [0.60, 0.70, 0.62]}}), "m",
                                  "GoToDoorNew", "other_wall")
    assert both.against == ("(a) same room", "no prompt") and both.against_shown == "no prompt"
    assert (both.interval.estimate, both.interval.sd) == pytest.approx((0.02, 0.060828), abs=1e-6)
    assert both.verdict == "not resolved"
    # No cue_conflict condition in the metrics: no "reads its task from the prompt" claim at all.
    found = shift_families({("prompt_dtla", 1000): shift_file(conditions)}, {})
    assert [f.key for f in found] == ["shift-reads-task"]


def test_reads_task_from_the_prompt_under_cue_conflict():
    from dtla.report.shift import reads_task_from_prompt, shift_families

    cue = {"return": [0.5] * 3, "prompt_colour": [0.60, 0.62, 0.64], "target": [0.20, 0.21, 0.22],
           "prompt_position": [0.10, 0.10, 0.10], "other_door": [0.1] * 3, "no_door": [0.0] * 3}
    metrics = shift_file({"cue_conflict": cue})
    claim = reads_task_from_prompt(metrics, "m", "GoToDoorNew")
    # Colour − target per seed [0.40, 0.41, 0.42]: mean 0.41, SE 0.005774, t = 71.01; colour − position
    # [0.50, 0.52, 0.54]: mean 0.52, SE 0.011547, t = 45.03, the larger p (1/2 − t / (2 sqrt(2 + t²))):
    # it binds, and both hold.
    assert [t.estimate for t in claim.tests] == pytest.approx([0.41, 0.52])
    t = 0.52 / (0.02 / math.sqrt(3))
    assert claim.against_shown == "the prompt's position"
    assert claim.raw.above == pytest.approx(0.5 - t / (2 * math.sqrt(2 + t * t)), rel=1e-6)
    assert claim.verdict == "reproduces"
    # A model that follows the mission's named door instead: contradicted against the target.
    follows = shift_file({"cue_conflict": {**cue, "target": [0.80, 0.82, 0.84], "prompt_colour": [0.1] * 3}})
    assert reads_task_from_prompt(follows, "m", "GoToDoorNew").verdict == "contradicted"
    (family,) = [f for f in shift_families({("prompt_dtla", 1000): metrics}, {}) if f.key == "shift-reads-prompt"]
    assert [c.where for c in family.claims] == [(("model", "Prompt-DTLA, N = 1000"), ("env", "GoToDoorNew"))]
    assert reads_task_from_prompt(shift_file({"same_room": {"return": [0.7] * 3}}), "m", "GoToDoorNew") is None


# --- The number to remember, and the margins' sensitivity --------------------------------------

def test_the_headline_is_the_setting_with_the_most_seeds_then_the_papers():
    three = claims.difference(by_seed([0.1, 0.2, 0.3]), by_seed([0.0] * 3), 0.0, 0.05)
    ten = claims.difference(by_seed([0.1, 0.2, 0.3] * 3 + [0.2]), by_seed([0.0] * 10), 0.0, 0.05)
    settings = [(("n", "10"),), (("n", "20"),), (("n", "50"),)]
    # The paper's headline (n = 10) has 3 seeds; n = 20 and n = 50 have 10: the first of those.
    found = claims.family("k", "t", [Claim("c", "q", (t,), where) for t, where in zip((three, ten, ten), settings)],
                          headline=(("n", "10"),))
    assert found.headline_claim.where == (("n", "20"),)
    # Among the settings with the most seeds, the paper's headline where it is one of them.
    found = claims.family("k", "t", [Claim("c", "q", (t,), where) for t, where in zip((three, ten, ten), settings)],
                          headline=(("n", "50"),))
    assert found.headline_claim.where == (("n", "50"),)


def test_the_margins_sensitivity_table_names_the_settings_that_change():
    # Per seed [0.01, 0, −0.01]: mean 0, SE 0.005774, a family of one. The margin as set, 0.025: TOST's halves
    # at t = 0.025 / 0.005774 = 4.330127, p = 1/2 − 4.330127 / (2 sqrt(18.75 + 2)) = 0.0247 < 0.025: no
    # difference; doubled, 0.05, the more so; halved, 0.0125: t = 2.165064, p = 0.081: not resolved.
    rows = seeds("prompt_dtla", "GoToDoorNew", 1000, "final_return", [0.51, 0.50, 0.49], n_labelled=20)
    rows += seeds("prompt_dtla", "GoToDoorNew", 1000, "final_return_wrong_prompt", [0.5] * 3, n_labelled=20)
    params = Params(claims={"margin_return": 0.025})
    by_scale = {1.0: fam.prompt_families(rows, params)}
    by_scale.update({scale: fam.prompt_families(rows, params.model_copy(update={"claims": claims.scaled_margins(
        params.claims, scale)})) for scale in claims.MARGIN_SCALES})
    assert [by_scale[s][0].claims[0].verdict for s in (0.5, 1.0, 2.0)] == [
        "not resolved", "no difference that matters", "no difference that matters"]
    text = render_sensitivity(by_scale)
    assert "| × 0.5 | 0 | 0 | 0 | 1 |" in text and "| × 1 (as set) | 0 | 0 | 1 | 0 |" in text
    assert ("| Ours: Prompt-DTLA uses its prompt | GoToDoorNew, N = 1000, wrong | not resolved | no difference that "
            "matters | no difference that matters |") in text
    assert claims.scaled_margins(params.claims, 2.0).margin_return == 0.05
    assert claims.scaled_margins(params.claims, 2.0).alpha == params.claims.alpha


def test_the_error_rate_stated_is_the_one_applied():
    # The glance header, docs/statistics.md and the correction say the same: each one-sided test at
    # alpha / (2 k), any wrong verdict in a family at most alpha (tests/test_statistics.py checks the levels).
    from dtla.report.tables import glance_note

    note = glance_note(0.05)
    assert "each one-sided test at 2.5% / k for a family of k settings" in note
    assert "the chance of any wrong verdict (reproduces, contradicted or no difference) in a family is at most 5%" in note
    assert "1 − 5% / k" in note
    docs = " ".join((REPO_ROOT / "docs" / "statistics.md").read_text().split())
    assert "each one-sided test at **`alpha / (2 k)`**" in docs
    assert ("the chance of any wrong verdict in a family — a wrong *reproduces*, a wrong *contradicted* or a wrong "
            "*no difference that matters*, over all three lists together — is at most `claims.alpha` = 5%") in docs
    assert "`1 − alpha / k` two-sided" in docs
    found = claims.family("k", "t", [Claim("c", "q", (claims.difference(by_seed([0.1, 0.2, 0.3]), by_seed([0.0] * 3),
                                                                         0.0, 0.05),))] * 4)
    assert found.claims[0].test_level == pytest.approx(0.05 / 8) and found.claims[0].confidence == pytest.approx(1 - 0.05 / 4)
    assert glance_note(0.05) in render_glance([found])
