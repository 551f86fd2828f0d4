"""The simulated autopilot's mode numbers: ArduPilot Rover's, and PX4's (main, sub) pairs mapped onto them.

Shared by the autopilot (:mod:`mavlink_sim.autopilot`), its command dispatch (:mod:`mavlink_sim.commands`) and
its telemetry (:mod:`mavlink_sim.telemetry`).
"""

from __future__ import annotations

__all__ = ["ARDUPILOT_MODES", "COMPANION_MODES", "PX4_ENCODE", "PX4_MODES", "Mode"]


class Mode:
    """Rover mode numbers (used internally for both flavours)."""

    MANUAL = 0
    ACRO = 1
    STEERING = 3
    HOLD = 4
    LOITER = 5
    AUTO = 10
    RTL = 11
    SMART_RTL = 12
    GUIDED = 15
    INITIALISING = 16


ARDUPILOT_MODES: dict[int, str] = {
    Mode.MANUAL: "MANUAL",
    Mode.ACRO: "ACRO",
    Mode.STEERING: "STEERING",
    Mode.HOLD: "HOLD",
    Mode.LOITER: "LOITER",
    Mode.AUTO: "AUTO",
    Mode.RTL: "RTL",
    Mode.SMART_RTL: "SMART_RTL",
    Mode.GUIDED: "GUIDED",
}

#: PX4 (main mode, sub mode) -> Rover-equivalent mode.
PX4_MODES: dict[tuple[int, int], int] = {
    (1, 0): Mode.MANUAL,
    (5, 0): Mode.ACRO,
    (4, 3): Mode.HOLD,
    (4, 4): Mode.AUTO,
    (4, 5): Mode.RTL,
    (6, 0): Mode.GUIDED,
}
#: Rover-equivalent mode -> PX4 (main mode, sub mode).
PX4_ENCODE: dict[int, tuple[int, int]] = {mode: pair for pair, mode in PX4_MODES.items()}
#: Modes in which a companion computer drives the outputs (the lockstep clock then waits for its answer).
COMPANION_MODES = frozenset({Mode.AUTO, Mode.GUIDED, Mode.HOLD, Mode.LOITER, Mode.RTL, Mode.SMART_RTL})
