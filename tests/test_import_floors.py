"""Imports run down the floors of the house (STYLE.md): a stage never imports the public API or
``play``, the API imports no stage, and loading a trained model is one module below them all.

Read with ``ast`` from the source, every import statement of a module counted, those inside
functions too (a lazy import climbs a floor as much as a top-level one).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "dtla"


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path) -> set[str]:
    """Every ``dtla`` module an import statement of ``path`` names (``from a import b``: ``a`` and
    ``a.b``, since ``b`` may be a module); relative imports resolved against the module's package."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            found.add(base)
            found |= {f"{base}.{alias.name}" for alias in node.names}
    return {module for module in found if module == "dtla" or module.startswith("dtla.")}


def modules_under(folder: Path) -> list[Path]:
    return sorted(folder.rglob("*.py"))


def climbs(module: str, targets: tuple[str, ...]) -> bool:
    return any(module == target or module.startswith(target + ".") for target in targets)


@pytest.mark.parametrize("path", modules_under(PACKAGE / "stages"), ids=lambda p: p.name)
def test_no_stage_imports_the_api_or_play(path):
    bad = sorted(m for m in imported_modules(path) if climbs(m, ("dtla.api", "dtla.play")))
    assert not bad, f"{path.relative_to(SRC)} imports {bad}: load models with dtla.training.loading instead"


@pytest.mark.parametrize("path", [PACKAGE / "api.py", PACKAGE / "play.py"], ids=lambda p: p.name)
def test_the_api_and_play_import_no_stage(path):
    bad = sorted(m for m in imported_modules(path) if climbs(m, ("dtla.stages",)))
    assert not bad, f"{path.relative_to(SRC)} imports {bad}: what it needs belongs on the training floor"


@pytest.mark.parametrize("path", [p for folder in ("training", "models", "envs", "data")
                                  for p in modules_under(PACKAGE / folder)], ids=lambda p: module_name(p))
def test_lower_floors_import_no_stage_api_or_report(path):
    bad = sorted(m for m in imported_modules(path)
                 if climbs(m, ("dtla.stages", "dtla.api", "dtla.play", "dtla.report")))
    assert not bad, f"{path.relative_to(SRC)} imports {bad}, a floor above it"


def test_the_reader_sees_imports_inside_functions_and_relative_ones(tmp_path):
    """The rule cannot pass by not seeing an import: a lazy and a relative one are both found."""
    package = tmp_path / "dtla" / "stages"
    package.mkdir(parents=True)
    module = package / "figure.py"
    module.write_text("def main():\n    from dtla.api import open_policy\n    from ..training import loading\n")
    global SRC
    saved, SRC = SRC, tmp_path
    try:
        assert {"dtla.api", "dtla.api.open_policy", "dtla.training", "dtla.training.loading"} <= imported_modules(module)
    finally:
        SRC = saved
