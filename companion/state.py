"""The vessel's state in the local frame, from the flight controller's telemetry.

:class:`LocalFrame` maps latitude/longitude to metres north/east of the mission origin (the plan's
home) with pyproj (an azimuthal equidistant projection centred on the origin, WGS84): never
hand-rolled geodesy. :class:`StateTracker` combines GLOBAL_POSITION_INT (position, velocity over
ground, FC time) with the latest ATTITUDE (heading, yaw rate) into :class:`guidance.VesselState`,
one per position report, in flight-controller time (``time_boot_ms``), never the wall clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pyproj import Transformer

from companion.codec import Attitude, GlobalPosition
from guidance import VesselState

__all__ = ["LocalFrame", "StateTracker"]


class LocalFrame:
    """Geodetic <-> local NED (north, east metres) around an origin."""

    def __init__(self, origin_lat_deg: float, origin_lon_deg: float) -> None:
        self.origin_lat_deg = origin_lat_deg
        self.origin_lon_deg = origin_lon_deg
        crs = f"+proj=aeqd +lat_0={origin_lat_deg!r} +lon_0={origin_lon_deg!r} +datum=WGS84 +units=m +no_defs"
        self._forward = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
        self._inverse = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(north_m, east_m) of a point."""
        east, north = self._forward.transform(lon_deg, lat_deg)
        return float(north), float(east)

    def to_geodetic(self, north_m: float, east_m: float) -> tuple[float, float]:
        """(lat_deg, lon_deg) of a local point."""
        lon, lat = self._inverse.transform(east_m, north_m)
        return float(lat), float(lon)


@dataclass(frozen=True, slots=True)
class _Heading:
    time_s: float
    heading_rad: float
    yaw_rate_rad_s: float


class StateTracker:
    """Builds :class:`VesselState` values; knows the FC time and how old the position is.

    Parameters
    ----------
    attitude_timeout_s
        ATTITUDE older than this (FC time, at a position report) is not used: the heading falls back
        to GLOBAL_POSITION_INT ``hdg`` with zero yaw rate; without that either, there is no state
        (:attr:`heading_lost`). The app sets it to ``COMP_POS_TMO``.
    """

    def __init__(self, attitude_timeout_s: float = 1.5) -> None:
        self.attitude_timeout_s = attitude_timeout_s
        #: The last position report had no usable heading (stale ATTITUDE and ``hdg`` unknown).
        self.heading_lost = False
        self.frame: LocalFrame | None = None
        self.fc_time_s: float | None = None
        self.position_time_s: float | None = None
        self.latest: VesselState | None = None
        self.last_fix: GlobalPosition | None = None
        self._heading: _Heading | None = None
        #: How many times the FC clock went backwards (an FC reboot); the app pauses guidance on a change.
        self.reboots = 0
        #: Reports ignored because a field was not finite or out of range (NaN/inf yaw, time, position).
        self.invalid = 0

    def set_origin(self, lat_deg: float, lon_deg: float) -> None:
        """Set the mission origin (home); positions are reported relative to it from now on."""
        if self.frame is None or (self.frame.origin_lat_deg, self.frame.origin_lon_deg) != (lat_deg, lon_deg):
            self.frame = LocalFrame(lat_deg, lon_deg)
            self.latest = None

    def _clock(self, time_s: float) -> None:
        if self.fc_time_s is not None and time_s + 1.0 < self.fc_time_s:
            # The FC clock went back by more than a second: it rebooted. Forget what we knew.
            self.position_time_s = None
            self.latest = None
            self._heading = None
            self.reboots += 1
        self.fc_time_s = time_s

    def on_attitude(self, attitude: Attitude) -> None:
        """Take heading and yaw rate from ATTITUDE (ignored and counted if either is not finite)."""
        if not (math.isfinite(attitude.yaw_rad) and math.isfinite(attitude.yaw_rate_rad_s)):
            self.invalid += 1
            return
        self._clock(attitude.time_s)
        self._heading = _Heading(attitude.time_s, attitude.yaw_rad, attitude.yaw_rate_rad_s)

    def on_clock(self, time_s: float) -> None:
        """Any other message that carries the FC time."""
        self._clock(time_s)

    def on_position(self, fix: GlobalPosition) -> VesselState | None:
        """A new state from GLOBAL_POSITION_INT, or ``None`` without an origin or a heading source.

        The heading and yaw rate come from ATTITUDE while it is fresh, else from ``hdg`` (yaw rate 0).
        A fix outside the globe (integer fields, so always finite) is ignored and counted.
        """
        if not (abs(fix.lat_deg) <= 90.0 and abs(fix.lon_deg) <= 180.0):
            self.invalid += 1
            return None
        self._clock(fix.time_s)
        self.last_fix = fix
        if self.frame is None:
            return None
        north, east = self.frame.to_local(fix.lat_deg, fix.lon_deg)
        self.position_time_s = fix.time_s  # the position is fresh even when the heading is not
        attitude = self._heading
        if attitude is not None and fix.time_s - attitude.time_s <= self.attitude_timeout_s:
            heading, yaw_rate = attitude.heading_rad, attitude.yaw_rate_rad_s
        elif fix.heading_rad is not None:
            heading, yaw_rate = fix.heading_rad, 0.0
        else:
            self.heading_lost = True
            return None
        self.heading_lost = False
        heading = math.atan2(math.sin(heading), math.cos(heading))
        state = VesselState(fix.time_s, north, east, fix.velocity_north_m_s, fix.velocity_east_m_s, heading, yaw_rate)
        self.latest = state
        return state

    def position_age_s(self) -> float | None:
        """FC time since the last position report, ``None`` if none yet."""
        if self.fc_time_s is None or self.position_time_s is None:
            return None
        return self.fc_time_s - self.position_time_s
