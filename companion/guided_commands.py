"""QGroundControl's "Go to location" and "Change speed": commands to the flight controller the companion follows.

What QGroundControl sends (``APMFirmwarePlugin::guidedModeGotoLocation``, ``PX4FirmwarePlugin::
guidedModeGotoLocation``, ``APMFirmwarePlugin::guidedModeChangeGroundSpeedMetersSecond``): a COMMAND_INT
``MAV_CMD_DO_REPOSITION`` (frame GLOBAL, param1 -1 = default speed, param2 ``MAV_DO_REPOSITION_FLAGS_CHANGE_MODE``,
x/y the point in degE7, z the vehicle's AMSL altitude; PX4 without the COMMAND_INT capability: the same as
COMMAND_LONG) and a COMMAND_LONG ``MAV_CMD_DO_CHANGE_SPEED`` (param1 1 = ground speed, param2 m/s), both to
the vehicle's *default component*, the autopilot (component 1), never to component 191.

What the flight controller does with them decides what they mean. ArduPilot Rover
(``GCS_MAVLINK_Rover::handle_command_int_do_reposition``) refuses a reposition outside GUIDED unless the
change-mode flag is set (DENIED), refuses x = y = 0 and a frame without an altitude frame (DENIED), then
switches to GUIDED and takes the point as its guided destination; PX4 (``Commander::handle_command``)
answers UNSUPPORTED without the change-mode flag and otherwise switches to AUTO.LOITER, whose navigator flies
the point. DO_CHANGE_SPEED on Rover (``handle_command_int_packet``): speed type 2/3 (climb, descent) DENIED,
a negative speed FAILED (``Mode::set_desired_speed``), anything else ACCEPTED, NaN included. (Rover's own
desired speed goes back to its default at the next mode change; the companion keeps the operator's speed
for the rest of the mission, through its own GUIDED take-over after Start Mission, until a plan with other
targets or a -2.)

So the companion routes the command to its FC untouched and adopts it only when its own FC answers
ACCEPTED to the station that sent it (:class:`FollowedCommands`): it never acts on a message meant for
another system, never answers for the autopilot, and never flies to a point its FC refused (or flies one
while the FC sits in a mode it did not take for it). Then the companion flies there itself, with the NSB
avoidance and the route layer, and keeps station there (:func:`guidance.goto_point`) until the FC leaves
the mode it took for the point: QGroundControl's *Start Mission* (MISSION_START -> AUTO, which the companion
takes back to GUIDED and the mission goes on), or any other mode. A speed the FC accepted is checked again
here (:func:`check_speed`: finite, within ``NSB_VMAX``'s range): Rover accepts NaN, the NSB saturation must
not. A DO_CHANGE_SPEED addressed to component 191 itself is answered here with the same checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion import codec

__all__ = [
    "FOLLOWED",
    "FollowedCommands",
    "Pending",
    "SpeedAnswer",
    "check_speed",
    "reposition_point",
]

MAV_CMD_DO_REPOSITION = 192
#: The commands to the FC whose ACCEPTED answer the companion adopts.
FOLLOWED = frozenset({MAV_CMD_DO_REPOSITION, codec.MAV_CMD_DO_CHANGE_SPEED})
#: COMMAND_INT frames whose x/y are degE7 (GLOBAL, GLOBAL_RELATIVE_ALT, their _INT forms, TERRAIN_ALT and _INT).
_GLOBAL_COMMAND_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
#: How long a sent command waits for its FC's answer (the ground station retries with a new one).
_ANSWER_WAIT_S = 5.0
#: At most this many commands wait at once (one per station and command; a few stations is the real case).
_MAX_PENDING = 64


@dataclass(frozen=True, slots=True)
class Pending:
    """A command a ground station sent to the FC through the companion, waiting for the FC's answer."""

    command: codec.Command
    source: tuple[int, int]
    sent_s: float


class FollowedCommands:
    """The followed commands in flight to the FC, by sender and command (sans-I/O: time is an argument)."""

    def __init__(self) -> None:
        self._pending: dict[tuple[int, int, int], Pending] = {}

    def sent(self, source: tuple[int, int], command: codec.Command, now_s: float) -> None:
        """A ground station at ``source`` (system, component) sent ``command`` to our FC (a retry replaces it)."""
        if command.command not in FOLLOWED:
            return
        if len(self._pending) >= _MAX_PENDING:  # a flood of stations: the oldest waits are dropped
            for key in sorted(self._pending, key=lambda k: self._pending[k].sent_s)[: _MAX_PENDING // 2]:
                del self._pending[key]
        self._pending[(*source, command.command)] = Pending(command, source, now_s)

    def answered(self, target: tuple[int, int], ack: codec.CommandAck, now_s: float) -> Pending | None:
        """The FC's COMMAND_ACK to ``target``: the command it accepted, or None (refused, or not one of ours).

        IN_PROGRESS keeps waiting; any other result ends the wait. Commands older than the wait are dropped.
        """
        for key in [k for k, p in self._pending.items() if now_s - p.sent_s > _ANSWER_WAIT_S]:
            del self._pending[key]
        key = (*target, ack.command)
        pending = self._pending.get(key)
        if pending is None or ack.result == codec.MAV_RESULT_IN_PROGRESS:
            return None
        del self._pending[key]
        return pending if ack.result == codec.MAV_RESULT_ACCEPTED else None


def reposition_point(command: codec.Command) -> tuple[float, float] | None:
    """The (lat, lon) of an accepted DO_REPOSITION, or None if it holds no usable position."""
    x, y = command.params[4], command.params[5]
    if command.is_int:
        if command.frame not in _GLOBAL_COMMAND_FRAMES:
            return None
        lat, lon = x * 1e-7, y * 1e-7
    else:
        lat, lon = x, y
    if not (math.isfinite(lat) and math.isfinite(lon)) or abs(lat) > 90.0 or abs(lon) > 180.0:
        return None
    if lat == 0.0 and lon == 0.0:
        return None
    return lat, lon


@dataclass(frozen=True, slots=True)
class SpeedAnswer:
    """A DO_CHANGE_SPEED checked: its MAV_RESULT, whether it changes the speed, to what (None: ``NSB_VMAX``)."""

    result: int
    changes: bool = False
    speed_m_s: float | None = None
    reason: str = ""


def check_speed(speed_type: float, speed_m_s: float, minimum: float, maximum: float) -> SpeedAnswer:
    """DO_CHANGE_SPEED's param1 (type) and param2 (m/s) against the NSB saturation's range.

    Type 0 (airspeed, the same as ground speed on water) and 1 (ground speed) only; -1 "no change" and -2
    "vehicle default" as the MAVLink definition has them; a NaN, infinite, or out-of-range speed is DENIED
    (the MAVLink command protocol: supported, invalid parameters).
    """
    if speed_type not in (0.0, 1.0):
        return SpeedAnswer(codec.MAV_RESULT_DENIED, reason=f"speed type {speed_type:g}")
    if speed_m_s == -1.0:
        return SpeedAnswer(codec.MAV_RESULT_ACCEPTED)
    if speed_m_s == -2.0:
        return SpeedAnswer(codec.MAV_RESULT_ACCEPTED, changes=True)
    if not (math.isfinite(speed_m_s) and minimum <= speed_m_s <= maximum):
        return SpeedAnswer(codec.MAV_RESULT_DENIED, reason=f"{speed_m_s:g} m/s not in {minimum:g}..{maximum:g}")
    return SpeedAnswer(codec.MAV_RESULT_ACCEPTED, changes=True, speed_m_s=float(speed_m_s))
