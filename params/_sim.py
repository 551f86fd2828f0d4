"""The simulator's own parameters (``SIM_``): clock, noise switches, contact handling.

Owned by :mod:`mavlink_sim`. The physical constants of a hull are in :mod:`params.vessels`.
"""

from __future__ import annotations

from params.spec import ParamSpec

__all__ = ["SIM_SPECS"]

SIM_SPECS: tuple[ParamSpec, ...] = (ParamSpec("SIM_PHYS_DT", 0.01, 0.001, 0.1, "s", "Physics integration step"),)
