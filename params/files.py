"""``.parm`` files in the MAVProxy / Mission Planner convention.

One ``NAME VALUE`` per line (``NAME,VALUE`` is accepted too), ``#`` starts a comment, blank lines
are skipped. Writing is atomic: a temporary file in the same folder is renamed over the target, so a
crash mid-write leaves the previous file intact.
"""

from __future__ import annotations

import difflib
import math
import os
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path

from params.spec import ParamError, ParamSpec

__all__ = ["ParamFileError", "format_parm", "read_parm", "write_parm"]


class ParamFileError(ParamError):
    """A ``.parm`` file that cannot be read; the message names the file and the line."""


def read_parm(path: str | os.PathLike[str], specs: Iterable[ParamSpec] | None = None) -> dict[str, float]:
    """Read ``NAME VALUE`` pairs from ``path``.

    Parameters
    ----------
    path
        The file.
    specs
        If given, every name must be declared there and every value valid for it.

    Raises
    ------
    ParamFileError
        Naming the file, the line number and the reason: not UTF-8, syntax, a name set twice, a value that
        is not a finite number, an unknown name (with the closest known one), a value outside the spec.
    """
    table = {s.name: s for s in specs} if specs is not None else None
    values: dict[str, float] = {}
    lines: dict[str, int] = {}  # the line each name was set on
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        msg = f"{path}: cannot read: {exc.strerror or exc}"
        raise ParamFileError(msg) from exc
    except UnicodeDecodeError as exc:
        line_number = Path(path).read_bytes()[: exc.start].count(b"\n") + 1
        msg = f"{path}:{line_number}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})"
        raise ParamFileError(msg) from exc
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 2:
            msg = f"{path}:{number}: expected 'NAME VALUE', got {raw.strip()!r}"
            raise ParamFileError(msg)
        name, text_value = parts
        try:
            value = float(text_value)
        except ValueError:
            msg = f"{path}:{number}: {name}: {text_value!r} is not a number"
            raise ParamFileError(msg) from None
        if name in lines:
            msg = f"{path}:{number}: {name}: set again (first on line {lines[name]}); one line per parameter"
            raise ParamFileError(msg)
        lines[name] = number
        if not math.isfinite(value):
            msg = f"{path}:{number}: {name}: {text_value!r} is not a finite number"
            raise ParamFileError(msg)
        if table is not None:
            spec = table.get(name)
            if spec is None:
                close = difflib.get_close_matches(name.upper(), table, n=1, cutoff=0.8)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                msg = f"{path}:{number}: {name!r} is not a known parameter{hint}"
                raise ParamFileError(msg)
            try:
                value = spec.validate(value)
            except ParamError as exc:
                msg = f"{path}:{number}: {exc}"
                raise ParamFileError(msg) from exc
        values[name] = value
    return values


def format_parm(values: Mapping[str, float], specs: Iterable[ParamSpec] | None = None) -> str:
    """Text of a ``.parm`` file; with ``specs``, each line carries its unit and description."""
    table = {s.name: s for s in specs} if specs is not None else {}
    lines = []
    for name, value in values.items():
        spec = table.get(name)
        text = f"{int(value)}" if spec is not None and spec.type.is_integer else repr(float(value))
        line = f"{name:<16} {text}"
        if spec is not None:
            unit = f" [{spec.units}]" if spec.units else ""
            line = f"{line:<30} # {spec.description}{unit}"
        lines.append(line)
    return "\n".join(lines) + "\n"


def write_parm(
    path: str | os.PathLike[str], values: Mapping[str, float], specs: Iterable[ParamSpec] | None = None
) -> None:
    """Write ``values`` to ``path`` atomically (temporary file, fsync, rename)."""
    target = Path(path)
    text = format_parm(values, specs)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        Path(tmp_name).replace(target)
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
