"""The report without the egocentric prior: results.csv's variant column,
Table 1's no-prior columns, claims and LAM table, Tables 3-4's no-prior rows, Table 5's 2 x 2,
each against numbers worked out by hand."""

from __future__ import annotations

import json
import math

import pytest

from dtla.config import Params
from dtla.report.results import (
    COLUMNS, ResultsError, aggregate, check_row, code_purity, headline_metrics, read_csv, table5_values, to_csv,
)
from dtla.report import families as fam
from dtla.report.tables import prompt_dtla_diagnosis, render_lam_codes, render_tables, table1_bar
from dtla.training import outputs as out
from dtla.stages import report as report_stage
from test_report import row, seeds


def test_variant_column_is_last_and_empty_for_the_default_rows():
    assert COLUMNS[-1] == "variant" and COLUMNS[:-1] == (
        "table", "method", "env", "n_labelled", "n_unlabelled", "seed", "metric", "value")
    rows = [row("vpt_idm", 10, 0, 0.75), row("vpt_idm", 10, 0, 0.5, variant="no_prior")]
    text = to_csv(rows)
    assert text.splitlines()[1:] == ["1,vpt_idm,GoToDoorRandom,10,,0,accuracy,0.75,",
                                     "1,vpt_idm,GoToDoorRandom,10,,0,accuracy,0.5,no_prior"]
    assert [r["variant"] for r in read_csv(text)] == ["", "no_prior"]
    # A results.csv written before the column existed reads as default rows.
    old = "table,method,env,n_labelled,n_unlabelled,seed,metric,value\n1,vpt_idm,GoToDoorRandom,10,,0,accuracy,0.75\n"
    assert read_csv(old) == rows[:1]


def test_check_row_knows_the_variants_of_outputs_and_refuses_others():
    for variant in (out.DEFAULT, out.no_prior(), out.no_prior(60), out.no_prior(6)):
        assert check_row(row("vpt_idm", 10, 0, 0.9, variant=variant.name), "x.json")["variant"] == variant.name
    for bad in ("prior", "no_prior_k", "no_prior_k06", "no_prior_k6_x", None):
        with pytest.raises(ResultsError, match=r"variant = .*; allowed: \"\" \(the default\), \"no_prior\", "
                                               r"\"no_prior_k<K>\""):
            check_row(row("vpt_idm", 10, 0, 0.9, variant=bad), "x.json")
    with pytest.raises(ResultsError, match=r"lacks \['variant'\]"):
        check_row({k: v for k, v in row("vpt_idm", 10, 0, 0.9).items() if k != "variant"}, "x.json")


def test_variant_rows_stay_out_of_the_default_tables_and_headline():
    rows = [row("lam_decoder", 10, s, v) for s, v in enumerate([0.8, 0.9])]
    rows += [row("lam_decoder", 10, s, 0.1, variant="no_prior_k60") for s in range(2)]
    rows += seeds("prompt_dtla", "GoToDoorNew", 1000, "final_return", [0.6], n_labelled=20)
    rows += seeds("prompt_dtla", "GoToDoorNew", 1000, "final_return", [0.2], n_labelled=20, variant="no_prior_k60")
    key = (1, "lam_decoder", "GoToDoorRandom", 10, None, "accuracy")
    assert aggregate(rows)[key] == [0.8, 0.9] and aggregate(rows, "no_prior_k60")[key] == [0.1, 0.1]
    assert table5_values(rows, 20)[("prompt_dtla", "GoToDoorNew", 1000, "final_return")] == [0.6]
    assert table5_values(rows, 20, "no_prior_k60")[("prompt_dtla", "GoToDoorNew", 1000, "final_return")] == [0.2]
    headline = headline_metrics(rows, 20, 1000, 10)
    assert headline["table1/lam"] == 0.85 and headline["new/dtla"] == 0.6


def test_code_purity_by_hand():
    # Code 0: 5 of its 6 transitions carry its majority action; code 3: 2 of 4 (a tie). (5 + 2) / 10.
    assert code_purity({"0": [5, 1, 0, 0, 0, 0], "3": [0, 2, 2, 0, 0, 0]}) == pytest.approx(0.7)
    assert code_purity({"1": [0, 7, 0, 0, 0, 0]}) == 1.0


