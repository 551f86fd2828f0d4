"""What the companion may do now: the pure decision from the vehicle's mode and the failsafes.

:func:`decide` maps the situation to a :class:`guidance.Directive`, or ``None`` for "idle: send
nothing" (the flight controller is not asking for companion control):

* FC link lost (no autopilot heartbeat for ``COMP_FC_TMO``) -> ``None``: commands to a flight
  controller that does not answer are pointless; neutral is sent once at the transition.
* disarmed -> ``None``; armed and in a mode the companion does not drive (MANUAL, HOLD...) -> ``None``.
* armed in GUIDED or AUTO: position older than ``COMP_POS_TMO`` (FC time) -> ``STOP`` (neutral, kept
  up every period); ground-station link lost (it was there and went quiet
  for ``COMP_GCS_TMO``) -> ``COMP_GCS_ACTION`` (continue / hold / return); else ``RUN``.
* armed in LOITER -> ``HOLD`` (station keeping); in RTL/SMART_RTL -> ``RETURN`` (both still stop on a
  stale position).

What each mode means follows what the real autopilot does in it (the README's mode table):

* ArduPilot Rover: AUTO runs the mission by the FC's own position check (WP_RADIUS, in plan order) and
  ends it at the last item (MIS_DONE_BEHAVE, HOLD by default), which nearest-first order reaches early:
  so AUTO means :attr:`ModeMeaning.TAKE_OVER`, the companion drives and switches the FC to GUIDED (no
  sequencing there; the companion reports progress). MISSION_CURRENT's mission state is therefore not
  read: outside AUTO ArduPilot reports every mission PAUSED, and the operator pauses with HOLD or
  LOITER. HOLD stops a Rover's motors (the boat drifts):
  the companion lets go too. LOITER holds position: the companion station-keeps.
* PX4: OFFBOARD and AUTO.MISSION drive, AUTO.LOITER holds, AUTO.RTL returns (main/sub mode in
  ``custom_mode``, :func:`mode_meaning`).
* A go-to point (the operator's DO_REPOSITION, accepted by the FC: :mod:`companion.guided_commands`) is flown in the
  mode the FC took for it: GUIDED on ArduPilot (``RUN``, the supervisor flies the point), AUTO.LOITER on
  PX4 (Commander switches to it for a reposition): there ``go_to`` makes the HOLD mode ``RUN`` too.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from guidance import Directive
from params._companion import GCS_LOSS_CONTINUE, GCS_LOSS_HOLD

__all__ = [
    "ARDUPILOT_AUTO",
    "ARDUPILOT_GUIDED",
    "MAV_AUTOPILOT_PX4",
    "ModeMeaning",
    "Situation",
    "decide",
    "mode_meaning",
]

MAV_AUTOPILOT_PX4 = 12


class ModeMeaning(enum.Enum):
    """What a flight-controller mode means for the companion."""

    DRIVE = "drive"  # GUIDED (PX4: OFFBOARD, AUTO.MISSION): the companion flies the mission
    TAKE_OVER = "take over"  # ArduPilot AUTO: drive, and switch the FC to GUIDED (see the module docstring)
    HOLD = "hold"  # station keeping (LOITER)
    RETURN = "return"
    OTHER = "other"  # MANUAL, HOLD and the rest: hands off


#: ArduPilot Rover custom modes: AUTO 10, GUIDED 15, LOITER 5, RTL 11, SMART_RTL 12 (HOLD 4, MANUAL 0...: hands off).
ARDUPILOT_AUTO, ARDUPILOT_GUIDED = 10, 15
_ARDUPILOT_MODES = {ARDUPILOT_AUTO: ModeMeaning.TAKE_OVER, ARDUPILOT_GUIDED: ModeMeaning.DRIVE, 5: ModeMeaning.HOLD}
_ARDUPILOT_MODES |= {11: ModeMeaning.RETURN, 12: ModeMeaning.RETURN}


def mode_meaning(autopilot: int, custom_mode: int) -> ModeMeaning:
    """Map a HEARTBEAT's custom mode to its meaning for the companion."""
    if autopilot == MAV_AUTOPILOT_PX4:
        main_mode = (custom_mode >> 16) & 0xFF
        sub_mode = (custom_mode >> 24) & 0xFF
        if main_mode == 6:  # OFFBOARD
            return ModeMeaning.DRIVE
        if main_mode == 4:  # AUTO
            return {4: ModeMeaning.DRIVE, 3: ModeMeaning.HOLD, 5: ModeMeaning.RETURN}.get(sub_mode, ModeMeaning.OTHER)
        return ModeMeaning.OTHER
    return _ARDUPILOT_MODES.get(custom_mode, ModeMeaning.OTHER)


@dataclass(frozen=True, slots=True)
class Situation:
    """Everything :func:`decide` looks at."""

    fc_link_ok: bool
    armed: bool
    mode: ModeMeaning
    position_fresh: bool
    gcs_link_lost: bool
    gcs_loss_action: int
    go_to: bool = False


def decide(s: Situation) -> Directive | None:
    """The directive for guidance, or ``None`` to stay idle (send nothing)."""
    if not s.fc_link_ok or not s.armed or s.mode is ModeMeaning.OTHER:
        return None
    if not s.position_fresh:
        return Directive.STOP
    if s.mode is ModeMeaning.HOLD and not s.go_to:
        return Directive.HOLD
    if s.mode is ModeMeaning.RETURN:
        return Directive.RETURN
    if s.gcs_link_lost and s.gcs_loss_action != GCS_LOSS_CONTINUE:
        return Directive.HOLD if s.gcs_loss_action == GCS_LOSS_HOLD else Directive.RETURN
    return Directive.RUN
