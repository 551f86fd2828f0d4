"""Load the project's mypyc-compiled modules, and only while every one of them matches its source.

``scripts/build_native.py`` compiles the modules listed in ``pyproject.toml`` (``[tool.nsb-native]``)
with mypyc into ``build/native/`` and copies this file there; a ``.pth`` file in the virtual environment
runs :func:`install` when any of its interpreters starts (the simulator, the companion, the runner, the
tests and the processes they start). The compiled code is a cache of the Python source, never a second
implementation:

* a module is loaded from its compiled extension only if **every** listed source still has the SHA-256
  the build recorded (mypyc calls between the modules of one build directly, so one edited source
  invalidates them all) and the interpreter is the one the build was made for; otherwise the ordinary
  ``.py`` files are imported, as if there were no build;
* ``NSB_NATIVE=0`` in the environment turns it off (for a pure-Python run, e.g. an A/B comparison);
* nothing here raises: a missing or unreadable manifest means pure Python.

``nsb_native.status()`` says which it is (the simulator logs it at start).
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import json
import os
import sys
from pathlib import Path
from typing import Any

MANIFEST = "manifest.json"

_finder: NativeFinder | None = None
_status = "off: not installed"


def _sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def _same_file(a: str | os.PathLike[str], b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


class NativeFinder:
    """A meta-path finder for the modules of one native build (see the module's docstring)."""

    def __init__(self, root: Path, manifest: dict[str, Any]) -> None:
        self.root = root
        self.source_root = Path(manifest["source_root"])
        self.modules: dict[str, dict[str, str]] = manifest["modules"]
        self._fresh: bool | None = None
        self.loaded: list[str] = []

    def fresh(self) -> bool:
        """Whether every source still has the recorded hash (checked once, at the first import of one)."""
        if self._fresh is None:
            self._fresh = all(
                _sha256(self.source_root / entry["source"]) == entry["sha256"] for entry in self.modules.values()
            )
        return self._fresh

    def find_spec(self, fullname: str, path: object = None, target: object = None) -> Any:
        """The compiled extension's spec for a listed module of a fresh build, else ``None`` (the source)."""
        entry = self.modules.get(fullname)
        if entry is None or not self.fresh():
            return None
        # Only in place of the very file that was compiled: another checkout sharing the environment (a
        # git worktree on PYTHONPATH) imports its own source.
        source = importlib.machinery.PathFinder.find_spec(fullname, path)  # type: ignore[arg-type]
        if source is None or source.origin is None or not _same_file(source.origin, self.source_root / entry["source"]):
            return None
        location = self.root / entry["extension"]
        if not location.is_file():
            return None
        loader = importlib.machinery.ExtensionFileLoader(fullname, str(location))
        spec = importlib.util.spec_from_file_location(fullname, location, loader=loader)
        self.loaded.append(fullname)
        return spec


def install(root: str | os.PathLike[str]) -> None:
    """Put the build in ``root`` in front of the ordinary import, if it is usable; never raises."""
    global _finder, _status  # noqa: PLW0603 - one finder per interpreter
    if _finder is not None:
        return
    if os.environ.get("NSB_NATIVE", "1") == "0":
        _status = "off: NSB_NATIVE=0"
        return
    base = Path(root)
    try:
        manifest = json.loads((base / MANIFEST).read_text(encoding="utf-8"))
        if (
            manifest.get("cache_tag") != sys.implementation.cache_tag
            or manifest.get("extension_suffix") != importlib.machinery.EXTENSION_SUFFIXES[0]
        ):
            _status = "off: built for another interpreter"
            return
        finder = NativeFinder(base, manifest)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        _status = f"off: no usable build in {base} ({type(exc).__name__})"
        return
    lib = str(base / "lib")  # the shared library the compiled modules load (one per build), by name
    if lib not in sys.path:
        sys.path.append(lib)
    sys.meta_path.insert(0, finder)
    _finder = finder
    _status = "on"


def status() -> str:
    """``on: N modules compiled`` / ``stale: ...`` / ``off: why``, for a log line."""
    finder = _finder
    if finder is None:
        return _status
    if not finder.fresh():
        return "stale: a source changed since the build (pure Python; run scripts/build_native.py)"
    return f"on: {len(finder.loaded)} of {len(finder.modules)} compiled modules loaded"
