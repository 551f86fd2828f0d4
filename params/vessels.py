"""Vessel profiles: the physical constants of a hull, by name.

The QBoat-I (OceanScience, the seed paper's boat: 2.13 m, 0.71 m, 48 kg, two bidirectional thrusters
and a rudder) is the default. Values other than length, beam and mass are engineering estimates; see
the project's vessel notes. The simulator extends this table with what its physics needs.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["DEFAULT_VESSEL", "VESSELS", "VesselProfile", "vessel"]


@dataclass(frozen=True, slots=True)
class VesselProfile:
    """Physical constants of one hull (SI units, body axes at the centre of gravity)."""

    name: str
    length_m: float
    beam_m: float
    mass_kg: float
    thruster_spacing_m: float  # distance between the two thrusters, b
    thrust_forward_max_n: float  # one thruster, full forward
    thrust_reverse_max_n: float  # one thruster, full reverse (magnitude)
    rudder_max_rad: float


QBOAT_I = VesselProfile(
    name="qboat_i",
    length_m=2.13,
    beam_m=0.71,
    mass_kg=48.0,
    thruster_spacing_m=0.40,
    thrust_forward_max_n=10.0,
    thrust_reverse_max_n=5.0,
    rudder_max_rad=0.6108652381980153,  # 35 deg
)

VESSELS: dict[str, VesselProfile] = {QBOAT_I.name: QBOAT_I}
DEFAULT_VESSEL = QBOAT_I.name


def vessel(name: str) -> VesselProfile:
    """The profile called ``name``; ``KeyError`` naming the known profiles otherwise."""
    try:
        return VESSELS[name]
    except KeyError:
        msg = f"unknown vessel profile {name!r}; known: {', '.join(sorted(VESSELS))}"
        raise KeyError(msg) from None
