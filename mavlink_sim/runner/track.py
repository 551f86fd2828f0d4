"""The simulator's truth track CSV: read it whole after a run, or follow its tail during one.

Header (exact, INTERFACES C)::

    t_s,lat,lon,north_m,east_m,heading_deg,course_deg,speed_mps,yaw_rate_dps,thrust_left_n,thrust_right_n,
    rudder_deg,wind_speed_mps,wind_from_deg,contact

``north_m``/``east_m`` are metres from the world's origin; ``contact`` is the name of what was hit or empty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "TRACK_COLUMNS",
    "FloatArray",
    "Track",
    "TrackError",
    "TrackTail",
    "load_track",
    "parse_track",
    "trim_track_file",
]

FloatArray = NDArray[np.float64]

TRACK_COLUMNS = (
    "t_s",
    "lat",
    "lon",
    "north_m",
    "east_m",
    "heading_deg",
    "course_deg",
    "speed_mps",
    "yaw_rate_dps",
    "thrust_left_n",
    "thrust_right_n",
    "rudder_deg",
    "wind_speed_mps",
    "wind_from_deg",
    "contact",
)
_HEADER = ",".join(TRACK_COLUMNS)


class TrackError(ValueError):
    """A track file that cannot be read; ``str`` is ``"<file>: <where>: <reason>"``."""


@dataclass(frozen=True)
class Track:
    """A truth track, one array per numeric column (SI units except where the column name says deg).

    Attributes
    ----------
    columns
        Numeric columns by name, each of shape (n,).
    contact
        The ``contact`` column, one string per row (empty when nothing is touched).
    """

    columns: dict[str, FloatArray]
    contact: tuple[str, ...]

    def __getitem__(self, name: str) -> FloatArray:
        return self.columns[name]

    def __len__(self) -> int:
        return len(self.contact)


def load_track(path: str | Path) -> Track:
    """Read a whole track file (an incomplete last line, as left by a killed writer, is ignored)."""
    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TrackError(f"{name}: file: not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TrackError(f"{name}: file: cannot read: {exc}") from exc
    return parse_track(text, name)


def parse_track(text: str, name: str = "<track>") -> Track:
    """Parse the text of a track file (see :func:`load_track`)."""
    lines = text.split("\n")
    if lines[0].strip() != _HEADER:
        raise TrackError(f"{name}: line 1: header is not {_HEADER!r}")
    if not text.endswith("\n"):
        lines = lines[:-1]  # the writer was stopped mid-line
    numeric = len(TRACK_COLUMNS) - 1
    rows: list[list[float]] = []
    contact: list[str] = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        fields = line.rstrip("\r").split(",")
        if len(fields) != len(TRACK_COLUMNS):
            raise TrackError(f"{name}: line {number}: {len(fields)} fields, expected {len(TRACK_COLUMNS)}")
        try:
            rows.append([float(f) for f in fields[:numeric]])
        except ValueError as exc:
            raise TrackError(f"{name}: line {number}: {exc}") from exc
        contact.append(fields[numeric].strip())
    data = np.array(rows, dtype=np.float64).reshape(-1, numeric)
    columns = {column: data[:, i].copy() for i, column in enumerate(TRACK_COLUMNS[:numeric])}
    return Track(columns=columns, contact=tuple(contact))


def trim_track_file(path: str | Path, end_s: float) -> int:
    """Cut a track file after simulated time ``end_s`` (rows with ``t_s`` up to ``end_s`` + 1 ms stay).

    Returns
    -------
    The number of rows dropped (an incomplete last line is dropped too).

    Raises
    ------
    TrackError
        The file cannot be read or written.
    """
    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TrackError(f"{name}: file: cannot read: {exc}") from exc
    lines = text.split("\n")
    if not text.endswith("\n"):
        lines = lines[:-1]  # the writer was stopped mid-line
    kept = lines[:1]
    dropped = 0
    for line in lines[1:]:
        if not line.strip():
            continue
        try:
            t_s = float(line.split(",", 1)[0])
        except ValueError:
            t_s = math.inf
        if t_s <= end_s + 1e-3 and dropped == 0:
            kept.append(line)
        else:
            dropped += 1
    try:
        Path(path).write_text("\n".join(kept) + "\n", encoding="utf-8")
    except OSError as exc:
        raise TrackError(f"{name}: file: cannot write: {exc}") from exc
    return dropped


class TrackTail:
    """Follow a track file while the simulator writes it: the latest simulated time and any contact.

    Every complete row is also kept whole, read as :func:`parse_track` reads it, so that after the run
    :meth:`track` gives the track without reading the file again.

    Parameters
    ----------
    path
        The track file (it may not exist yet).
    """

    def __init__(self, path: str | Path) -> None:
        self._path = Path(path)
        self._offset = 0
        self._partial = b""
        self.time_s: float | None = None
        self.contact: str | None = None
        self.t_s: list[float] = []
        """Every row's ``t_s`` so far, with :attr:`north_m` and :attr:`east_m` (the path as far as it is written)."""
        self.north_m: list[float] = []
        self.east_m: list[float] = []
        self._rows: list[list[float]] = []
        self._contacts: list[str] = []
        self._lines = 0  # complete lines read, the header included
        self._clean = True  # every line so far is one parse_track reads without an error

    def poll(self) -> None:
        """Read what was appended since the last call and update :attr:`time_s` and :attr:`contact`."""
        try:
            with self._path.open("rb") as handle:
                handle.seek(self._offset)
                chunk = handle.read()
        except FileNotFoundError:
            return
        self._offset += len(chunk)
        data = self._partial + chunk
        lines = data.split(b"\n")
        self._partial = lines.pop()
        for line in lines:
            self._lines += 1
            if self._lines == 1:
                self._clean = self._clean and line.decode("utf-8", "replace").strip() == _HEADER
            self._read_row(line)

    def _read_row(self, line: bytes) -> None:
        fields = line.split(b",")
        if len(fields) != len(TRACK_COLUMNS) or fields[0] == b"t_s":
            if self._lines > 1 and line.strip():  # not the header, not blank: parse_track would refuse it
                self._clean = False
            return
        try:
            t_s, north_m, east_m = float(fields[0]), float(fields[3]), float(fields[4])
        except ValueError:
            self._clean = False
            return
        self.time_s = t_s
        self.t_s.append(t_s)
        self.north_m.append(north_m)
        self.east_m.append(east_m)
        name = fields[-1].strip().decode("utf-8", "replace")
        if name and self.contact is None:
            self.contact = name
        if self._clean:
            try:  # as parse_track: text, the carriage return off, every numeric field a float
                text = line.decode("utf-8").rstrip("\r").split(",")
                self._rows.append([float(f) for f in text[: len(TRACK_COLUMNS) - 1]])
                self._contacts.append(text[-1].strip())
            except (UnicodeDecodeError, ValueError):
                self._clean = False

    def track(self, end_s: float | None = None) -> Track | None:
        """The rows read so far as :func:`load_track` gives them, cut after ``end_s`` as :func:`trim_track_file` cuts.

        Returns
        -------
        ``load_track(path)`` of the file as far as it has been polled, after ``trim_track_file(path,
        end_s)`` when ``end_s`` is given; None when some line is not one :func:`parse_track` reads (then
        read the file: its error names the line), or nothing has been read.
        """
        if not self._clean or self._lines == 0:
            return None
        try:  # load_track decodes the whole file, an unfinished last line too
            self._partial.decode("utf-8")
        except UnicodeDecodeError:
            return None
        count = len(self._rows)
        if end_s is not None:
            limit = end_s + 1e-3
            count = next((i for i, row in enumerate(self._rows) if not row[0] <= limit), count)
        numeric = len(TRACK_COLUMNS) - 1
        data = np.array(self._rows[:count], dtype=np.float64).reshape(-1, numeric)
        columns = {column: data[:, i].copy() for i, column in enumerate(TRACK_COLUMNS[:numeric])}
        return Track(columns=columns, contact=tuple(self._contacts[:count]))
