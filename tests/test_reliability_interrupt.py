"""A stage killed at any point leaves no file that could pass for a finished output.

Outputs are written to a temporary path and renamed (:mod:`dtla.atomic`). Checked three ways: a
file writer killed with SIGKILL just before its rename leaves nothing under the final name; a
folder writer (``data/dataset``) killed halfway leaves the old folder whole; and a real
``dvc repro`` killed mid-training finishes on the next ``dvc repro`` with the same output hashes
as an uninterrupted run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from conftest import make_dvc_repo, real_interpreter_env, run
from dtla.data.trajectories import DataError, TrajectoryStore
from dtla.training.checkpoints import load_checkpoint
from reliability_pipeline import PIPELINE_PARAMS, PPO_UPDATES, built_pipeline, output_hashes

# A child that writes through the real saver, but stops for good just before the rename: the
# worst moment to be killed, with every byte written to the temporary file.
WRITER = """
import os, sys, time
import numpy as np, torch
from dtla.data.trajectories import TrajectoryStore
from dtla.training.checkpoints import save_checkpoint

def hang(src, dst):
    print("written", flush=True)
    time.sleep(600)

os.replace = hang
target = sys.argv[1]
if target.endswith(".pt"):
    save_checkpoint(target, kind="expert", config={}, state_dict={"w": torch.ones(10)})
else:
    TrajectoryStore(observations=np.zeros((2, 9, 9, 3), np.uint8), actions=np.zeros(1, np.int8),
                    rewards=np.zeros(1, np.float32), lengths=np.ones(1, np.int32),
                    door_colours=np.zeros((1, 4), np.int8), target_door=np.zeros(1, np.int8),
                    task_index=np.zeros(1, np.int32), optimal_return=np.ones(1, np.float32),
                    reset_seed=np.zeros(1, np.int64)).save(target)
"""


def load(path: Path) -> None:
    if path.suffix == ".pt":
        load_checkpoint(path, kind="expert")
    else:
        TrajectoryStore.load(path)


def kill_when_it_says(script: str, path, line: str) -> int:
    """Run ``script`` on ``path``, SIGKILL it once it prints ``line``; its return code."""
    writer = subprocess.Popen([sys.executable, "-c", script, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert writer.stdout.readline().strip() == line
    finally:
        writer.kill()
        writer.wait()
    return writer.returncode


@pytest.mark.parametrize("name", ["model.pt", "train.npz"])
def test_writer_killed_before_its_rename_leaves_no_final_file(tmp_path, name):
    target = tmp_path / "out" / name
    assert kill_when_it_says(WRITER, target, "written") == -signal.SIGKILL
    assert not target.exists()
    leftovers = [path.name for path in target.parent.iterdir()]
    assert len(leftovers) == 1 and leftovers[0].startswith(f".{name}.") and leftovers[0].endswith(".tmp")
    with pytest.raises(DataError, match="is missing"):
        load(target)


def test_failed_write_leaves_neither_file_nor_temporary(tmp_path):
    from dtla.atomic import atomic_path

    target = tmp_path / "metrics.json"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text('{"half": ')
            raise RuntimeError("killed mid-write")
    assert list(tmp_path.iterdir()) == []


FOLDER_WRITER = """
import sys, time
from dtla.atomic import atomic_dir

with atomic_dir(sys.argv[1]) as folder:
    (folder / "train.npz").write_text("new")
    print("half written", flush=True)
    time.sleep(600)
    (folder / "prompts.npz").write_text("new")
"""


def old_folder(tmp_path: Path) -> Path:
    folder = tmp_path / "data" / "dataset"
    folder.mkdir(parents=True)
    for name in ("train.npz", "prompts.npz", "stale.npz"):
        (folder / name).write_text("old")
    return folder


def test_folder_writer_killed_halfway_leaves_the_old_folder_whole(tmp_path):
    folder = old_folder(tmp_path)
    kill_when_it_says(FOLDER_WRITER, folder, "half written")
    assert {path.name: path.read_text() for path in folder.iterdir()} == {
        "train.npz": "old", "prompts.npz": "old", "stale.npz": "old"}


def test_folder_write_replaces_the_whole_folder_or_nothing(tmp_path):
    from dtla.atomic import atomic_dir

    folder = old_folder(tmp_path)
    with pytest.raises(RuntimeError):
        with atomic_dir(folder) as new:
            (new / "train.npz").write_text("new")
            raise RuntimeError("failed halfway")
    assert sorted(path.name for path in folder.parent.iterdir()) == ["dataset"]
    assert (folder / "train.npz").read_text() == "old"

    with atomic_dir(folder) as new:
        (new / "train.npz").write_text("new")
    assert sorted(path.name for path in folder.parent.iterdir()) == ["dataset"]
    assert {path.name: path.read_text() for path in folder.iterdir()} == {"train.npz": "new"}


def wait_for_updates(log: Path, updates: int, process: subprocess.Popen, timeout_s: float = 120) -> None:
    """Wait until the expert's DVCLive log holds ``updates`` PPO updates (mid-training)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert process.poll() is None, "dvc repro ended before it could be killed"
        if log.is_file() and len(log.read_text().splitlines()) - 1 >= updates:
            return
        time.sleep(0.05)
    raise AssertionError(f"the expert did not reach {updates} updates in {timeout_s} s")


@pytest.mark.slow
def test_dvc_repro_killed_mid_stage_then_rerun_gives_the_uninterrupted_outputs(tmp_path_factory):
    reference = built_pipeline(tmp_path_factory)
    repo = make_dvc_repo(tmp_path_factory.mktemp("interrupted") / "repo", PIPELINE_PARAMS)
    log = repo / "reports/expert/seed_0/plots/metrics/charts/episode_return.tsv"

    # The real interpreter: the stage is a child of dvc's process group, as on a user's machine.
    repro = subprocess.Popen(["dvc", "repro", "expert"], cwd=repo, start_new_session=True, env=real_interpreter_env(),
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for_updates(log, PPO_UPDATES // 2, repro)
    finally:
        os.killpg(repro.pid, signal.SIGKILL)  # dvc and the stage it runs
        repro.wait()

    # Nothing under a final name that the dataset stage, DVC or a user could take for the output.
    assert not (repo / "data/expert").exists()
    assert not (repo / "reports/metrics/expert.json").exists()
    # dvc.lock records the validate_params gate, which ran first, and nothing of the expert.
    lock = repo / "dvc.lock"
    assert not lock.exists() or "expert" not in (yaml.safe_load(lock.read_text()) or {}).get("stages", {})
    status = run(["dvc", "status", "expert"], repo).stdout
    assert "expert:" in status and "up to date" not in status, status

    rerun = run(["dvc", "repro", "expert"], repo).stdout
    assert "Running stage 'expert'" in rerun
    assert output_hashes(repo, {"expert"}) == output_hashes(reference, {"expert"})
    assert "up to date" in run(["dvc", "status", "expert"], repo).stdout
