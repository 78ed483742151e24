"""Helpers shared by the reliability tests: one tiny pipeline, run once per pytest run.

Several test modules need a repository in which every stage has already run (to check that a
bad input leaves its outputs untouched, to compare a rerun's hashes, to push to a remote).
:func:`built_pipeline` runs it once and hands out the path; tests that change anything work
on a :func:`copy_repo` of it. :func:`pipeline_stages` lists the stages as DVC resolves them
(``matrix`` stages expanded to ``lam@0`` and so on), so a stage added to ``dvc.yaml`` joins
every parametrised test by itself.
"""

from __future__ import annotations

import functools
import graphlib
import hashlib
import json
import os
import shlex
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from filelock import FileLock

from conftest import REPO_ROOT, dag_edges, make_dvc_repo, run, tiny_params
from stage_runner import run_module

# The tiny params with one seed. Its expert trains 8 PPO updates of about 0.3 s each: the
# interruption test kills it after 4 (it watches the training log, not the clock).
PIPELINE_OVERRIDES: dict[str, Any] = {"seeds": [0]}
PIPELINE_PARAMS: dict[str, Any] = tiny_params(PIPELINE_OVERRIDES)
_EXPERT = PIPELINE_PARAMS["expert"]
PPO_UPDATES = _EXPERT["total_env_steps"] // (_EXPERT["num_envs"] * _EXPERT["rollout_steps"])


@dataclass(frozen=True)
class StageSpec:
    """One stage of ``dvc.yaml`` as DVC resolves it."""

    name: str  # e.g. "expert", "lam@0"
    cmd: str
    deps: tuple[str, ...]  # paths, params.yaml included
    outs: tuple[str, ...]  # outs, metrics and plots
    plots: tuple[str, ...]
    metrics: tuple[str, ...] = ()

    @property
    def group(self) -> str:
        """The ``dvc.yaml`` entry: ``lam`` for ``lam@0``."""
        return self.name.split("@")[0]


@functools.cache
def pipeline_stages() -> tuple[StageSpec, ...]:
    """This repository's stages, resolved with :data:`PIPELINE_PARAMS` in a scratch directory."""
    from dvc.repo import Repo

    scratch = Path(tempfile.mkdtemp(prefix="dtla-stages-"))
    try:
        shutil.copy(REPO_ROOT / "dvc.yaml", scratch / "dvc.yaml")
        (scratch / "params.yaml").write_text(yaml.safe_dump(PIPELINE_PARAMS))
        repo = Repo.init(scratch, no_scm=True)
        return tuple(
            StageSpec(
                name=stage.name,
                cmd=stage.cmd,
                deps=tuple(str(dep.def_path) for dep in stage.deps),
                outs=tuple(str(out.def_path) for out in stage.outs),
                plots=tuple(str(out.def_path) for out in stage.outs if out.plot),
                metrics=tuple(str(out.def_path) for out in stage.outs if out.metric),
            )
            for stage in repo.index.stages
        )
    finally:
        shutil.rmtree(scratch)


def stage(name: str) -> StageSpec:
    return next(spec for spec in pipeline_stages() if spec.name == name)


def one_stage_per_group() -> list[StageSpec]:
    """The first resolved stage of each ``dvc.yaml`` entry (``lam@0`` stands for every seed)."""
    firsts: dict[str, StageSpec] = {}
    for spec in pipeline_stages():
        firsts.setdefault(spec.group, spec)
    return list(firsts.values())


_SHARED: dict[str, Path] = {}


def _shared(name: str, factory, build) -> Path:
    """``build(root)`` once per test run: under pytest-xdist, the first worker that asks builds it
    in the run's shared temporary folder while the others wait (a build is most of a worker's
    setup); one process builds in its own temporary folder."""
    if name not in _SHARED:
        run_id = os.environ.get("PYTEST_XDIST_TESTRUNUID")
        if run_id is None:
            root = factory.mktemp(name) / "repo"
            build(root)
        else:
            shared = factory.getbasetemp().parent / f"{name}-{run_id}"
            shared.mkdir(exist_ok=True)
            root = shared / "repo"
            with FileLock(shared / "build.lock"):
                if not (shared / "built").is_file():
                    shutil.rmtree(root, ignore_errors=True)  # a build that failed half-way
                    build(root)
                    (shared / "built").touch()
        _SHARED[name] = root
    return _SHARED[name]


def _build(root: Path) -> None:
    make_dvc_repo(root, PIPELINE_PARAMS)
    run(["dvc", "repro"], root)


def built_pipeline(factory) -> Path:
    """A tiny repository in which ``dvc repro`` has run every stage, built once per test run;
    tests only read it, or copy it (:func:`copy_repo`)."""
    return _shared("pipeline", factory, _build)


TRACER = "params_tracer"  # tests/params_tracer.py
TRACES = "traces"  # beside the second run's repository: one OUT.json of the tracer per stage


def dag_order(root: Path) -> list[str]:
    """The stages of the repository at ``root``, each after every stage it depends on."""
    graph = graphlib.TopologicalSorter({spec.name: set() for spec in pipeline_stages()})
    for upstream_stage, downstream_stage in dag_edges(root):
        graph.add(downstream_stage, upstream_stage)
    return list(graph.static_order())


def _rerun(first: Path):
    def build(root: Path) -> None:
        """Every stage's command once more, in DVC's order, on a committed copy of the first run:
        as ``dvc repro --force`` runs it (its outs deleted first, in the repository root, with
        ``DVC_ROOT`` and ``DVC_STAGE`` set), but forked from a process that has its libraries
        imported (tests/stage_runner.py), under the params tracer."""
        copy_repo(first, root)
        run(["git", "add", "-A"], root)
        run(["git", "commit", "-qm", "pipeline ran"], root)
        traces = root.parent / TRACES
        traces.mkdir(exist_ok=True)
        specs = {spec.name: spec for spec in pipeline_stages()}
        for name in dag_order(root):
            spec = specs[name]
            for out in spec.outs:
                path = root / out
                shutil.rmtree(path) if path.is_dir() else path.unlink(missing_ok=True)
            words = shlex.split(spec.cmd)
            assert words[:2] == ["python", "-m"], spec.cmd
            result = run_module([TRACER, str(traces / f"{name}.json"), *words[2:]], root,
                                env={"DVC_ROOT": str(root), "DVC_STAGE": name})
            assert result.returncode == 0, f"{name} failed on its second run:\n{result.stderr}"
    return build


def second_run(factory) -> Path:
    """A committed copy of :func:`built_pipeline` in which every stage then ran a second time,
    built once per test run: its outputs are a second run's (tests/test_reliability_determinism.py),
    and each stage's trace, the params it read and the ``src/`` files it imported, is
    :func:`stage_trace` (tests/test_params_tracking.py)."""
    return _shared("second-run", factory, _rerun(built_pipeline(factory)))


def stage_trace(factory, name: str) -> dict[str, list[str]]:
    """The params tracer's record of stage ``name``'s second run (tests/params_tracer.py)."""
    return json.loads((second_run(factory).parent / TRACES / f"{name}.json").read_text())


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


def output_hashes(root: Path, stages: set[str] | None = None) -> dict[str, str]:
    """What must be byte-identical between two runs of the same params: every out's md5 as
    ``dvc.lock`` records it (of the named ``stages``, else of all). No stage writes wall-clock
    (``scripts/benchmark.py`` measures it), so there is no exception."""
    lock = yaml.safe_load((root / "dvc.lock").read_text())
    return {out["path"]: out["md5"] for name, locked in lock["stages"].items()
            if stages is None or name in stages for out in locked.get("outs", [])}
