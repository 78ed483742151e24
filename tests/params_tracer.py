"""Run a stage module and record which params it reads and which of ``src/dtla`` it imports:
``python params_tracer.py OUT.json MODULE ARGS...``.

:func:`dtla.config.load_params` is wrapped before the stage module is imported, so the stage
gets a :class:`Traced` view of its :class:`~dtla.config.Params`: reading a field records its
dotted path (``lam.train_steps``). A method that ``dtla.config`` defines (``steps_for``) runs on
the view, so the fields it reads are recorded one by one; a method of pydantic's own
(``model_dump``) records every field of the section, since it may read any of them; ``model_copy(update=...)``
gives a view of the copy that records the reads of every field but the replaced ones.

The ``dtla`` modules the stage imports: every import statement it executes (``builtins.__import__``
is wrapped; lazy imports inside functions included), with the module-level imports of each
module imported, transitively (read from its source: a module imported before the tracer
started, as the test's forkserver preloads some, ran them then). Both sets (``params``, and
``sources`` as paths under ``src/``) are written to OUT.json when the stage ends, however it ends.
"""

from __future__ import annotations

import ast
import builtins
import importlib.util
import inspect
import json
import runpy
import sys
from pathlib import Path

from pydantic import BaseModel

import dtla.config as config

READ: set[str] = set()


class Traced:
    """A read-only view of a params section that records the paths read through it."""

    def __init__(self, section: BaseModel, prefix: str = "", untraced: frozenset[str] = frozenset()) -> None:
        object.__setattr__(self, "_section", section)
        object.__setattr__(self, "_prefix", prefix)
        object.__setattr__(self, "_untraced", untraced)  # fields replaced by a model_copy: not params

    def __getattr__(self, name: str):
        section, prefix = self._section, self._prefix
        value = getattr(section, name)
        if name == "model_copy":
            return self._copy
        if name not in type(section).model_fields:
            function = getattr(type(section), name, None)
            if inspect.isfunction(function) and function.__module__ == config.__name__:
                return function.__get__(self)  # our own method: its reads go through this view
            # pydantic's (model_dump): it may read any field of the section, but the replaced ones
            READ.update(prefix + field for field in type(section).model_fields if field not in self._untraced)
            return value
        if name in self._untraced:
            return value
        path = prefix + name
        if isinstance(value, BaseModel):
            return Traced(value, path + ".")
        READ.add(path)
        return value

    def _copy(self, update: dict | None = None, **kwargs):
        """``model_copy(update=...)``: a view of the copy in which the replaced fields are not params."""
        copy = self._section.model_copy(update=update, **kwargs)
        return Traced(copy, self._prefix, self._untraced | frozenset(update or {}))


IMPORTED: set[str] = set()


def _record_imports() -> None:
    original = builtins.__import__

    def recording(name, globals=None, locals=None, fromlist=(), level=0):
        absolute = importlib.util.resolve_name("." * level + name, (globals or {}).get("__package__")) if level else name
        if absolute == "dtla" or absolute.startswith("dtla."):
            IMPORTED.add(absolute)
            IMPORTED.update(f"{absolute}.{item}" for item in fromlist or () if item != "*")
        return original(name, globals, locals, fromlist, level)

    builtins.__import__ = recording


def _source(module: str) -> Path | None:
    """The module's source file; None for a name that is no module (a class imported from one)."""
    try:
        spec = importlib.util.find_spec(module) if module else None
    except (ModuleNotFoundError, ValueError):  # a name inside a module that is not a package
        return None
    return Path(spec.origin) if spec and spec.origin and spec.origin.endswith(".py") else None


def _module_level_imports(module: str, path: Path) -> set[str]:
    """The dtla modules that ``module``'s top-level statements import (not inside functions or
    classes, nor under ``if TYPE_CHECKING:``)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    statements = list(ast.parse(path.read_text()).body)
    while statements:
        node = statements.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            statements.extend(node.orelse)
        elif isinstance(node, (ast.If, ast.Try, ast.With)):
            statements.extend(node.body + getattr(node, "orelse", []) + getattr(node, "finalbody", [])
                              + [s for handler in getattr(node, "handlers", []) for s in handler.body])
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = importlib.util.resolve_name("." * node.level + (node.module or ""), package) if node.level \
                else node.module
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return {name for name in found if name == "dtla" or name.startswith("dtla.")}


def imported_sources(modules: set[str]) -> list[str]:
    """Paths under ``src/`` of ``modules``, their packages and their module-level imports, transitively."""
    sources: dict[str, Path] = {}
    todo = list(modules)
    while todo:
        module = todo.pop()
        if module in sources or (path := _source(module)) is None:
            continue  # seen, or a name imported from a module that is no module of its own
        sources[module] = path
        parts = module.split(".")
        todo.extend(".".join(parts[:i]) for i in range(1, len(parts)))
        todo.extend(_module_level_imports(module, path))
    root = Path(config.__file__).resolve().parents[2]  # the folder that holds src/
    return sorted(str(path.resolve().relative_to(root)) for path in sources.values())


def main() -> None:
    out, module = Path(sys.argv[1]), sys.argv[2]
    original = config.load_params
    config.load_params = lambda *args, **kwargs: Traced(original(*args, **kwargs))
    sys.argv = [module, *sys.argv[3:]]
    _record_imports()
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    finally:
        out.write_text(json.dumps({"params": sorted(READ), "sources": imported_sources(IMPORTED | {module})}))


if __name__ == "__main__":
    main()
