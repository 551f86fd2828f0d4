"""Synthetic inputs for the runner's tests: a truth-track CSV and a .tlog written frame by frame."""

from __future__ import annotations

import math
import struct
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_sim.geodesy import LocalFrame

HEADER = (
    "t_s,lat,lon,north_m,east_m,heading_deg,course_deg,speed_mps,yaw_rate_dps,thrust_left_n,thrust_right_n,"
    "rudder_deg,wind_speed_mps,wind_from_deg,contact"
)
ORIGIN = (34.0727, -118.2606)


def track_text(points: list[tuple[float, float, float]], contact_from: int | None = None, name: str = "rock") -> str:
    """Track CSV for ``(t_s, north_m, east_m)`` rows; rows from ``contact_from`` on carry ``name``."""
    frame = LocalFrame(*ORIGIN)
    lines = [HEADER]
    for i, (t, n, e) in enumerate(points):
        lat, lon = frame.to_geodetic(n, e)
        contact = name if contact_from is not None and i >= contact_from else ""
        lines.append(f"{t:.3f},{lat:.8f},{lon:.8f},{n:.3f},{e:.3f},0.00,0.00,1.000,0.000,5,5,0,0,0,{contact}")
    return "\n".join(lines) + "\n"


class TlogWriter:
    """Writes MAVLink 2 frames in .tlog format (8-byte big-endian microseconds, then the frame)."""

    def __init__(self, path: Path) -> None:
        self._file = path.open("wb")
        self._autopilot = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self._companion = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        self._gcs = mavlink.MAVLink(None, srcSystem=245, srcComponent=190)
        self.unix_us = 1_700_000_000_000_000

    def _write(self, link: mavlink.MAVLink, msg: mavlink.MAVLink_message) -> None:
        self.unix_us += 1000
        self._file.write(struct.pack(">Q", self.unix_us) + msg.pack(link))

    def autopilot(self, msg: mavlink.MAVLink_message) -> None:
        self._write(self._autopilot, msg)

    def companion(self, msg: mavlink.MAVLink_message) -> None:
        self._write(self._companion, msg)

    def gcs(self, msg: mavlink.MAVLink_message) -> None:
        self._write(self._gcs, msg)

    def close(self) -> None:
        self._file.close()


def write_flight(path: Path, duration_s: float = 400.0, start_s: float = 10.0) -> None:
    """A boat going round a 20 m circle at 1 m/s from ``start_s``, with the companion's internals at 10 Hz.

    Also: a mission upload of two waypoints (seq 1, 2), one exclusion circle, HOME_POSITION, an accepted
    MISSION_START at ``start_s``, and ``Target 1/2 reached (seq 1)`` at 50 s.
    """
    frame = LocalFrame(*ORIGIN)
    w = TlogWriter(path)
    lat0, lon0 = (int(v * 1e7) for v in ORIGIN)
    w.autopilot(mavlink.MAVLink_home_position_message(lat0, lon0, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))
    for seq, (n, e) in enumerate([(0.0, 0.0), (20.0, 0.0), (0.0, 20.0)]):
        lat, lon = frame.to_geodetic(n, e)
        w.gcs(
            mavlink.MAVLink_mission_item_int_message(
                1, 1, seq, 3, 16, 0, 1, 0, 1.5, 0, math.nan, int(lat * 1e7), int(lon * 1e7), 0, 0
            )
        )
    lat, lon = frame.to_geodetic(10.0, 10.0)
    w.gcs(
        mavlink.MAVLink_mission_item_int_message(
            1, 1, 0, 0, 5004, 0, 0, 4.0, 0, 0, 0, int(lat * 1e7), int(lon * 1e7), 0, 1
        )
    )
    t = 0.0
    reached_sent = False
    while t <= duration_s:
        ms = int(t * 1000)
        moving = t >= start_s
        angle = (t - start_s) / 20.0 if moving else 0.0  # 1 m/s on a 20 m radius
        n, e = 20.0 * math.sin(angle), 20.0 * (1.0 - math.cos(angle))
        lat, lon = frame.to_geodetic(n, e)
        course = angle % (2 * math.pi)
        w.autopilot(
            mavlink.MAVLink_global_position_int_message(
                ms, int(lat * 1e7), int(lon * 1e7), 0, 0,
                int(100 * math.cos(course)) if moving else 0, int(100 * math.sin(course)) if moving else 0, 0,
                int(math.degrees(course) * 100) % 36000,
            )
        )  # fmt: skip
        if moving:
            for name, value in (
                ("U_NSB", 1.0),
                ("U", 0.95),
                ("CHI_NSB", course + 0.05),
                ("CHI", course),
                ("E_CHI", 0.05),
            ):
                w.companion(mavlink.MAVLink_named_value_float_message(ms, name.encode(), value))
        if abs(t - start_s) < 1e-9:
            w.autopilot(mavlink.MAVLink_command_ack_message(300, 0))
        if t >= 50.0 and not reached_sent:
            w.companion(mavlink.MAVLink_statustext_message(6, b"Target 1/2 reached (seq 1)"))
            w.companion(mavlink.MAVLink_mission_item_reached_message(1))
            reached_sent = True
        t = round(t + 0.1, 3)
    w.close()
