"""Run a ``python -m MODULE ARGS`` command in a process forked from one that has imported its libraries.

A stage process spends 2-3 s importing torch, gymnasium, DVCLive and matplotlib before it reads
its first param; the tests that run stages one by one (a bad param, a damaged input file, and the
second run of every stage, under the params tracer: tests/reliability_pipeline.py) fork them from
a server that imported those once (multiprocessing's forkserver, one per test worker; the
``dvc repro`` runs have their own, tests/zygote.py, so that the second run starts from another
process than the first). Each run is still a process of its own, started the way
``python -m`` starts it (``runpy`` with ``__main__``), in the given working directory. The server
imports no module that reads ``params.yaml`` (``dtla.stages.*``, ``dtla.api``), so the params
tracer still sees the stage import ``dtla.config.load_params`` after it wrapped it.
"""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import tempfile
from pathlib import Path

from zygote import PRELOAD, run_as_main  # the libraries the stages import, dtla's params-free ones among them

_CONTEXT = multiprocessing.get_context("forkserver")
_CONTEXT.set_forkserver_preload(PRELOAD)


def run_module(argv: list[str], cwd: Path, timeout: float | None = None,
               env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """``python -m argv[0] *argv[1:]`` in ``cwd`` (with ``env`` added to the environment): its
    exit code, stdout and stderr."""
    with tempfile.TemporaryDirectory() as scratch:
        out, err = Path(scratch) / "stdout", Path(scratch) / "stderr"
        child = _CONTEXT.Process(target=_main, args=(list(argv), str(cwd), str(out), str(err), dict(env or {})))
        child.start()
        child.join(timeout)
        if child.exitcode is None:
            child.kill()
            child.join()
            raise subprocess.TimeoutExpired(argv, timeout or 0.0, _text(out), _text(err))
        return subprocess.CompletedProcess(argv, child.exitcode, _text(out), _text(err))


def _text(path: Path) -> str:
    return path.read_text() if path.is_file() else ""  # the child may die before it opens them


def _main(argv: list[str], cwd: str, out: str, err: str, env: dict[str, str]) -> None:
    """The child: stdout and stderr into the files, ``argv[0]`` run as ``__main__``, its exit code."""
    os.chdir(cwd)
    os.environ.update(env)
    for fd, path in ((1, out), (2, err)):
        handle = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(handle, fd)
        os.close(handle)
    os._exit(run_as_main(argv))
