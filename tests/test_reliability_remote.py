"""Results travel through a DVC remote.

The tiny pipeline's outputs are pushed to a local-directory remote (the same commands work
with an S3 or SSH remote); a fresh ``git clone`` pulls them and then has nothing to rerun, even
once its Python has written byte-code into the source folders that stages depend on.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from conftest import run
from reliability_pipeline import built_pipeline, copy_repo, file_hashes, output_hashes


@pytest.fixture(scope="module")
def pushed(tmp_path_factory) -> tuple[Path, Path]:
    """(origin, remote): a repo whose run is committed (dvc.lock, reports/) and pushed."""
    scratch = tmp_path_factory.mktemp("remote")
    origin = copy_repo(built_pipeline(tmp_path_factory), scratch / "origin")
    remote = scratch / "storage"
    run(["dvc", "remote", "add", "-d", "local", str(remote)], origin)
    run(["git", "add", "-A"], origin)
    run(["git", "commit", "-qm", "pipeline ran"], origin)
    run(["dvc", "push", "--run-cache"], origin)
    return origin, remote


@pytest.mark.slow
def test_push_stores_every_cached_output(pushed):
    _, remote = pushed
    assert any((remote / "files" / "md5").rglob("*.dir"))
    assert any((remote / "runs").rglob("*"))  # --run-cache sent the stage-run records too


@pytest.mark.slow
def test_fresh_clone_pulls_and_has_nothing_to_rerun(pushed, tmp_path):
    origin, _ = pushed
    clone = tmp_path / "clone"
    run(["git", "clone", "-q", str(origin), str(clone)], tmp_path)
    assert not (clone / "data").exists()

    run(["dvc", "pull"], clone)
    assert "Data and pipelines are up to date." in run(["dvc", "status"], clone).stdout
    repro = run(["dvc", "repro"], clone).stdout
    assert "Running stage" not in repro
    assert file_hashes(clone, "data", "reports") == file_hashes(origin, "data", "reports")
    assert output_hashes(clone) == output_hashes(origin)


@pytest.mark.slow
def test_a_clone_whose_python_wrote_byte_code_has_nothing_to_rerun(pushed, tmp_path):
    # Stages depend on whole folders (src/dtla/envs, src/dtla/data, ...). A machine that has
    # imported the package has __pycache__/*.pyc in them, which differ between machines and
    # Python versions: .dvcignore keeps them out of the folders' hashes.
    origin, _ = pushed
    clone = tmp_path / "clone"
    run(["git", "clone", "-q", str(origin), str(clone)], tmp_path)
    env = {key: value for key, value in os.environ.items() if key != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = str(clone / "src")
    run([sys.executable, "-c", "import dtla.envs, dtla.data.trajectories, dtla.stages"], clone, env=env)
    run([sys.executable, "-m", "compileall", "-q", "src"], clone, env=env)
    for folder in ("src/dtla/envs", "src/dtla/data"):
        assert any((clone / folder / "__pycache__").glob("*.pyc")), folder

    run(["dvc", "pull"], clone, env=env)
    assert "Data and pipelines are up to date." in run(["dvc", "status"], clone, env=env).stdout
    assert "Running stage" not in run(["dvc", "repro"], clone, env=env).stdout
