"""Run a stage module and record which params it reads: ``python params_tracer.py OUT.json MODULE ARGS...``.

:func:`dtla.config.load_params` is wrapped before the stage module is imported, so the stage
gets a :class:`Traced` view of its :class:`~dtla.config.Params`: reading a field records its
dotted path (``lam.train_steps``); calling a method of a section (``model_dump``,
``steps_for``) records the whole section, since it may read any of it, except ``model_copy(update=...)``,
which records every field but the replaced ones. The paths read are
written to OUT.json when the stage ends, however it ends.
"""

from __future__ import annotations

import json
import runpy
import sys
from pathlib import Path

from pydantic import BaseModel

import dtla.config as config

READ: set[str] = set()


class Traced:
    """A read-only view of a params section that records the paths read through it."""

    def __init__(self, section: BaseModel, prefix: str = "") -> None:
        object.__setattr__(self, "_section", section)
        object.__setattr__(self, "_prefix", prefix)

    def __getattr__(self, name: str):
        section, prefix = self._section, self._prefix
        value = getattr(section, name)
        if name == "model_copy":
            return self._copy
        if name not in type(section).model_fields:
            READ.add(prefix.rstrip(".") or "<all>")  # a method: it may read the whole section
            return value
        path = prefix + name
        if isinstance(value, BaseModel):
            return Traced(value, path + ".")
        READ.add(path)
        return value


    def _copy(self, update: dict | None = None, **kwargs):
        """``model_copy(update=...)`` reads every field but the replaced ones."""
        section, prefix = self._section, self._prefix
        READ.update(prefix + name for name in type(section).model_fields if name not in (update or {}))
        return section.model_copy(update=update, **kwargs)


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
