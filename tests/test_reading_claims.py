"""The reading recipe's claims on hand-worked numbers: it reads its prompt's colour under (e) and
(f), its prompt adds return under (f), it keeps our result, and Insight #2 for it; none where the
reading recipe is no model of the grid."""

from __future__ import annotations

import pytest

from dtla.report.reading import (
    reading_beats_baselines, reading_families, reading_keeps_result, reads_beyond_no_prompt, reads_prompt_colour,
)
from dtla.report.shift import chance_shares, recipe_name

READER = {  # per condition, per destination: the three seeds' shares
    "cue_conflict": {"prompt_colour": [0.70, 0.72, 0.74], "target": [0.10, 0.10, 0.10],
                     "prompt_position": [0.10, 0.09, 0.08], "other_door": [0.05, 0.05, 0.05],
                     "no_door": [0.05, 0.04, 0.03], "return": [0.1, 0.1, 0.1]},
    "no_cue": {"target": [0.65, 0.66, 0.67], "prompt_colour": [0.0] * 3, "prompt_position": [0.20, 0.20, 0.20],
               "other_door": [0.10, 0.09, 0.08], "no_door": [0.05, 0.05, 0.05], "return": [0.55, 0.57, 0.59]},
    "no_cue_no_prompt": {"target": [0.3] * 3, "prompt_colour": [0.0] * 3, "prompt_position": [0.3] * 3,
                         "other_door": [0.3] * 3, "no_door": [0.1] * 3, "return": [0.30, 0.31, 0.32]},
}
# A model that follows the ball under (e): the ball's door 0.80-0.84 against the prompt's colour 0.06.
FOLLOWER = {**READER, "cue_conflict": {**READER["cue_conflict"], "target": [0.80, 0.82, 0.84],
                                       "prompt_colour": [0.06, 0.06, 0.06]}}


def shift_metrics(conditions: dict[str, dict[str, list[float]]], envs=("GoToDoorRandom", "GoToDoorNew")) -> dict:
    return {"seeds": {str(s): {env: {c: {k: v[s] for k, v in keys.items()} for c, keys in conditions.items()}
                               for env in envs} for s in range(3)}}


def policy_metrics(values: list[float], metric: str = "final_return") -> dict:
    return {"results": [{"env": "GoToDoorNew", "metric": metric, "seed": s, "value": v} for s, v in enumerate(values)]}


def test_reads_the_prompt_colour_under_e_and_f():
    e = reads_prompt_colour(shift_metrics(READER), "m", "GoToDoorNew", "cue_conflict")
    # Against the ball's door, the prompt's position, another door, none: per seed 0.60-0.64, 0.60-0.66,
    # 0.65-0.69, 0.65-0.71; the one that binds (the smallest t) is the prompt's position, mean 0.63.
    assert e.against == ("the ball's door", "the prompt's position", "another door", "no door")
    assert e.interval.estimate == pytest.approx(0.63) and e.against_shown == "the prompt's position"
    assert e.verdict == "reproduces"
    f = reads_prompt_colour(shift_metrics(READER), "m", "GoToDoorNew", "no_cue")
    # (f): the target is the prompt's colour; against the position 0.46, another door 0.57 (sd 0.02, binds), none 0.61.
    assert f.against == ("the prompt's position", "another door", "no door")
    assert f.interval.estimate == pytest.approx(0.57) and f.verdict == "reproduces"
    ball = reads_prompt_colour(shift_metrics(FOLLOWER), "m", "GoToDoorRandom", "cue_conflict")
    assert ball.against_shown == "the ball's door" and ball.interval.estimate == pytest.approx(-0.76)
    assert ball.verdict == "contradicted"
    assert reads_prompt_colour(shift_metrics({"same_room": READER["no_cue"]}), "m", "GoToDoorNew", "no_cue") is None


def test_f_against_the_same_episodes_without_the_prompt():
    found = reads_beyond_no_prompt(shift_metrics(READER), "m", "GoToDoorNew")
    assert found.interval.estimate == pytest.approx(0.26) and found.interval.paired  # 0.25, 0.26, 0.27
    assert found.verdict == "reproduces"
    same = shift_metrics({"no_cue": READER["no_cue"], "no_cue_no_prompt": READER["no_cue"]})
    assert reads_beyond_no_prompt(same, "m", "GoToDoorNew").verdict == "no difference that matters"  # 0 on every seed
    assert reads_beyond_no_prompt(shift_metrics({"no_cue": READER["no_cue"]}), "m", "GoToDoorNew") is None


def test_keeps_our_result_within_the_return_margin():
    ours = {0: 0.70, 1: 0.71, 2: 0.72}
    kept = reading_keeps_result({0: 0.69, 1: 0.70, 2: 0.71}, ours, 1000, "final checkpoint")
    assert kept.interval.estimate == pytest.approx(-0.01) and kept.threshold == pytest.approx(-0.05)
    assert kept.verdict == "reproduces"  # −0.01 on every seed, above −0.05
    lost = reading_keeps_result({0: 0.55, 1: 0.56, 2: 0.57}, ours, 1000, "final checkpoint")
    assert lost.interval.estimate == pytest.approx(-0.15) and lost.verdict == "contradicted"
    assert reading_keeps_result({}, ours, 1000, "final checkpoint") is None


