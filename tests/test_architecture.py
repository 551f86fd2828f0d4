"""Meta-tests that keep the architecture honest: what each package may import."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

FORBIDDEN = {
    "params": {"asyncio", "socket", "pymavlink", "numpy", "guidance", "companion", "mavlink_sim", "pyproj"},
    "guidance": {"asyncio", "socket", "pymavlink", "companion", "mavlink_sim", "aiomqtt", "time", "logging"},
    "mavlink_sim": {"guidance", "companion"},
    "companion": {"mavlink_sim"},
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_imports_only_what_it_may(package: str) -> None:
    offenders = []
    for path in sorted((ROOT / package).rglob("*.py")):
        bad = _imports(path) & FORBIDDEN[package]
        if bad:
            offenders.append(f"{path.relative_to(ROOT)}: {sorted(bad)}")
    assert not offenders, "\n".join(offenders)


def test_only_codec_modules_import_pymavlink() -> None:
    allowed_companion = {"codec.py", "tlog.py"}
    offenders = []
    for path in sorted((ROOT / "companion").rglob("*.py")):
        if "pymavlink" in _imports(path) and path.name not in allowed_companion:
            offenders.append(str(path.relative_to(ROOT)))
    assert not offenders, offenders
