"""results.csv and tables.md: tidy rows, mean +- standard error by hand, the verdict lines."""

from __future__ import annotations

import json

import pytest

from dtla.report.results import (
    COLUMNS, ResultsError, check_row, gather_results, mean_and_standard_error, read_csv, to_csv,
)
from dtla.report.tables import render_tables, table1_verdict


def row(method, n, seed, value, env="GoToDoorRandom", n_unlabelled=None):
    return {"table": 1, "method": method, "env": env, "n_labelled": n, "n_unlabelled": n_unlabelled,
            "seed": seed, "metric": "accuracy", "value": value}


def test_mean_and_standard_error_by_hand():
    # mean 0.9; sample variance ((0.1)^2 + 0 + (0.1)^2) / 2 = 0.01; SE = sqrt(0.01 / 3).
    mean, error = mean_and_standard_error([0.8, 0.9, 1.0])
    assert mean == pytest.approx(0.9) and error == pytest.approx((0.01 / 3) ** 0.5)
    assert mean_and_standard_error([0.5]) == (0.5, 0.0)


def test_csv_round_trip_has_the_fixed_columns_and_empty_cells():
    rows = [row("vpt_idm", 10, 0, 0.75), row("lam_decoder", 10, 0, 0.5, n_unlabelled=10000)]
    text = to_csv(rows)
    assert text.splitlines()[0] == ",".join(COLUMNS)
    assert text.splitlines()[1] == "1,vpt_idm,GoToDoorRandom,10,,0,accuracy,0.75"
    assert read_csv(text) == rows


def test_gather_results_sorts_and_checks_names(tmp_path):
    (tmp_path / "a.json").write_text(json.dumps({"results": [row("vpt_idm", 20, 1, 0.9), row("lam_decoder", 10, 0, 1.0)]}))
    (tmp_path / "b.json").write_text(json.dumps({"no_results": 1}))
    rows = gather_results(tmp_path)
    assert [(r["method"], r["n_labelled"]) for r in rows] == [("lam_decoder", 10), ("vpt_idm", 20)]
    with pytest.raises(ResultsError, match="method = 'lam'"):
        check_row(row("lam", 10, 0, 1.0), "x.json")


def test_table1_verdict_and_rendering():
    rows = [row("lam_decoder", 10, s, v) for s, v in enumerate([0.98, 0.97, 0.99])]
    rows += [row("vpt_idm", 10, s, v) for s, v in enumerate([0.80, 0.82, 0.81])]
    rows += [row("lam_decoder", 20, s, 0.95) for s in range(3)] + [row("vpt_idm", 20, s, 0.96) for s in range(3)]
    text = render_tables(rows)
    assert "| 10 | 0.810 ± 0.006 (3) | 0.81 ± 0.01 | 0.980 ± 0.006 (3) | 0.97 ± 0.01 |" in text
    lines = table1_verdict({("lam_decoder", "GoToDoorRandom", 10): [0.98, 0.97, 0.99],
                            ("vpt_idm", "GoToDoorRandom", 10): [0.80, 0.82, 0.81],
                            ("lam_decoder", "GoToDoorRandom", 20): [0.95] * 3,
                            ("vpt_idm", "GoToDoorRandom", 20): [0.96] * 3}, "GoToDoorRandom")
    assert "reproduces in part" in lines[0] and "n = 10 only" in lines[0]
    assert "n=10: +0.170" in lines[0] and "n=20: -0.010" in lines[0]
    assert lines[1] == "Bar (decoder ≥ the paper's value to two decimals at every n): not met at n = 20."
    assert "GoToDoorNew" not in text  # no rows, no section
