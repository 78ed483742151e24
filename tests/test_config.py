"""Params files: both committed files validate, and a missing key is an error, not a silent default."""

from __future__ import annotations

import pytest
import yaml

from dtla.config import ParamsError, load_params, parse_params

from conftest import REPO_ROOT, default_params


@pytest.mark.parametrize("name", ["params.yaml", "params-paper.yaml"])
def test_committed_params_files_validate(name):
    load_params(REPO_ROOT / name)


def test_paper_params_differ_only_in_budgets():
    default = load_params(REPO_ROOT / "params.yaml")
    paper = load_params(REPO_ROOT / "params-paper.yaml")
    assert paper.lam.train_steps == 50_000 and paper.lam.warmup_steps == 10_000  # Table 2
    assert paper.labelled.max_steps == 10_000  # Table 2: decoder updates
    assert paper.lam.num_codes == default.lam.num_codes == 60


@pytest.mark.parametrize("section, key", [("lam", "beta"), ("expert", "gamma"), (None, "device")])
def test_a_missing_key_is_an_error(section, key):
    raw = default_params()
    del (raw[section] if section else raw)[key]
    dotted = f"{section}.{key}" if section else key
    with pytest.raises(ParamsError, match=f"missing key\\(s\\) {dotted};"):
        parse_params(raw)


def test_a_missing_section_is_an_error():
    raw = default_params()
    del raw["dataset"]
    with pytest.raises(ParamsError, match="missing key\\(s\\) dataset;"):
        parse_params(raw)


def test_yaml_error_names_the_line(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(default_params()) + "lam: [unclosed\n")
    with pytest.raises(ParamsError, match="not valid YAML at line"):
        load_params(path)


def test_bf16_autocast_auto_follows_the_hardware():
    import torch

    from dtla.config import resolve_bf16_autocast

    assert resolve_bf16_autocast(True, "cpu") is True and resolve_bf16_autocast(False, "cpu") is False
    # Emulated bf16 is many times slower than fp32 (25x on an AVX2-only CPU): auto asks oneDNN.
    assert resolve_bf16_autocast("auto", "cpu") == bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