def test_over_1_4_times_every_baseline():
    table5 = {("bc", "GoToDoorNew", 1000, "final_return"): {0: 0.30, 1: 0.31, 2: 0.32},
              ("la_policy", "GoToDoorNew", 1000, "final_return"): {0: 0.40, 1: 0.40, 2: 0.40},
              ("prompt_dtla", "GoToDoorNew", 1000, "final_return"): {0: 0.1, 1: 0.1, 2: 0.1}}
    found = reading_beats_baselines(table5, {0: 0.69, 1: 0.70, 2: 0.71}, 1000, "final_return", "final checkpoint")
    # Against BC 0.69 − 1.4·0.30 = 0.270, 0.266, 0.262; against the LA policy 0.13, 0.14, 0.15 (binds).
    assert found.against == ("BC", "Latent Action Policy") and found.against_shown == "Latent Action Policy"
    assert found.interval.estimate == pytest.approx(0.14) and found.verdict == "reproduces"
    assert found.ratio[0] == pytest.approx(0.70 / 0.40)
    assert found.statement.startswith("Insight #2 for the reading recipe")
    assert reading_beats_baselines(table5, {}, 1000, "final_return", "final checkpoint") is None


def test_the_families_and_none_without_the_reading_recipe():
    shift = {("prompt_dtla", 1000): shift_metrics(FOLLOWER), ("prompt_dtla_reading", 1000): shift_metrics(READER)}
    policies = {("prompt_dtla", 1000): policy_metrics([0.70, 0.71, 0.72]),
                ("prompt_dtla_reading", 1000): policy_metrics([0.69, 0.70, 0.71])}
    table5 = {("la_policy", "GoToDoorNew", 1000, "final_return"): {0: 0.40, 1: 0.40, 2: 0.40}}
    found = {f.key: f for f in reading_families(shift, policies, table5)}
    assert list(found) == ["reading-reads-prompt", "reading-beats-no-prompt", "reading-keeps-result", "reading-ratio"]
    reads = found["reading-reads-prompt"]
    assert [dict(c.where)["condition"] for c in reads.claims] == ["(e) cue conflict", "(f) no cue"] * 2
    assert {dict(c.where)["model"] for c in reads.claims} == {"Prompt-DTLA, reading recipe, N = 1000"}
    assert reads.headline_claim.where[1:] == (("env", "GoToDoorNew"), ("condition", "(f) no cue"))
    assert all(c.verdict == "reproduces" for f in found.values() for c in f.claims)
    # The policy files hold the final checkpoint only: no best-checkpoint claims.
    assert [dict(c.where)["checkpoint"] for c in found["reading-keeps-result"].claims] == ["final checkpoint"]
    assert reading_families({("prompt_dtla", 1000): shift_metrics(READER)}, policies, table5) == []
    assert reading_families({("prompt_dtla_reading", 1000): None}, {}, table5) == []  # in the grid, not yet run


def test_recipe_names_and_chance():
    assert recipe_name("prompt_dtla_reading") == "Prompt-DTLA, reading recipe"
    assert recipe_name("prompt_dtla_reading_no_ball_edit") == "Prompt-DTLA, reading recipe, variant no_ball_edit"
    with pytest.raises(ValueError, match="unknown Prompt-DTLA stage"):
        recipe_name("prompt_dtla_other")
    assert chance_shares("no_cue") == {"target": 0.25, "prompt_position": 0.25, "other_door": 0.5, "no_door": 0.0}
    assert chance_shares("cue_conflict") == {"target": 0.25, "prompt_colour": 0.25, "prompt_position": 0.25,
                                             "other_door": 0.25, "no_door": 0.0}
    assert chance_shares("same_room") == {"target": 0.25, "other_door": 0.75, "no_door": 0.0}


def test_the_destination_shares_figure(tmp_path):
    from dtla.report.figures import destination_share_rows, destination_shares_figure

    metrics = {"seeds": {"0": {"GoToDoorNew": {"no_cue": {"target": 0.6, "prompt_position": 0.2, "other_door": 0.1,
                                                          "no_door": 0.1, "prompt_colour": 0.0, "return": 0.5}}},
                         "1": {"GoToDoorNew": {"no_cue": {"target": 0.4, "prompt_position": 0.4, "other_door": 0.2,
                                                          "no_door": 0.0, "prompt_colour": 0.0, "return": 0.3}}}}}
    rows = destination_share_rows({("prompt_dtla_reading", 1000): metrics, ("prompt_dtla", 1000): None})
    # (f)'s four destinations (the prompt's colour is the target there), mean over the two seeds, chance beside.
    assert [(r["destination"], r["share"], r["chance"], r["seeds"]) for r in rows] == [
        ("target", pytest.approx(0.5), 0.25, 2), ("prompt_position", pytest.approx(0.3), 0.25, 2),
        ("other_door", pytest.approx(0.15), 0.5, 2), ("no_door", pytest.approx(0.05), 0.0, 2)]
    assert {(r["model"], r["env"], r["condition"]) for r in rows} == {
        ("Prompt-DTLA, reading recipe, N = 1000", "GoToDoorNew", "no_cue")}
    path = tmp_path / "destination_shares.png"
    destination_shares_figure(rows, path)
    first = path.read_bytes()
    destination_shares_figure(rows, path)
    assert first[:8] == b"\x89PNG\r\n\x1a\n" and path.read_bytes() == first  # the same bytes on a rerun
