"""Run a stage module and record which params it reads: ``python params_tracer.py OUT.json MODULE ARGS...``.

:func:`dtla.config.load_params` is wrapped before the stage module is imported, so the stage
gets a :class:`Traced` view of its :class:`~dtla.config.Params`: reading a field records its
dotted path (``lam.train_steps``). A method that ``dtla.config`` defines (``steps_for``) runs on
the view, so the fields it reads are recorded one by one; a method of pydantic's own
(``model_dump``) records every field of the section, since it may read any of them; ``model_copy(update=...)``
gives a view of the copy that records the reads of every field but the replaced ones. The paths
read are written to OUT.json when the stage ends, however it ends.
"""

from __future__ import annotations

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


def main() -> None:
    out, module = Path(sys.argv[1]), sys.argv[2]
    original = config.load_params
    config.load_params = lambda *args, **kwargs: Traced(original(*args, **kwargs))
    sys.argv = [module, *sys.argv[3:]]
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    finally:
        out.write_text(json.dumps(sorted(READ)))


if __name__ == "__main__":
    main()
