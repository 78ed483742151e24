"""One reproduction split over two machines and assembled on a third (docs/guarantees.md, "Sharing and scaling").

Machine 1 reproduces ``prompt_dtla@16`` with the stages that read only it (its shift conditions and
the rollout figure) and what they need, machine 2 every stage that does not depend on it; each pushes its cached outputs and run-cache to one DVC remote and its ``dvc.lock``
and committed results to a git branch. Machine 3 merges both branches (``dvc.lock`` by
``scripts/merge_dvc_lock.py``, the union of their stage entries), pulls, and ``dvc repro`` runs
only the stages that depend on both halves. The lock travels by git, not the run-cache alone,
because DVC 3 keeps no run-cache for a stage with a ``cache: false`` output, and most stages
here have one (their metrics files are committed to git).

To stay fast, machines 1 and 2 do not compute again what the shared tiny pipeline computed: each
gets what its ``dvc repro`` would have left (the stages are deterministic, so the same files and
hashes): the built pipeline's outputs of its stages and their ``dvc.lock`` entries. Machine 3's
``dvc repro`` finding every other stage up to date checks that they are what a run leaves.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest
import yaml

from conftest import REPO_ROOT, dag_edges, downstream, run, stages_run, upstream
from reliability_pipeline import built_pipeline, output_hashes

TARGETS_1 = {"prompt_shift@16", "rollout_figure"}  # both run prompt_dtla@16 and read nothing else of it
MERGE_DRIVER = f"{sys.executable} {REPO_ROOT / 'scripts' / 'merge_dvc_lock.py'} %O %A %B"


def machine(origin: Path, root: Path, remote: Path) -> Path:
    """A clone of ``origin`` with the shared remote as its default."""
    run(["git", "clone", "-q", str(origin), str(root)], origin.parent)
    run(["git", "config", "user.email", "test@example.com"], root)
    run(["git", "config", "user.name", "test"], root)
    run(["dvc", "remote", "add", "--local", "-d", "shared", str(remote)], root)
    return root


def reproduce_part(built: Path, root: Path, stages: set[str], branch: str) -> None:
    """What one machine's ``dvc repro`` of ``stages`` leaves, taken from the built pipeline: their
    outputs in the workspace and the DVC cache, their entries in ``dvc.lock``; then the machine
    shares it: ``dvc push --run-cache`` to the remote and a git branch."""
    lock = yaml.safe_load((built / "dvc.lock").read_text())["stages"]
    for name in stages:
        for out in lock[name].get("outs", []):
            source, target = built / out["path"], root / out["path"]
            target.parent.mkdir(parents=True, exist_ok=True)
            if source.is_dir():
                shutil.copytree(source, target, dirs_exist_ok=True)
            else:
                shutil.copy2(source, target)
    # The cache's objects, not its run records: a push sends only the objects the lock names.
    shutil.copytree(built / ".dvc" / "cache" / "files", root / ".dvc" / "cache" / "files", dirs_exist_ok=True)
    entries = {name: lock[name] for name in sorted(stages)}
    (root / "dvc.lock").write_text(yaml.safe_dump({"schema": "2.0", "stages": entries}, sort_keys=False))
    run(["dvc", "push", "-q", "--run-cache"], root)
    run(["git", "add", "-A"], root)
    run(["git", "commit", "-qm", f"reproduce {branch}"], root)
    run(["git", "push", "-q", "origin", f"HEAD:{branch}"], root)


@pytest.fixture(scope="module")
def split(tmp_path_factory) -> tuple[Path, Path, set[str], str]:
    """(the built pipeline, machine 3, the stages it should run, what its dvc repro printed)."""
    built = built_pipeline(tmp_path_factory)
    scratch = tmp_path_factory.mktemp("split")
    origin, remote = scratch / "origin", scratch / "storage"
    run(["git", "clone", "-q", str(built), str(origin)], scratch)  # the code, no results yet
    shutil.copy(REPO_ROOT / ".gitattributes", origin / ".gitattributes")
    run(["git", "add", ".gitattributes"], origin)
    run(["git", "-c", "user.email=t@e", "-c", "user.name=t", "commit", "-qm", "merge driver"], origin)

    edges = dag_edges(built)
    everything = {name for edge in edges for name in edge}
    part_1 = upstream(TARGETS_1, edges)
    part_2 = everything - downstream({"prompt_dtla@16"}, built, edges=edges)  # the rest: none of it needs part 1
    reproduce_part(built, machine(origin, scratch / "machine-1", remote), part_1, "part-1")
    reproduce_part(built, machine(origin, scratch / "machine-2", remote), part_2, "part-2")

    third = machine(origin, scratch / "machine-3", remote)
    run(["git", "config", "merge.dvc-lock.driver", MERGE_DRIVER], third)
    run(["git", "fetch", "-q", "origin"], third)
    for branch in ("part-1", "part-2"):
        run(["git", "merge", "-q", "--no-edit", f"origin/{branch}"], third)
    run(["dvc", "pull", "-q"], third)
    repro = run(["dvc", "repro"], third).stdout
    return built, third, everything - part_1 - part_2, repro


@pytest.mark.slow
def test_the_third_machine_runs_only_what_needs_both_halves(split):
    built, third, expected, repro = split
    assert "report" in expected and len(expected) <= 3, expected  # the report, and little else
    assert stages_run(repro) == expected
    assert output_hashes(third) == output_hashes(built)  # the same run, assembled


def test_lock_merge_is_the_union_and_names_a_real_conflict(tmp_path):
    sys.path.insert(0, str(REPO_ROOT / "scripts"))
    try:
        from merge_dvc_lock import main, merge_stages
    finally:
        sys.path.pop(0)
    shared = {"md5": "a"}
    merged, conflicts = merge_stages({}, {"expert": shared, "bc": {"md5": "b"}}, {"expert": shared, "lam": {"md5": "c"}})
    assert merged == {"expert": shared, "bc": {"md5": "b"}, "lam": {"md5": "c"}} and conflicts == []
    # One side changed a stage, the other kept the ancestor's: the change wins. Both changed it: conflict.
    assert merge_stages({"bc": {"md5": "0"}}, {"bc": {"md5": "0"}}, {"bc": {"md5": "1"}}) == ({"bc": {"md5": "1"}}, [])
    assert merge_stages({"bc": {"md5": "0"}}, {"bc": {"md5": "2"}}, {"bc": {"md5": "1"}}) == ({"bc": {"md5": "2"}}, ["bc"])
    base, ours, theirs = (tmp_path / name for name in ("base", "ours", "theirs"))
    ours.write_text(yaml.safe_dump({"schema": "2.0", "stages": {"bc": {"md5": "b"}}}))
    theirs.write_text(yaml.safe_dump({"schema": "2.0", "stages": {"lam": {"md5": "c"}}}))
    assert main(str(base), str(ours), str(theirs)) == 0  # no ancestor file: both added dvc.lock
    assert yaml.safe_load(ours.read_text()) == {"schema": "2.0", "stages": {"bc": {"md5": "b"}, "lam": {"md5": "c"}}}
