"""Local tangent-plane coordinates (north/east metres from an origin) <-> WGS 84 latitude/longitude.

Uses pyproj's azimuthal equidistant projection centred on the origin: distances and bearings from the
origin are exact geodesics, and over a lake-sized area (a few hundred metres) it agrees with a local NED
tangent plane to well below a millimetre.
"""

from __future__ import annotations

from typing import Any

from pyproj import CRS, Transformer

__all__ = ["LocalFrame"]


class LocalFrame:
    """North/east metres from a geodetic origin.

    Parameters
    ----------
    origin_lat_deg, origin_lon_deg : float
        The origin (WGS 84).
    """

    def __init__(self, origin_lat_deg: float, origin_lon_deg: float) -> None:
        self.origin_lat_deg = origin_lat_deg
        self.origin_lon_deg = origin_lon_deg
        local = CRS.from_proj4(
            f"+proj=aeqd +lat_0={origin_lat_deg!r} +lon_0={origin_lon_deg!r} +x_0=0 +y_0=0 +datum=WGS84 +units=m"
        )
        geodetic = CRS.from_epsg(4326)
        self._forward: Any = Transformer.from_crs(geodetic, local, always_xy=True)
        self._inverse: Any = Transformer.from_crs(local, geodetic, always_xy=True)

    def to_geodetic(self, north_m: float, east_m: float) -> tuple[float, float]:
        """``(lat_deg, lon_deg)`` of a local point."""
        lon, lat = self._inverse.transform(east_m, north_m)
        return float(lat), float(lon)

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """``(north_m, east_m)`` of a geodetic point."""
        east, north = self._forward.transform(lon_deg, lat_deg)
        return float(north), float(east)
