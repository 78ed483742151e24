"""Results travel through a DVC remote (issue 4, "Results that travel").

The tiny pipeline's outputs are pushed to a local-directory remote (the same commands work
with an S3 or SSH remote); a fresh ``git clone`` pulls them and then has nothing to rerun.
"""

from __future__ import annotations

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