def table1_rows():
    """n = 10 on GoToDoorRandom: the decoder with the prior, the plain IDM, the vanilla LAMs' decoders."""
    rows = [row("lam_decoder", 10, s, v) for s, v in enumerate([0.98, 0.97, 0.99])]
    rows += [row("vpt_idm", 10, s, v, variant="no_prior") for s, v in enumerate([0.66, 0.67, 0.68])]
    rows += [row("lam_decoder", 10, s, v, variant="no_prior_k60") for s, v in enumerate([0.72, 0.73, 0.74])]
    rows += [row("lam_decoder", 10, s, 0.60, variant="no_prior_k6") for s in range(3)]
    return rows


def test_table1_no_prior_columns_and_the_claim_of_each_pairing():
    text = render_tables(table1_rows(), Params())
    assert ("| labelled trajectories | VPT IDM, prior (ours) | VPT IDM (paper) | LAM + decoder, prior (ours) "
            "| action decoder (paper) | plain VPT IDM, no prior (ours) | vanilla LAM (K = 60) + decoder, no prior (ours) "
            "| vanilla LAM (K = 6) + decoder, no prior (ours) |") in text
    assert ("| 10 | — | 0.81 ± 0.01 | 0.980 ± 0.006 (3) | 0.97 ± 0.01 | 0.670 ± 0.006 (3) | 0.730 ± 0.006 (3) "
            "| 0.600 ± 0.000 (3) |") in text
    found = {f.key: f.claims for f in fam.table1_families(table1_rows(), Params())}
    # No IDM with the prior: no fair claim with it. Paired over seeds: K = 60 − the plain IDM is 0.06 on
    # every seed, the point. K = 6: [−0.06, −0.07, −0.08], sd 0.01, SE 0.005774, 2 df: ± 4.302653 * 0.005774
    # = 0.024841; p below 0 at t = 12.124356: 1 − F = 0.003376, Bonferroni over the family's two: 0.006753 <
    # 0.025; shown at that level, ± t(0.9875, 2) · 0.005774 = 6.205347 · 0.005774 = 0.035829. The paper's
    # pairing: [0.32, 0.30, 0.31], 0.31 ± 0.024841.
    assert list(found) == ["insight-1-fair-no-prior", "insight-1-papers-pairing"]
    k60, k6 = found["insight-1-fair-no-prior"]
    (papers,) = found["insight-1-papers-pairing"]
    assert [c.where for c in (k60, k6, papers)] == [
        (("K", "60"), ("env", "GoToDoorRandom"), ("n", "10")), (("K", "6"), ("env", "GoToDoorRandom"), ("n", "10")),
        (("env", "GoToDoorRandom"), ("n", "10"))]
    assert [v for c in (k60, k6, papers) for v in (c.interval.estimate, c.interval.low, c.interval.high)] == \
        pytest.approx([0.06, 0.06, 0.06, -0.07, -0.094841, -0.045159, 0.31, 0.285159, 0.334841], abs=1e-6)
    assert k6.adjusted.below == pytest.approx(2 * (0.5 - 12.124356 / (2 * math.sqrt(2 + 147))), abs=1e-6)
    assert [c.verdict for c in (k60, k6, papers)] == ["reproduces", "contradicted", "reproduces"]
    assert ("| 60 | GoToDoorRandom | 10 | +0.060 | 97.5% [+0.060, +0.060] (every seed the same) | 0.730 / 0.670 | 3 "
            "| **reproduces** |  |") in text
    assert "| 6 | GoToDoorRandom | 10 | -0.070 | 97.5% [-0.106, -0.034] | 0.600 / 0.670 | 3 | **contradicted** |  |" in text
    values = {}
    for r in table1_rows():
        values.setdefault((r["variant"], r["method"], r["env"], r["n_labelled"]), []).append(r["value"])
    assert table1_bar(values, "GoToDoorRandom") == ["Bar (decoder ≥ the paper's value to two decimals at every n): met."]


