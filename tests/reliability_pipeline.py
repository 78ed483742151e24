"""Helpers shared by the reliability tests (issue 4): one tiny pipeline, run once per session.

Several test modules need a repository in which every stage has already run (to check that a
bad input leaves its outputs untouched, to compare a rerun's hashes, to push to a remote).
:func:`built_pipeline` runs it once and hands out the path; tests that change anything work
on a :func:`copy_repo` of it.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path
from typing import Any

import yaml

from conftest import REPO_ROOT, make_dvc_repo, run, tiny_params

# The tiny params, with an expert that trains for about 10 s so that the interruption test
# can kill it mid-run. ``labelled`` is set because its defaults (up to 75 labelled
# trajectories) do not fit the tiny dataset of 48 and would fail validation.
PIPELINE_PARAMS: dict[str, Any] = tiny_params({
    "expert": {"total_env_steps": 12288},
    "labelled": {"n_trajectories": [4, 8]},
})
PPO_UPDATES = 12288 // (4 * 64)  # total_env_steps // (num_envs * rollout_steps)

# DVCLive logs whose values are wall-clock rates, not results: they differ between runs.
TIMING_LOGS = {"SPS.tsv"}

_built: dict[str, Path] = {}


def dvc_stages() -> dict[str, dict[str, Any]]:
    """The stages of this repository's ``dvc.yaml``, by name."""
    return yaml.safe_load((REPO_ROOT / "dvc.yaml").read_text())["stages"]


def built_pipeline(factory) -> Path:
    """A tiny repository in which ``dvc repro`` has run every stage (built once per session)."""
    if "repo" not in _built:
        root = make_dvc_repo(factory.mktemp("pipeline") / "repo", PIPELINE_PARAMS)
        run(["dvc", "repro"], root)
        _built["repo"] = root
    return _built["repo"]


def copy_repo(source: Path, destination: Path) -> Path:
    """A copy of a repository, its git history, DVC cache and workspace included."""
    shutil.copytree(source, destination, symlinks=True)
    return destination


def file_hashes(root: Path, *folders: str) -> dict[str, str]:
    """md5 of every file under the given folders of ``root``, keyed by relative path."""
    hashes = {}
    for folder in folders:
        for path in sorted((root / folder).rglob("*")):
            if path.is_file():
                hashes[str(path.relative_to(root))] = hashlib.md5(path.read_bytes()).hexdigest()
    return hashes


def output_hashes(root: Path) -> dict[str, str]:
    """What must be byte-identical between two runs of the same params.

    Every out's md5 as ``dvc.lock`` records it, except plots folders (DVCLive training logs):
    those are compared file by file, leaving out the logs of wall-clock rates.
    """
    plots = {next(iter(p)) if isinstance(p, dict) else p
             for stage in dvc_stages().values() for p in stage.get("plots", [])}
    lock = yaml.safe_load((root / "dvc.lock").read_text())
    hashes = {}
    for name, stage in lock["stages"].items():
        for out in stage.get("outs", []):
            if out["path"] in plots:
                logs = file_hashes(root, out["path"])
                hashes.update({path: md5 for path, md5 in logs.items() if Path(path).name not in TIMING_LOGS})
            else:
                hashes[f"{name}: {out['path']}"] = out["md5"]
    return hashes
