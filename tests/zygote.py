"""Start the stages that DVC runs in the tests in milliseconds instead of seconds.

A tiny stage spends most of its time importing: of ``bc``'s 2.6 s of CPU on the tiny params,
2.0 s go to importing torch, gymnasium, minigrid, DVCLive, matplotlib and pandas, and the test
suite's ``dvc repro`` runs about 150 stages. So each test worker starts one server that imports
them once (``python zygote.py serve SOCKET``), and puts a folder first on ``PATH`` whose
``python`` is this module's client: ``python -m dtla.<module> ARGS`` connects to the server, which
forks a process that runs the module as ``python -m`` would (``runpy``, ``__main__``), in the
client's working directory, with its environment, standard streams and arguments, and hands its
exit code back. Any other command line, or one with ``PYTHONPATH`` set (a clone's own ``src/``:
``scripts/benchmark.py``), or with no server, ``exec``\\ s the real interpreter. The folder's ``dvc``
starts DVC with the real interpreter: pyenv's ``dvc`` would put its own ``python`` first on ``PATH``.

Each run is still a process of its own; one whose client is killed (``dvc`` and its process group,
tests/test_reliability_interrupt.py) kills itself. The server imports no ``dtla.stages`` module and
nothing that reads ``params.yaml``. Outputs do not depend on it: the second run that
tests/test_reliability_determinism.py compares with the first starts its stages from another
process (tests/stage_runner.py), and the interruption test runs the real interpreter.
Set ``DTLA_TEST_ZYGOTE=0`` to run every stage with the real interpreter.

The client imports nothing beyond the standard library's ``os``, ``socket``, ``sys`` and ``json``
(it runs under ``python -S``).
"""

from __future__ import annotations

import json
import os
import socket
import sys

SOCKET_VARIABLE = "DTLA_TEST_ZYGOTE_SOCKET"
PYTHON_VARIABLE = "DTLA_TEST_REAL_PYTHON"
# What the stages import, none of it reading params.yaml (statsmodels and scipy: 1.2 s, the report's).
PRELOAD = ["torch", "gymnasium", "minigrid", "dvclive", "matplotlib.pyplot", "pandas", "dtla.training.prompt_dtla",
           "dtla.training.ppo", "dtla.training.lam", "dtla.training.action_models", "dtla.training.evaluation",
           "dtla.report.statistics"]
HEADER = 8  # bytes: the length of the JSON request that follows


def client(argv: list[str]) -> None:
    """The ``python`` on ``PATH``: ``argv`` is its command line, ``argv[0]`` the shim's path."""
    real = os.environ[PYTHON_VARIABLE]
    path = os.environ.get(SOCKET_VARIABLE)
    if not path or os.environ.get("PYTHONPATH") or argv[1:2] != ["-m"] or not argv[2:3] \
            or not argv[2].startswith("dtla."):
        os.execv(real, [real, *argv[1:]])
    connection = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        connection.connect(path)
    except OSError:  # the server is not up (yet)
        os.execv(real, [real, *argv[1:]])
    request = json.dumps({"argv": argv[2:], "cwd": os.getcwd(), "env": dict(os.environ)}).encode()
    socket.send_fds(connection, [len(request).to_bytes(HEADER, "little")], [0, 1, 2])
    connection.sendall(request)
    code = _receive(connection, 4)
    sys.exit(int.from_bytes(code, "little", signed=True) if len(code) == 4 else 1)


def _receive(connection: socket.socket, size: int) -> bytes:
    data = b""
    while len(data) < size and (chunk := connection.recv(size - len(data))):
        data += chunk
    return data


def serve(path: str) -> None:
    """Import the libraries, then fork one process per connection, for ever."""
    import importlib
    import signal

    for module in PRELOAD:
        importlib.import_module(module)
    signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # the kernel reaps the children
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(path + ".tmp")
    listener.listen(64)
    os.rename(path + ".tmp", path)  # clients see the socket only once it listens
    listener.settimeout(2.0)
    parent = os.getppid()
    while True:
        try:
            connection, _ = listener.accept()
        except TimeoutError:
            if os.getppid() != parent:  # the test worker has ended
                return
            continue
        connection.setblocking(True)
        fds: list[int] = []
        try:
            header, fds, _, _ = socket.recv_fds(connection, HEADER, 3)
            request = json.loads(_receive(connection, int.from_bytes(header, "little")))
            if len(fds) == 3 and os.fork() == 0:
                try:
                    listener.close()
                    signal.signal(signal.SIGCHLD, signal.SIG_DFL)
                    _child(connection, fds, request)  # ends in os._exit
                finally:
                    os._exit(1)  # the child never returns to the server's loop
        except (OSError, ValueError):  # a client gone before its request: it exits 1, the server stays
            pass
        connection.close()
        for fd in fds:
            os.close(fd)


def _child(connection: socket.socket, fds: list[int], request: dict) -> None:
    """Run the requested module as ``python -m`` runs it; send its exit code; exit with it."""
    import signal
    import threading

    for target, fd in enumerate(fds):
        os.dup2(fd, target)
        os.close(fd)
    os.chdir(request["cwd"])
    os.environ.clear()
    os.environ.update(request["env"])
    sys.path[0] = request["cwd"]  # as ``python -m`` puts it, not this module's folder

    def die_with_the_client() -> None:
        connection.recv(1)  # returns when the client's end closes: it was killed
        os.kill(os.getpid(), signal.SIGKILL)

    threading.Thread(target=die_with_the_client, daemon=True).start()
    code = run_as_main(request["argv"])
    connection.sendall(code.to_bytes(4, "little", signed=True))
    os._exit(code)


def run_as_main(argv: list[str]) -> int:
    """``python -m argv[0] *argv[1:]`` in this process (``runpy``, ``__main__``): the exit code the
    interpreter would give it, its output flushed."""
    import runpy
    import traceback

    sys.argv = list(argv)
    code = 0
    try:
        runpy.run_module(argv[0], run_name="__main__", alter_sys=True)
    except SystemExit as stop:
        if stop.code is None or isinstance(stop.code, int):
            code = stop.code or 0
        else:  # sys.exit("message"), as the interpreter reports it
            print(stop.code, file=sys.stderr)
            code = 1
    except BaseException:
        traceback.print_exc()
        code = 1
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
    return code


def install(folder: str) -> tuple[dict[str, str], "subprocess.Popen"]:
    """Write the ``python`` and ``dvc`` of ``folder``, start a server whose socket is in ``folder``:
    the environment variables that route the commands through them (``PATH`` first), and the server."""
    import subprocess

    os.makedirs(folder, exist_ok=True)
    here = os.path.dirname(os.path.abspath(__file__))
    scripts = {
        "python": f"#!{sys.executable} -S\nimport sys\nsys.path.insert(0, {here!r})\n"
                  "from zygote import client\nclient(sys.argv)\n",
        "dvc": f"#!{sys.executable}\nimport sys\nfrom dvc.cli import main\nsys.exit(main())\n",
    }
    for name, text in scripts.items():
        script = os.path.join(folder, name)
        with open(script, "w") as handle:
            handle.write(text)
        os.chmod(script, 0o755)
    path = os.path.join(folder, "server.sock")
    server = subprocess.Popen([sys.executable, os.path.abspath(__file__), "serve", path],
                              stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    env = {"PATH": folder + os.pathsep + os.environ.get("PATH", ""), SOCKET_VARIABLE: path,
           PYTHON_VARIABLE: sys.executable}
    return env, server


if __name__ == "__main__" and sys.argv[1:2] == ["serve"]:
    serve(sys.argv[2])
