"""Each stage tracks exactly the params it reads.

Two views of one property. Each stage's command runs once more in a copy of the tiny
pipeline under :mod:`params_tracer` (the second run that tests/test_reliability_determinism.py
compares with the first), which records every params path the stage reads; that
set must be covered by the keys the stage lists under ``params:`` in ``dvc.yaml`` (else a
change of a value it reads would not rerun it), and every listed key must be read (else a
change would rerun it for nothing). The paths interpolated into the stage's own ``matrix:``
(``labelled.n_trajectories`` for ``decoder@<n>``) are exempt: they name the stage and are read only to check the
command line. Then DVC itself: an unchanged params file reruns nothing (that a LAM param reruns
the LAMs and what depends on them, and nothing else, ``tests/test_sweep.py`` checks on its two
experiments). A stage added to ``dvc.yaml`` joins both tests by itself.
"""

from __future__ import annotations

import ast
import functools
import json
import re
import shutil
import tempfile
from pathlib import Path

import pytest
import yaml

from conftest import REPO_ROOT, run, stages_run
from reliability_pipeline import PIPELINE_PARAMS, built_pipeline, copy_repo, one_stage_per_group, stage_trace

pytestmark = pytest.mark.slow

GATE = "validate_params"


@functools.cache
def tracked_params() -> dict[str, list[str]]:
    """Each resolved stage's ``params:`` keys, as DVC reads them (``[]``: the whole file)."""
    from dvc.dependency.param import ParamsDependency
    from dvc.repo import Repo

    scratch = Path(tempfile.mkdtemp(prefix="dtla-params-"))
    try:
        shutil.copy(REPO_ROOT / "dvc.yaml", scratch / "dvc.yaml")
        (scratch / "params.yaml").write_text(yaml.safe_dump(PIPELINE_PARAMS))
        repo = Repo.init(scratch, no_scm=True)
        return {stage.name: [key for dep in stage.deps if isinstance(dep, ParamsDependency) for key in dep.params]
                for stage in repo.index.stages}
    finally:
        shutil.rmtree(scratch)


def matrix_paths(group: str) -> set[str]:
    """Params paths interpolated into a ``dvc.yaml`` entry's ``matrix:`` (``${seeds}`` -> ``seeds``)."""
    entry = yaml.safe_load((REPO_ROOT / "dvc.yaml").read_text())["stages"][group]
    return set(re.findall(r"\$\{([\w.]+)\}", json.dumps(entry.get("matrix", {}))))


def covers(key: str, path: str) -> bool:
    """A tracked key covers a path read at or below it (``lam`` covers ``lam.train_steps``)."""
    return path == key or path.startswith(key + ".")


def test_the_gate_tracks_the_whole_params_file():
    assert tracked_params()[GATE] == []


@pytest.fixture(scope="module")
def traces(tmp_path_factory):
    """Each stage's second run under the tracer (tests/reliability_pipeline.py): the params it
    read and the ``src/`` files it imported."""
    return lambda spec: stage_trace(tmp_path_factory, spec.name)


@pytest.mark.parametrize("spec", [s for s in one_stage_per_group() if s.name != GATE], ids=lambda s: s.name)
def test_stage_tracks_exactly_the_params_it_reads(traces, spec):
    read = set(traces(spec)["params"])
    tracked = tracked_params()[spec.name]
    exempt = matrix_paths(spec.group)

    untracked = {path for path in read - exempt if not any(covers(key, path) for key in tracked)}
    assert not untracked, f"{spec.name} reads {sorted(untracked)} but dvc.yaml does not list them under params:"
    unread = {key for key in tracked if not any(covers(key, path) or covers(path, key) for path in read)}
    assert not unread, f"{spec.name} lists {sorted(unread)} under params: but never reads them"


# Imported by every stage, computing nothing a stage writes: the lazy public API (``load_policy``),
# and ``run_stage``, which turns a bad param or input into one line on stderr and exit code 2.
# Listing them would rerun the whole DAG for an edit that cannot change an output.
COMPUTES_NOTHING = {"src/dtla/__init__.py", "src/dtla/stages/__init__.py"}


def is_empty(source: str) -> bool:
    """A package ``__init__.py`` with nothing but (at most) a docstring."""
    body = ast.parse((REPO_ROOT / source).read_text()).body
    return all(isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) for node in body)


@pytest.mark.parametrize("spec", one_stage_per_group(), ids=lambda s: s.name)
def test_stage_depends_on_exactly_the_code_it_imports(traces, spec):
    """Each ``src/dtla`` file the stage imports is one of its deps (or in a folder that is), so
    that a change to it reruns the stage; and each ``src/`` dep holds a file it imports."""
    imported = set(traces(spec)["sources"])
    code = [dep for dep in spec.deps if dep.startswith("src/")]

    def in_dep(source: str, dep: str) -> bool:
        return source == dep or source.startswith(dep.rstrip("/") + "/")

    missing = {source for source in imported - COMPUTES_NOTHING
               if not is_empty(source) and not any(in_dep(source, dep) for dep in code)}
    assert not missing, f"{spec.name} imports {sorted(missing)}, which dvc.yaml does not list under its deps"
    unused = {dep for dep in code if not any(in_dep(source, dep) for source in imported)}
    assert not unused, f"{spec.name} lists {sorted(unused)} under its deps but imports nothing from them"


@pytest.fixture
def committed_repo(tmp_path_factory) -> Path:
    repo = copy_repo(built_pipeline(tmp_path_factory), tmp_path_factory.mktemp("exp") / "repo")
    run(["git", "add", "-A"], repo)
    run(["git", "commit", "-qm", "pipeline ran"], repo)
    return repo


def test_unchanged_params_rerun_nothing(committed_repo):
    assert stages_run(run(["dvc", "exp", "run"], committed_repo).stdout) == set()
