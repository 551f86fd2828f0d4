"""Mission progress on disk, so that a restart mid-mission continues where it stopped.

The companion's core reaches its files only through a :class:`Store` (the service passes a
:class:`FileStore`; in-memory tests a :class:`MemoryStore`).

One JSON file, ``progress.json`` in the state directory: the mission identity (a CRC of the plan)
and the visited and skipped target seqs. Written atomically (temporary file, fsync, rename) after
every reached or skipped target, so a crash at any moment leaves either the old or the new file.
On start, the progress is used only if the FC's plan has the same identity; a different plan starts
fresh (and overwrites the file at its first event).
"""

from __future__ import annotations

import json
import logging
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from params import write_parm
from params.definitions import COMPANION_SPECS, GUIDANCE_SPECS

__all__ = [
    "PROGRESS_FILE",
    "SIGNING_FILE",
    "FileStore",
    "MemoryStore",
    "Progress",
    "Store",
    "load_progress",
    "save_progress",
]

_log = logging.getLogger(__name__)

PROGRESS_FILE = "progress.json"
SIGNING_FILE = "signing.json"


@dataclass(frozen=True, slots=True)
class Progress:
    """Which targets of which plan are done."""

    mission_id: int
    visited: frozenset[int]
    skipped: frozenset[int]


def load_progress(state_dir: Path) -> Progress | None:
    """The saved progress, or ``None`` if there is none or it cannot be read (logged, naming the file)."""
    path = state_dir / PROGRESS_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        progress = Progress(
            int(data["mission_id"]),
            frozenset(int(s) for s in data["visited"]),
            frozenset(int(s) for s in data["skipped"]),
        )
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError, OverflowError) as exc:  # OverflowError: int(Infinity)
        _log.warning("%s: ignoring unreadable progress file: %s", path, exc)
        return None
    return progress


def save_progress(state_dir: Path, progress: Progress) -> None:
    """Write ``progress`` atomically."""
    text = json.dumps(
        {
            "mission_id": progress.mission_id,
            "visited": sorted(progress.visited),
            "skipped": sorted(progress.skipped),
        }
    )
    _write_atomic(state_dir, PROGRESS_FILE, text)


def _write_atomic(state_dir: Path, name: str, text: str) -> None:
    """``text`` into ``state_dir/name``: a temporary file, fsync, rename (the old or the new file, never half)."""
    state_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", dir=state_dir)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        Path(tmp).replace(state_dir / name)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class Store(Protocol):
    """Where the companion keeps what must survive a restart: mission progress and changed parameters."""

    def load_progress(self) -> Progress | None:
        """The saved progress, ``None`` if there is none (or it cannot be read)."""

    def save_progress(self, progress: Progress) -> None:
        """Keep ``progress``; raises :class:`OSError` if it could not be written."""

    def save_params(self, values: Mapping[str, float]) -> None:
        """Keep the parameter values; raises :class:`OSError` if they could not be written."""

    def load_signing_timestamp(self) -> int | None:
        """The signing timestamp persisted by an earlier run, ``None`` if none."""

    def save_signing_timestamp(self, timestamp: int) -> None:
        """Keep the signing timestamp; raises :class:`OSError` if it could not be written."""


class FileStore:
    """The service's store: ``progress.json`` in ``state_dir``, parameters in the ``.parm`` file (if any)."""

    def __init__(self, state_dir: Path, params_path: Path | None = None) -> None:
        self.state_dir = state_dir
        self.params_path = params_path

    def load_progress(self) -> Progress | None:
        """:func:`load_progress` from the state directory."""
        return load_progress(self.state_dir)

    def save_progress(self, progress: Progress) -> None:
        """:func:`save_progress` into the state directory."""
        save_progress(self.state_dir, progress)

    def save_params(self, values: Mapping[str, float]) -> None:
        """Write the ``.parm`` file atomically (nothing without a params path)."""
        if self.params_path is not None:
            write_parm(self.params_path, dict(values), GUIDANCE_SPECS + COMPANION_SPECS)

    def load_signing_timestamp(self) -> int | None:
        """``signing.json`` in the state directory (unreadable: logged, ``None``)."""
        path = self.state_dir / SIGNING_FILE
        try:
            value = json.loads(path.read_text(encoding="utf-8"))["timestamp"]
        except FileNotFoundError:
            return None
        except (OSError, ValueError, KeyError, TypeError) as exc:
            _log.warning("%s: ignoring unreadable signing state: %s", path, exc)
            return None
        return value if isinstance(value, int) and value >= 0 else None

    def save_signing_timestamp(self, timestamp: int) -> None:
        """Write ``signing.json`` atomically."""
        _write_atomic(self.state_dir, SIGNING_FILE, json.dumps({"timestamp": timestamp}))


class MemoryStore:
    """A store in memory (tests, and a companion run without a state directory)."""

    def __init__(self, progress: Progress | None = None) -> None:
        self.progress = progress
        self.params: dict[str, float] | None = None
        self.signing_timestamp: int | None = None
        self.fail: OSError | None = None  # set to make every save fail with it

    def load_progress(self) -> Progress | None:
        """The last saved progress."""
        return self.progress

    def save_progress(self, progress: Progress) -> None:
        """Keep ``progress`` (or raise :attr:`fail`)."""
        if self.fail is not None:
            raise self.fail
        self.progress = progress

    def save_params(self, values: Mapping[str, float]) -> None:
        """Keep a copy of ``values`` (or raise :attr:`fail`)."""
        if self.fail is not None:
            raise self.fail
        self.params = dict(values)

    def load_signing_timestamp(self) -> int | None:
        """The last saved signing timestamp."""
        return self.signing_timestamp

    def save_signing_timestamp(self, timestamp: int) -> None:
        """Keep ``timestamp`` (or raise :attr:`fail`)."""
        if self.fail is not None:
            raise self.fail
        self.signing_timestamp = timestamp
