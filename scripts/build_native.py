"""Compile the simulator's hot float modules with mypyc, into ``build/native/`` (optional, a cache).

Usage: .venv/bin/python scripts/build_native.py [--if-stale] [--clean]

The modules are listed once, in ``pyproject.toml`` under ``[tool.nsb-native] modules``. They are
compiled by mypyc (part of mypy, already a test dependency; it needs a C compiler and the Python
headers) into C extensions of the same code: the same IEEE double arithmetic and the same ``math``
calls, so the same numbers - the Echo Park lockstep track is byte-identical with and without them, and
``tests/sim_physics/test_native.py`` checks the compiled integrator step by step against the source.
The build goes to ``build/native/`` with a manifest of the sources' SHA-256, and a ``.pth`` file in the
virtual environment loads it in every interpreter of the environment through ``scripts/nsb_native.py``,
which uses the build only while every source still matches (else the ``.py`` files, as if there were
no build). ``NSB_NATIVE=0`` turns it off for one run.

``--if-stale`` builds only when the sources changed since the last build (``scripts/test`` runs it);
``--clean`` removes the build and the ``.pth`` file. Exit status 0 also when the build fails (no
compiler): the project then runs as pure Python, which is always correct, only slower; it says so.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.machinery
import json
import shutil
import sys
import sysconfig
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "build" / "native"
PTH_NAME = "nsb_native.pth"


def _modules() -> list[str]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    modules = config.get("tool", {}).get("nsb-native", {}).get("modules", [])
    if not isinstance(modules, list) or not all(isinstance(m, str) and m.endswith(".py") for m in modules):
        msg = "pyproject.toml [tool.nsb-native] modules: must be a list of .py paths"
        raise SystemExit(msg)
    return modules


def _name(source: str) -> str:
    return source.removesuffix(".py").replace("/", ".")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _fresh(sources: list[str]) -> bool:
    try:
        manifest = json.loads((OUT / "manifest.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    modules = manifest.get("modules", {})
    return (
        manifest.get("cache_tag") == sys.implementation.cache_tag
        and set(modules) == {_name(s) for s in sources}
        and all(
            (OUT / entry["extension"]).is_file() and _sha256(ROOT / entry["source"]) == entry["sha256"]
            for entry in modules.values()
        )
        and _pth_path().is_file()
    )


def _pth_path() -> Path:
    return Path(sysconfig.get_paths()["purelib"]) / PTH_NAME


def _install_pth() -> None:
    lib = OUT / "lib"
    line = (
        f"import os, sys; nsb_native_dir = {str(OUT)!r}; "
        f"nsb_native_ok = os.path.isfile({str(lib / 'nsb_native.py')!r}); "
        f"nsb_native_ok and sys.path.append({str(lib)!r}); "
        "nsb_native_ok and __import__('nsb_native').install(nsb_native_dir)\n"
    )
    _pth_path().write_text(line, encoding="utf-8")


def clean() -> None:
    """Remove the build and the ``.pth`` file."""
    shutil.rmtree(OUT, ignore_errors=True)
    _pth_path().unlink(missing_ok=True)


def build(sources: list[str]) -> None:
    """Compile ``sources`` into a fresh ``build/native/`` (replaced only once the new build is complete)."""
    from mypyc.build import mypycify  # noqa: PLC0415 - only when building
    from setuptools import Distribution  # type: ignore[import-untyped]  # noqa: PLC0415

    work = ROOT / "build" / "native-work"
    shutil.rmtree(work, ignore_errors=True)
    new = work / "out"
    extensions = mypycify(sources, opt_level="3", target_dir=str(work / "c"))
    # A Distribution of our own: setuptools.setup() would read the project's pyproject.toml, which is
    # for pip (and an older setuptools in the environment may not read its PEP 639 license field).
    dist = Distribution({"name": "nsb-native", "ext_modules": extensions})
    dist.script_args = ["build_ext", "--build-lib", str(new / "ext"), "--build-temp", str(work / "tmp")]
    dist.parse_command_line()
    dist.run_commands()
    lib = new / "lib"
    lib.mkdir(parents=True)
    for shared in (new / "ext").glob("*__mypyc*"):  # the build's one shared library: imported by name
        shared.rename(lib / shared.name)
    shutil.copy2(ROOT / "scripts" / "nsb_native.py", lib / "nsb_native.py")
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    modules = {}
    for source in sources:
        extension = Path("ext") / (source.removesuffix(".py") + suffix)
        if not (new / extension).is_file():
            msg = f"mypyc built no {extension} for {source}"
            raise RuntimeError(msg)
        modules[_name(source)] = {"source": source, "sha256": _sha256(ROOT / source), "extension": str(extension)}
    manifest = {
        "source_root": str(ROOT),
        "cache_tag": sys.implementation.cache_tag,
        "extension_suffix": suffix,
        "modules": modules,
    }
    (new / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    shutil.rmtree(OUT, ignore_errors=True)
    new.rename(OUT)
    shutil.rmtree(work, ignore_errors=True)
    _install_pth()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--if-stale", action="store_true", help="build only if a source changed")
    parser.add_argument("--clean", action="store_true", help="remove the build and the .pth file")
    args = parser.parse_args()
    if args.clean:
        clean()
        print("build_native: removed")
        return
    sources = _modules()
    if args.if_stale and _fresh(sources):
        print(f"build_native: up to date ({len(sources)} modules)")
        return
    try:
        build(sources)
    except Exception as exc:
        clean()
        print(f"build_native: not built ({type(exc).__name__}: {exc}); running as pure Python", file=sys.stderr)
        return
    print(f"build_native: {len(sources)} modules compiled into {OUT}")


if __name__ == "__main__":
    main()
