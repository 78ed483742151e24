"""A git merge driver for ``dvc.lock``: the union of two branches' stage entries.

Two machines that each reproduced a disjoint set of targets (README, "Sharing and scaling") commit
``dvc.lock`` files that hold the same entries for the stages both ran upstream (the stages are
deterministic: same deps and params, same outputs and hashes) and different entries for the
rest. A line-by-line merge of two such YAML files conflicts; their union does not. DVC's
run-cache cannot stand in for the lock here: DVC 3 neither saves nor restores a run of a stage
with a ``cache: false`` output, which is most of this pipeline's stages (their metrics files are
committed to git).

A stage whose entry differs on the two sides, and differs from the common ancestor on both, is a
real conflict: the driver names it, keeps our side and exits 1, so git reports the merge as
conflicted. Set up once per clone (``.gitattributes`` assigns the driver to ``dvc.lock``)::

    git config merge.dvc-lock.driver "python scripts/merge_dvc_lock.py %O %A %B"
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import yaml


def _stages(path: str) -> dict[str, Any]:
    text = Path(path).read_text() if Path(path).is_file() else ""
    return (yaml.safe_load(text) or {}).get("stages", {})


def merge_stages(base: dict[str, Any], ours: dict[str, Any],
                 theirs: dict[str, Any]) -> tuple[dict[str, Any], list[str]]:
    """(merged stages, names in conflict): every stage of either side; where both changed one
    stage differently from ``base``, ours is kept and the name reported."""
    merged, conflicts = dict(ours), []
    for name, entry in theirs.items():
        if name not in merged or merged[name] == base.get(name):
            merged[name] = entry
        elif merged[name] != entry and entry != base.get(name):
            conflicts.append(name)
    return merged, conflicts


def main(base_path: str, ours_path: str, theirs_path: str) -> int:
    merged, conflicts = merge_stages(_stages(base_path), _stages(ours_path), _stages(theirs_path))
    Path(ours_path).write_text(yaml.safe_dump({"schema": "2.0", "stages": merged}, sort_keys=False))
    for name in conflicts:
        print(f"dvc.lock: stage {name!r} differs on both sides; ours kept", file=sys.stderr)
    return 1 if conflicts else 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:4]))
