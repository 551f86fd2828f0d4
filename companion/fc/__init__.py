"""Flight-controller-side files shipped with the companion (copied to the FC, not run by the companion).

:data:`WATCHDOG_SCRIPT` is ``nsb_watchdog.lua``, the ArduPilot Rover Lua script that neutralises the
thrusters when the companion's heartbeat stops (copy it to the SD card's ``APM/scripts``, SCR_ENABLE 1).
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["WATCHDOG_SCRIPT"]

#: The installed watchdog script.
WATCHDOG_SCRIPT = Path(__file__).resolve().parent / "nsb_watchdog.lua"
