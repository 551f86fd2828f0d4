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
* PX4 1.14 (main/sub mode in ``custom_mode``, :func:`mode_meaning`): AUTO.MISSION is run by the navigator in
  plan order, each item reached within its acceptance radius (``mission_block.cpp``), and after the plan's
  last item it is ``Mission finished, loitering.`` (``Mission::set_mission_items``): nearest-first order gets
  there early, as on ArduPilot. So AUTO.MISSION is :attr:`ModeMeaning.TAKE_OVER` too: the companion drives,
  streams a position setpoint (SET_POSITION_TARGET_GLOBAL_INT, the boat's own position, every control
  period) and switches the FC to OFFBOARD, which PX4 grants only with that stream fresh and keeps only while
  it stays younger than ``COM_OF_LOSS_T`` (1 s; ``offboardCheck.cpp``). If the companion dies the stream
  stops and PX4 itself leaves OFFBOARD for ``COM_OBL_RC_ACT``: with 7 (Disarm) every output, the
  DO_SET_ACTUATOR thrusters too, goes to its disarmed value (an FC-side stop within ``COM_OF_LOSS_T``);
  with the default 0 (Position mode, without RC: Hold) the actuator-set thrust stays on
  (``FunctionActuatorSet`` holds it in every mode). So with OUT_PROFILE 2 the companion reads
  ``COM_OBL_RC_ACT`` (PARAM_REQUEST_READ after each connect and FC reboot, and from any PARAM_VALUE of it
  passing by) and drives only with 7, unless ``OUT_NOSTOP_OK 1`` accepts the held thrust
  (``CompanionCore.fc_stop_ok``); otherwise no OFFBOARD, outputs neutral, said once. OFFBOARD is
  :attr:`ModeMeaning.DRIVE` (progress is reported with MISSION_SET_CURRENT, which PX4 takes outside
  AUTO.MISSION too). AUTO.LOITER ("Hold") on a PX4 rover stops at the loiter point (the rover
  controller's STOPPING): the companion lets go, as in
  ArduPilot's HOLD. AUTO.RTL returns.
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
    "PX4_OFFBOARD",
    "ModeMeaning",
    "Situation",
    "decide",
    "mode_meaning",
]

MAV_AUTOPILOT_PX4 = 12


class ModeMeaning(enum.Enum):
    """What a flight-controller mode means for the companion."""

    DRIVE = "drive"  # GUIDED (PX4: OFFBOARD): the companion flies the mission
    TAKE_OVER = "take over"  # AUTO (PX4 AUTO.MISSION): drive, and switch the FC to GUIDED (PX4: OFFBOARD)
    HOLD = "hold"  # station keeping (LOITER)
    RETURN = "return"
    GO_TO_ONLY = "go-to only"  # PX4 AUTO.LOITER ("Hold"): hands off, unless the FC took it for a go-to
    OTHER = "other"  # MANUAL, HOLD and the rest: hands off


#: PX4 OFFBOARD as (main mode, sub mode).
PX4_OFFBOARD = (6, 0)
#: ArduPilot Rover custom modes: AUTO 10, GUIDED 15, LOITER 5, RTL 11, SMART_RTL 12 (HOLD 4, MANUAL 0...: hands off).
ARDUPILOT_AUTO, ARDUPILOT_GUIDED = 10, 15
_ARDUPILOT_MODES = {ARDUPILOT_AUTO: ModeMeaning.TAKE_OVER, ARDUPILOT_GUIDED: ModeMeaning.DRIVE, 5: ModeMeaning.HOLD}
_ARDUPILOT_MODES |= {11: ModeMeaning.RETURN, 12: ModeMeaning.RETURN}


def mode_meaning(autopilot: int, custom_mode: int) -> ModeMeaning:
    """Map a HEARTBEAT's custom mode to its meaning for the companion."""
    if autopilot == MAV_AUTOPILOT_PX4:
        main_mode = (custom_mode >> 16) & 0xFF
        sub_mode = (custom_mode >> 24) & 0xFF
        if main_mode == PX4_OFFBOARD[0]:
            return ModeMeaning.DRIVE
        if main_mode == 4:  # AUTO: .MISSION 4 taken over, .RTL 5 returns, .LOITER 3 ("Hold"), the rest: hands off
            meanings = {4: ModeMeaning.TAKE_OVER, 5: ModeMeaning.RETURN, 3: ModeMeaning.GO_TO_ONLY}
            return meanings.get(sub_mode, ModeMeaning.OTHER)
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
    hands_off = s.mode is ModeMeaning.OTHER or (s.mode is ModeMeaning.GO_TO_ONLY and not s.go_to)
    if not s.fc_link_ok or not s.armed or hands_off:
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
