"""The truth track CSV: one row per sample of :class:`mavlink_sim.boat.Truth` (INTERFACES section C).

Header (exact)::

    t_s,lat,lon,north_m,east_m,heading_deg,course_deg,speed_mps,yaw_rate_dps,thrust_left_n,thrust_right_n,
    rudder_deg,wind_speed_mps,wind_from_deg,contact

Headings, courses and wind directions are in degrees in [0, 360); yaw rate and rudder in degrees (signed, +
bow to starboard); ``contact`` is the name of what was hit or empty. Latitude/longitude carry 8 decimals
(about a millimetre), metres 3.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import TracebackType
from typing import TextIO

from mavlink_sim.boat import Truth

__all__ = ["TRACK_HEADER", "TrackWriter"]

TRACK_HEADER = (
    "t_s,lat,lon,north_m,east_m,heading_deg,course_deg,speed_mps,yaw_rate_dps,thrust_left_n,thrust_right_n,"
    "rudder_deg,wind_speed_mps,wind_from_deg,contact"
)


def _compass_deg(angle_rad: float) -> float:
    deg = math.degrees(angle_rad) % 360.0
    return 0.0 if deg >= 359.9995 else deg


class TrackWriter:
    """Writes the truth track CSV; use as a context manager or call :meth:`close`.

    Parameters
    ----------
    path : str or Path
        Output file (created or truncated; the header is written at once).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file: TextIO | None = self.path.open("w", encoding="utf-8", newline="")
        self._file.write(TRACK_HEADER + "\n")
        self.rows = 0

    def write(self, truth: Truth, lat: float, lon: float) -> None:
        """Append one row for ``truth`` at geodetic ``lat``/``lon`` (degrees)."""
        if self._file is None:
            msg = f"{self.path}: track is closed"
            raise ValueError(msg)
        contact = (truth.contact or "").replace(",", "_").replace("\n", " ")
        self._file.write(
            f"{truth.t_s:.3f},{lat:.8f},{lon:.8f},{truth.north_m:.3f},{truth.east_m:.3f},"
            f"{_compass_deg(truth.heading_rad):.2f},{_compass_deg(truth.course_rad):.2f},{truth.speed_m_s:.3f},"
            f"{math.degrees(truth.r_rad_s):.3f},{truth.thrust_left_n:.3f},{truth.thrust_right_n:.3f},"
            f"{math.degrees(truth.rudder_rad):.2f},{truth.wind_speed_m_s:.3f},{_compass_deg(truth.wind_from_rad):.1f},"
            f"{contact}\n"
        )
        self.rows += 1

    def flush(self) -> None:
        """Push buffered rows to the file."""
        if self._file is not None:
            self._file.flush()

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> TrackWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
