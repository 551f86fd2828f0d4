"""Mission progress on disk, so that a restart mid-mission continues where it stopped.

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
from dataclasses import dataclass
from pathlib import Path

__all__ = ["PROGRESS_FILE", "Progress", "load_progress", "save_progress"]

_log = logging.getLogger(__name__)

PROGRESS_FILE = "progress.json"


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
    except (OSError, ValueError, KeyError, TypeError) as exc:
        _log.warning("%s: ignoring unreadable progress file: %s", path, exc)
        return None
    return progress


def save_progress(state_dir: Path, progress: Progress) -> None:
    """Write ``progress`` atomically."""
    state_dir.mkdir(parents=True, exist_ok=True)
    text = json.dumps(
        {
            "mission_id": progress.mission_id,
            "visited": sorted(progress.visited),
            "skipped": sorted(progress.skipped),
        }
    )
    fd, tmp = tempfile.mkstemp(prefix=f".{PROGRESS_FILE}.", dir=state_dir)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        Path(tmp).replace(state_dir / PROGRESS_FILE)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
