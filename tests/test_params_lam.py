"""Bad values in the lam / labelled / decoder / idm sections stop with one clear line.

(The bad-input cases for ``lam`` and the labelled grid also run in test_reliability_params.py;
these are the rest of these sections' cases, and the stages' command-line grid check.)
"""

from __future__ import annotations

import pytest

from conftest import deep_update, tiny_params
from dtla.config import ParamsError, parse_params
from dtla.training.outputs import check_in_grid

CASES = [
    ({"lam": {"num_codes": -1}}, "lam.num_codes = -1"),
    ({"lam": {"code_dim": 0}}, "lam.code_dim = 0"),
    ({"lam": {"learning_rate": -3.0e-4}}, "lam.learning_rate = -0.0003"),
    ({"lam": {"ema_decay": 1.0}}, "lam.ema_decay = 1.0"),
    ({"lam": {"idm_input": "both"}}, "lam.idm_input = 'both'"),
    ({"lam": {"encoder": {"kernel_sizes": [3, 3, 2]}}}, "must have the same length"),
    ({"decoder": {"learning_rate": 0.0}}, "decoder.learning_rate = 0.0"),
    ({"decoder": {"latent": "codes"}}, "decoder.latent = 'codes'"),
    ({"idm": {"learning_rate": 0.0}}, "idm.learning_rate = 0.0"),
    ({"labelled": {"n_trajectories": []}}, "labelled.n_trajectories = []"),
    ({"labelled": {"n_trajectories": [1, 4]}}, "each needs >= 2"),
    ({"labelled": {"n_trajectories": [4, 4]}}, "must not repeat"),
    ({"labelled": {"n_trajectories": [4, 49]}}, "allowed: each value in 2..48"),
    ({"labelled": {"validation_fraction": 1.0}}, "labelled.validation_fraction = 1.0"),
    ({"seeds": []}, "seeds = []"),
]


@pytest.mark.parametrize("override, expected", CASES, ids=[c[1] for c in CASES])
def test_bad_values_are_refused_with_the_key(override, expected):
    with pytest.raises(ParamsError) as error:
        parse_params(deep_update(tiny_params(), override))
    message = str(error.value)
    assert expected in message and "\n" not in message


def test_tiny_and_default_params_are_valid():
    parse_params(tiny_params())


def test_grid_point_must_be_in_params():
    check_in_grid("seed", 1, [0, 1, 2])
    with pytest.raises(ParamsError, match=r"--n-labelled 12 is not in params.yaml's list \[10, 15\]"):
        check_in_grid("n-labelled", 12, [10, 15])