def test_lam_table_one_row_per_variant():
    lams = {"": {"codes_in_use": [3, 3, 3], "reconstruction_loss": [0.2, 0.2, 0.2], "purity/GoToDoorRandom": [1.0] * 3},
            "no_prior_k60": {"codes_in_use": [57, 58, 59], "purity/GoToDoorNew": [0.7, 0.8, 0.9]}}
    text = render_lam_codes(lams, Params())
    assert "| LAM | codes in use | reconstruction loss | purity GoToDoorRandom | purity GoToDoorNew |" in text
    assert "| LAM with the prior (K = 60) | 3.000 ± 0.000 (3) | 0.200 ± 0.000 (3) | 1.000 ± 0.000 (3) | — |" in text
    # [57, 58, 59]: SE 1 / sqrt(3) = 0.577; [0.7, 0.8, 0.9]: SE 0.1 / sqrt(3) = 0.058.
    assert "| vanilla LAM, no prior (K = 60) | 58.000 ± 0.577 (3) | — | — | 0.800 ± 0.058 (3) |" in text
    assert "| vanilla LAM, no prior (K = 6) | — | — | — | — |" in text
    assert render_lam_codes({"": {}}, Params()) == ""


def test_tables34_no_prior_rows_and_downstream_claims():
    rows = seeds("vpt_bc", "GoToDoorRandom", 50, "best_test_return", [0.20] * 3, table=3, n_labelled=20,
                 variant="no_prior")
    rows += seeds("la_policy", "GoToDoorRandom", 50, "best_test_return", [0.3, 0.4, 0.5], table=4, n_labelled=20,
                  variant="no_prior_k60")
    rows += seeds("vpt_bc", "GoToDoorRandom", 50, "best_test_return", [0.9] * 3, table=3, n_labelled=20)  # with the prior
    text = render_tables(rows, Params())
    table3 = text.split("## Table 3")[1].split("## Table 4")[0]
    before, after = table3.split("### Without the egocentric prior: VPT-BC on the plain VPT IDM's labels")
    assert "| 20 | 50 | — | 0.900 ± 0.000 (3) | — | 0.26 ± 0.02 | — | — | — |" in before
    assert "| 20 | 50 | — | 0.200 ± 0.000 (3) | — | 0.26 ± 0.02 | — | — | — |" in after
    table4 = text.split("## Table 4")[1].split("## Table 5")[0]
    assert "### Without the egocentric prior: the LA policy on the vanilla LAM (K = 60), decoded by its own decoder" in table4
    assert "| 20 | 50 | — | 0.400 ± 0.058 (3) | — | 0.26 ± 0.03 | — | — | — |" in table4
    # Per seed [0.1, 0.2, 0.3]: 0.2 ± 4.302653 * 0.057735 = 0.248414, not resolved; d = 2 at 2.5%, 80% power:
    # 5 seeds (tests/test_statistics.py's method). The default LA policy has no rows, so no default claim.
    (downstream,) = fam.tables34_families(rows, Params())
    assert downstream.key == "insight-1-downstream-no-prior"
    assert downstream.wording == "Insight #1 downstream without the prior (vanilla LAM; plain VPT IDM), the LA policy beats VPT-BC"
    (claim,) = downstream.claims
    assert claim.where == (("K", "60"), ("L", "20"), ("N", "50"), ("env", "GoToDoorRandom"),
                           ("checkpoint", "best checkpoint, re-scored"))
    assert ("| 60 | 20 | 50 | GoToDoorRandom | best checkpoint, re-scored | +0.200 | 95% [-0.048, +0.448] | 0.400 / 0.200 "
            "| 3 | **not resolved** | 5 (holds) |") in text


