"""The one table of every tunable in the project.

Each group's declarations live beside the typed values built from them (``_guidance.py``,
``_companion.py``, ``_sim.py``, ``_autopilot.py``); this module joins them into the single table that
the README, ``python -m params``, the PARAM protocol and ``.parm`` files all read. A name declared
twice anywhere is an error at import time.
"""

from __future__ import annotations

from params._autopilot import AUTOPILOT_SPECS, PX4_SPECS
from params._companion import COMPANION_RULES, COMPANION_SPECS
from params._guidance import GUIDANCE_SPECS
from params._sim import SIM_SPECS
from params.spec import ParamError, ParamRule, ParamSpec

__all__ = [
    "AUTOPILOT_SPECS",
    "COMPANION_SPECS",
    "FOREIGN_NAMED_SPECS",
    "GUIDANCE_SPECS",
    "PARAMS",
    "PX4_SPECS",
    "RULES",
    "SIM_SPECS",
    "by_name",
]

#: Every parameter of the project, the simulated autopilot's included: its ArduPilot Rover table
#: (default flavour) and its PX4 table (``nsb-sim --autopilot px4``) keep the real firmware's names.
PARAMS: tuple[ParamSpec, ...] = GUIDANCE_SPECS + COMPANION_SPECS + SIM_SPECS + AUTOPILOT_SPECS + PX4_SPECS

#: Conditions between parameters, checked by every :class:`params.ParamValues` that holds their names.
RULES: tuple[ParamRule, ...] = COMPANION_RULES

#: The tables that keep a flight controller's own names instead of the project's group prefixes.
FOREIGN_NAMED_SPECS: tuple[ParamSpec, ...] = AUTOPILOT_SPECS + PX4_SPECS


def _index(specs: tuple[ParamSpec, ...]) -> dict[str, ParamSpec]:
    table: dict[str, ParamSpec] = {}
    for spec in specs:
        if spec.name in table:
            msg = f"{spec.name}: declared twice in the parameter table"
            raise ParamError(msg)
        table[spec.name] = spec
    return table


_BY_NAME = _index(PARAMS)


def by_name(name: str) -> ParamSpec:
    """The declaration of ``name`` (``KeyError`` if undeclared)."""
    return _BY_NAME[name]
