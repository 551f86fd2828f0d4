"""PX4's OFFBOARD mode as its commander keeps it alive and ends it: the proof-of-life signal and its loss.

Pure state, no I/O (times are arguments), read from PX4 1.14's sources:

* ``mavlink_receiver.cpp`` (``handle_message_set_position_target_local_ned`` / ``_global_int``): every
  SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT addressed to the vehicle publishes ``offboard_control_mode``
  with ``position`` / ``velocity`` / ``acceleration`` set for the fields its ``type_mask`` does not ignore,
  stamped now. That stamp is the proof of life; the setpoint itself is only used in OFFBOARD.
* ``health_and_arming_checks/checks/offboardCheck.cpp``: the offboard signal is there while the last
  ``offboard_control_mode`` is younger than ``COM_OF_LOSS_T`` (1 s by default) and has one of its flags set;
  otherwise ``offboard_control_signal_lost``. Entering OFFBOARD needs the signal (``mode_req_offboard_signal``:
  ``Commander`` answers the mode change TEMPORARILY_REJECTED otherwise).
* ``failsafe/failsafe.cpp`` (``checkModeFallback``, ``fromOffboardLossActParam``): in OFFBOARD a lost signal
  is a mode fallback to ``COM_OBL_RC_ACT``: 0 Position, 1 Altitude, 2 Manual (stick modes: without RC they
  cannot run and fall through to Hold, ``FailsafeBase::getSelectedAction``), 3 Return, 4 Land, 5 Hold,
  6 Terminate, 7 Disarm. The fallback allows user takeover (``UserTakeoverAllowed::Always``), so
  ``COM_FAIL_ACT_T``'s delayed Hold does not apply (``checkFailsafe`` arms the delay only for ``Auto``), and it
  never applies to Disarm or Terminate. ``notifyUser`` says ``Failsafe activated``.

What the thrusters then do is the output stage's business (:mod:`mavlink_sim.outputs`): an actuator-set output
(``FunctionActuatorSet``) holds its value in every mode, so only Disarm (and Terminate) stops them; Hold, Return
and Land change the mode shown and leave a DO_SET_ACTUATOR thrust running. The simulator has no Land mode of a
rover: Land is shown as Hold, with the same outputs (held). Terminate is modelled as Disarm (the outputs go to
their disarmed values; PX4 sends ``PWM_MAIN_FAILn``, which is the disarmed value unless configured).
"""

from __future__ import annotations

import math
from enum import Enum

__all__ = ["LossAction", "Offboard", "loss_action", "setpoint_has_control"]

#: POSITION_TARGET_TYPEMASK: X/Y/Z, VX/VY/VZ and AX/AY/AZ ignore bits.
_POSITION_BITS, _VELOCITY_BITS, _ACCELERATION_BITS = 0b111, 0b111000, 0b111000000


class LossAction(Enum):
    """What PX4 does when the offboard signal is lost in OFFBOARD (simulator's modes)."""

    HOLD = "hold"
    RETURN = "return"
    DISARM = "disarm"


def loss_action(com_obl_rc_act: int) -> LossAction:
    """``COM_OBL_RC_ACT`` as the failsafe resolves it on a vehicle without RC."""
    if com_obl_rc_act == 3:
        return LossAction.RETURN
    if com_obl_rc_act in (6, 7):
        return LossAction.DISARM
    return LossAction.HOLD  # 0-2 stick modes cannot run without RC and fall to Hold; 4 Land, 5 Hold


def setpoint_has_control(type_mask: int) -> bool:
    """Whether a position target's ``type_mask`` leaves position, velocity or acceleration in use."""
    return any(type_mask & bits != bits for bits in (_POSITION_BITS, _VELOCITY_BITS, _ACCELERATION_BITS))


class Offboard:
    """The offboard proof of life of one PX4 autopilot."""

    def __init__(self) -> None:
        self.last_s = -math.inf
        self.lost_reported = False

    def on_setpoint(self, now_s: float) -> None:
        """A setpoint with a control flag arrived (``offboard_control_mode`` published)."""
        self.last_s = now_s
        self.lost_reported = False

    def signal_ok(self, now_s: float, timeout_s: float) -> bool:
        """``offboardCheck``: the last proof of life is younger than ``COM_OF_LOSS_T``."""
        return now_s < self.last_s + timeout_s