def test_prompt_dtla_2x2_with_controls_teacher_forcing_and_the_decoder():
    rows = []
    for variant, right, code, action in (("", 0.7, 0.99, 0.99), ("no_prior_k60", 0.4, 0.9, 0.7)):
        for metric, value in (("final_return", right), ("final_return_wrong_prompt", 0.2),
                              ("teacher_forced_code_accuracy", code), ("teacher_forced_action_accuracy", action)):
            rows += seeds("prompt_dtla", "GoToDoorNew", 1000, metric, [value] * 3, n_labelled=20, variant=variant)
    rows += [row("lam_decoder", 20, s, 0.72, env="GoToDoorNew", variant="no_prior_k60") for s in range(3)]
    text = render_tables(rows, Params()).split("## Table 5 without the prior")[1]
    new = text.split("### N = 1000, GoToDoorNew")[1]
    assert ("| LAM with the prior (K = 60) | ours | — | 0.700 ± 0.000 (3) | 0.200 ± 0.000 (3) | — | 0.990 ± 0.000 (3) "
            "| 0.990 ± 0.000 (3) | — |") in new
    assert "| LAM with the prior (K = 60) | the paper's | — | — | — | — | — | — | — |" in new
    assert ("| vanilla LAM, no prior (K = 60) | ours | — | 0.400 ± 0.000 (3) | 0.200 ± 0.000 (3) | — | 0.900 ± 0.000 (3) "
            "| 0.700 ± 0.000 (3) | 0.720 ± 0.000 (3) |") in new
    # 1 - 0.7 = 0.3 of the actions lost: 1 - 0.72 = 0.28 by the decoder, 0.72 - 0.7 = 0.02 by the codes.
    (sentence,) = [line for line in new.splitlines() if line.startswith("- ")]
    assert sentence == (
        "- Vanilla LAM, no prior (K = 60), our recipe: final return with the right prompt 0.400 against 0.700 with "
        "the prior (-0.300). Teacher-forced, the transformer predicts the LAM's code on 0.900 of the held-out "
        "transitions (with the prior: 0.990), and the decoder turns its prediction into the true action on 0.700 "
        "(with the prior: 0.990); on the LAM's own codes the decoder is 0.720 accurate (Table 1). So of the 0.300 of "
        "actions lost, 0.280 the decoder loses even given the LAM's own code and 0.020 the transformer's codes add: "
        "mostly the decoder.")
    assert "GoToDoorRandom\n\n| LAM" in text and "- Vanilla" not in text.split("### N = 1000, GoToDoorNew")[0]


def test_diagnosis_names_the_latents_where_the_transformer_misses():
    ours = {"final_return": 0.3, "teacher_forced_code_accuracy": 0.3, "teacher_forced_action_accuracy": 0.4}
    # 0.6 lost: 0.1 by the decoder (0.9 accurate), 0.5 by the transformer's codes.
    assert prompt_dtla_diagnosis("x", ours, {}, 0.9).endswith(
        "So of the 0.600 of actions lost, 0.100 the decoder loses even given the LAM's own code and 0.500 the "
        "transformer's codes add: mostly the latents the transformer learns from.")
    assert "the latents are not the cause" in prompt_dtla_diagnosis("x", ours, {}, 0.35)
    assert prompt_dtla_diagnosis("x", ours, {}, None) is None


def test_report_stage_expects_every_no_prior_file_and_reads_the_lams(tmp_path, monkeypatch):
    params = Params()
    files = report_stage.expected_metrics_files(params)
    seeds_, ns = params.seeds, params.labelled.n_trajectories
    for seed in seeds_:
        for n in ns:
            for k in params.no_prior.lam_num_codes:
                assert out.table1_metrics("decoder", seed, n, out.no_prior(k)) in files
            assert out.table1_metrics("idm", seed, n, out.no_prior()) in files
    # Two default models, one per vanilla LAM, the plain IDM: each seed of both lists x n (every Table 1
    # cell holds ten replicates); then every policy stage.
    n_models = 2 + len(params.no_prior.lam_num_codes) + 1
    assert len(files) == (n_models * (len(seeds_) + len(params.claims.seeds)) * len(ns)
                          + len(out.policy_metrics_files(params)))
    assert len(set(files)) == len(files)

    monkeypatch.chdir(tmp_path)
    for seed, used in ((0, 57), (1, 59)):
        path = out.lam_metrics(seed, out.no_prior(60))
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({"final": {"codes_in_use": used, "reconstruction_loss": 0.1}}))
        decoder = out.table1_metrics("decoder", seed, min(ns), out.no_prior(60))
        decoder.parent.mkdir(parents=True, exist_ok=True)
        decoder.write_text(json.dumps({"code_action_counts": {"GoToDoorNew": {"0": [3, 1, 0, 0, 0, 0]}}}))
    stats = report_stage.lam_statistics(params)
    assert stats["no_prior_k60"] == {"codes_in_use": [57, 59], "reconstruction_loss": [0.1, 0.1],
                                     "purity/GoToDoorNew": [0.75, 0.75]}
    assert stats[""] == {} and stats["no_prior_k6"] == {}
