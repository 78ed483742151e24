"""The pipeline without the egocentric prior, beside the default one (``no_prior`` in params.yaml).

Its stages run the default stages' code with one switch: the vanilla LAM is ``lam`` with
``invariant_idm: false`` and K codes, the plain VPT IDM is ``idm`` with ``invariant_idm: false``,
and what is built on them reads them. Checked here: the paths of each variant (by hand), the
teacher-forced accuracy on a hand-made case, and, in the shared tiny pipeline, what the stages
wrote and which params they answer to.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from dtla.training import outputs as out
from dtla.training import prompt_dtla as training
from dtla.training.prompt_dtla import Segment, teacher_forced_accuracy


def test_each_variant_has_its_own_paths():
    k6, plain = out.no_prior(6), out.no_prior()
    assert (k6.name, plain.name, out.DEFAULT.name) == ("no_prior_k6", "no_prior", "")
    assert out.lam_model(0, out.DEFAULT) == Path("data/lam/seed_0/model.pt")
    assert out.lam_model(1, k6) == Path("data/lam_no_prior/k6/seed_1/model.pt")
    assert out.lam_metrics(1, k6) == Path("reports/metrics/lam_no_prior/k6/seed_1.json")
    assert out.lam_live_dir(1, k6) == Path("reports/lam_no_prior/k6/seed_1")
    assert out.action_model("decoder", 2, 10, k6) == Path("data/decoder_no_prior/k6/n10/seed_2.pt")
    assert out.action_model("idm", 2, 10, plain) == Path("data/idm_no_prior/n10/seed_2.pt")
    assert out.table1_metrics("decoder", 0, 10, k6) == Path("reports/metrics/table1/decoder_no_prior_k6_n10/seed_0.json")
    assert out.policy_metrics("vpt_bc", 1000, 20, plain) == Path("reports/metrics/policies/vpt_bc_no_prior_l20_n1000.json")
    assert out.la_policy_checkpoints(50, 0, k6) == Path("data/policies/la_policy_no_prior_k6_n50/seed_0_checkpoints.pt")
    assert out.policy_stage_name("prompt_dtla_paper", 1000, None, k6) == "prompt_dtla_paper_no_prior_k6_n1000"


@pytest.mark.parametrize("make", [
    lambda: out.lam_model(0, out.no_prior()),            # a vanilla LAM needs its K
    lambda: out.action_model("idm", 0, 10, out.no_prior(6)),  # an IDM has no codes
    lambda: out.Variant(prior=True, num_codes=6),       # the default's K is lam.num_codes
])
def test_a_variant_that_does_not_exist_is_refused(make):
    with pytest.raises(ValueError):
        make()


def test_teacher_forced_accuracy_by_hand(monkeypatch):
    """Two codes a = (1, 0), b = (0, 1); the decoder reads code a as action 0, b as action 1.
    Task 0 has two demonstrations (2 and 3 transitions), task 1 one (skipped: no prompt).
    The stand-in transformer predicts the true latents, except that it says b for the first
    transition of every demonstration: of the 5 scored transitions, 1 code is wrong (demonstration
    0's first; demonstration 1's first is b) -> 4/5.
    True actions: demonstration 0 (codes a, a) did 0, 1; demonstration 1 (codes b, a, a) did 1, 0, 0.
    Decoded: [b, a] -> 1, 0 (0 of 2 right); [b, a, a] -> 1, 0, 0 (3 of 3) -> 3/5."""
    a, b = np.array([1.0, 0.0], np.float32), np.array([0.0, 1.0], np.float32)
    room = np.zeros((9, 9, 3), np.uint8)
    demos = [Segment(np.stack([room] * 3), np.stack([a, a])), Segment(np.stack([room] * 4), np.stack([b, a, a])),
             Segment(np.stack([room] * 2), np.stack([a]))]
    actions = [np.array([0, 1]), np.array([1, 0, 0]), np.array([0])]

    def first_says_b(model, tokens):
        predicted = tokens.targets.clone()
        own = tokens.has_target & (tokens.trajectory == 1)
        for row in range(predicted.shape[0]):
            first = int(torch.nonzero(own[row])[0])
            predicted[row, first] = torch.from_numpy(b)
        return predicted

    monkeypatch.setattr(training, "predict", first_says_b)
    model = SimpleNamespace(eval=lambda: None, config=SimpleNamespace(latent_dim=2), start=torch.zeros(1),
                            latents=SimpleNamespace(codes=torch.from_numpy(np.stack([a, b])), snap=lambda z: z))
    decoder = type("Decoder", (), {"eval": lambda self: None, "__call__": lambda self, z: z})()  # logits = code
    scores = teacher_forced_accuracy(model, decoder, demos, np.array([0, 0, 1]), actions)
    assert scores == {"teacher_forced_code_accuracy": 4 / 5, "teacher_forced_action_accuracy": 3 / 5}


# --- the shared tiny pipeline ---------------------------------------------------------------
pipeline = pytest.mark.slow


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    from reliability_pipeline import built_pipeline

    return built_pipeline(tmp_path_factory)


def checkpoint_config(path: Path) -> dict:
    return torch.load(path, weights_only=True)["config"]


@pipeline
def test_the_vanilla_lam_and_the_plain_idm_drop_the_prior_and_nothing_else(built):
    from reliability_pipeline import PIPELINE_PARAMS

    default, vanilla = (checkpoint_config(built / out.lam_model(0, v)) for v in (out.DEFAULT, out.no_prior(6)))
    assert (default["invariant_idm"], default["num_codes"]) == (True, PIPELINE_PARAMS["lam"]["num_codes"])
    assert (vanilla["invariant_idm"], vanilla["num_codes"]) == (False, 6)
    assert {k: v for k, v in vanilla.items() if k not in ("invariant_idm", "num_codes")} == \
           {k: v for k, v in default.items() if k not in ("invariant_idm", "num_codes")}
    n = PIPELINE_PARAMS["labelled"]["n_trajectories"][0]
    idms = [checkpoint_config(built / out.action_model("idm", 0, n, v)) for v in (out.DEFAULT, out.no_prior())]
    assert (idms[0]["invariant_idm"], idms[1]["invariant_idm"]) == (True, False)


@pipeline
def test_every_no_prior_row_names_its_variant(built):
    from dtla.report.results import read_csv

    rows = read_csv((built / "reports/results.csv").read_text())
    variants = {(row["method"], row["variant"]) for row in rows}
    assert variants == {(m, "") for m in ("lam_decoder", "vpt_idm", "bc", "vpt_bc", "la_policy", "prompt_dtla",
                                          "prompt_dtla_paper")} | {
        ("lam_decoder", "no_prior_k6"), ("vpt_idm", "no_prior"), ("vpt_bc", "no_prior"), ("la_policy", "no_prior_k6"),
        ("prompt_dtla", "no_prior_k6"), ("prompt_dtla_paper", "no_prior_k6")}
    teacher = [row for row in rows if row["metric"].startswith("teacher_forced")]
    assert {(row["method"], row["variant"]) for row in teacher} == {
        ("prompt_dtla", ""), ("prompt_dtla_paper", ""), ("prompt_dtla", "no_prior_k6"), ("prompt_dtla_paper", "no_prior_k6")}
    assert all(0.0 <= row["value"] <= 1.0 for row in teacher)
    summary = json.loads((built / out.policy_metrics("prompt_dtla", 16, None, out.no_prior(6))).read_text())
    assert summary["variant"] == "no_prior_k6"
