"""The mission's progress as the autopilot runs it: its own position check, not anybody's reports.

:class:`Sequencer` is ArduPilot's ``AP_Mission`` state machine with Rover's ``ModeAuto`` verify rules, sans
I/O (time and the fused position are arguments):

* State STOPPED / RUNNING / COMPLETE (``AP_Mission::mission_state``). Entering AUTO starts or resumes it
  (``start_or_resume`` with MIS_RESTART 0: a COMPLETE mission starts again from the first item, a stopped
  one resumes at its current item); leaving AUTO stops it (``ModeAuto::_exit``). Outside AUTO nothing
  advances: in GUIDED the current item stays as set.
* While RUNNING (``AP_Mission::update`` -> ``ModeAuto::verify_command``), the current navigation item is
  reached when the vehicle is within ``WP_RADIUS`` of it or has passed the line through it square to the
  leg from the previous destination (``AR_WPNav``: ``past_interval_finish_line``); the item's own
  acceptance radius (param2) is not used by Rover. NAV_WAYPOINT with a hold time (p1 s) and
  NAV_LOITER_TIME complete that long after arrival; NAV_LOITER_UNLIM never completes; NAV_RETURN_TO_LAUNCH
  completes at home; NAV_DELAY after p1 s; NAV_GUIDED_ENABLE p1 > 0 near its location (else never).
  Each completed item is announced with MISSION_ITEM_REACHED and ``Reached waypoint #n``
  (``ModeAuto::verify_command_callback`` / ``verify_nav_wp``). Do-items between navigation items run as
  they are passed (DO_JUMP with its repeat count, ``AP_Mission::get_next_cmd``; DO_CHANGE_SPEED).
* MISSION_ITEM_REACHED from other components is not acted on (ArduPilot has no handler for it).
* When no navigation item is left the mission is COMPLETE (``AP_Mission::complete``): ``Mission Complete``
  and MIS_DONE_BEHAVE (``ModeAuto::exit_mission``: 0 HOLD and 1 LOITER stay in AUTO, stopped; 2 ACRO and 3
  MANUAL change mode); the current item stays on the last navigation item.
* Set-current (``AP_Mission::set_current_cmd``): seq 0 means 1; seq beyond the list (or a list of home
  only) fails; a COMPLETE mission is reset (jump counters) and becomes STOPPED at the new item; a RUNNING
  one goes on from the new item.

PX4 flavour (``home_at_zero`` False), as PX4 1.14's navigator (``src/modules/navigator/mission.cpp``,
``mission_block.cpp``) runs AUTO.MISSION:

* An item is reached within its acceptance radius (param2, else ``NAV_ACC_RAD``;
  ``MissionBlock::is_mission_item_reached``), no passed-line check; then ``Mission::advance_mission`` moves to
  the next item. Reports from other components are not acted on.
* After the last item (``Mission::set_mission_items``, no item left): ``Mission finished, loitering.``
  (a rover is not "landed" while armed), ``mission_result.finished``, and a loiter setpoint where the
  vehicle is: it **stays in AUTO.MISSION** (PX4 has no MIS_DONE_BEHAVE; the commander does not change mode on
  a finished mission). MISSION_CURRENT stays on the last item (``send_mission_current`` never sends a seq
  beyond the list). Entering AUTO.MISSION again does not restart a finished mission.
* MISSION_ITEM_REACHED for each reached item (``Mission::set_mission_item_reached``), no text.
* Set-current (``Mission::set_current_mission_index``): any existing item; in AUTO.MISSION the mission runs
  from it at once (``set_mission_items``: ``Executing Mission`` after a finished one), outside it the item is
  stored for the next start.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from mavlink_sim.codec import MissionItem

__all__ = ["COMPLETE", "RUNNING", "STOPPED", "Sequencer", "SequencerEvents"]

STOPPED, RUNNING, COMPLETE = 0, 1, 2

_NAV_LAST = 95  # MAV_CMD_NAV_LAST: ids below are navigation commands (AP_Mission::is_nav_cmd)
_WAYPOINT, _LOITER_UNLIM, _LOITER_TURNS, _LOITER_TIME, _RTL = 16, 17, 18, 19, 20
_GUIDED_ENABLE, _DELAY = 92, 93
_DO_JUMP, _DO_CHANGE_SPEED = 177, 178

ToLocal = Callable[[float, float], tuple[float, float]]


@dataclass(slots=True)
class SequencerEvents:
    """What one :meth:`Sequencer.update` produced, for the autopilot to send and apply."""

    reached: list[int]
    texts: list[tuple[int, str]]  # (severity, text)
    completed: bool = False
    speed_m_s: float | None = None


class Sequencer:
    """The mission's current item and state, advanced by the vehicle's own position.

    Parameters
    ----------
    home_at_zero
        ArduPilot flavour: seq 0 is home, the first item is 1.
    to_local
        (lat_deg, lon_deg) -> (north_m, east_m) in the simulator's frame.
    """

    def __init__(self, home_at_zero: bool, to_local: ToLocal) -> None:
        self._home_at_zero = home_at_zero
        self._to_local = to_local
        self._items: tuple[MissionItem, ...] = ()
        self.state = STOPPED
        self.current_seq = self.first_seq
        self._nav_loaded = False
        self._origin: tuple[float, float] | None = None
        self._arrived_s: float | None = None
        self._started_s = 0.0
        self._jumps: dict[int, int] = {}
        self.dirty = True  # MISSION_CURRENT must be sent now

    @property
    def first_seq(self) -> int:
        """The first item that can run (1 with home at seq 0)."""
        return 1 if self._home_at_zero else 0

    @property
    def total(self) -> int:
        """Number of items excluding a home at seq 0."""
        count = len(self._items)
        return max(0, count - 1) if self._home_at_zero else count

    @property
    def has_mission(self) -> bool:
        """Whether there is at least one item to run (``AP_Mission::present``)."""
        return self.total > 0

    def load(self, items: tuple[MissionItem, ...]) -> None:
        """A new mission was stored: back to its first item, stopped unless it was running."""
        self._items = items
        self.current_seq = self.first_seq
        self._nav_loaded = False
        self._jumps.clear()
        self._arrived_s = None
        if not self.has_mission or self.state == COMPLETE:
            self.state = STOPPED
        self.dirty = True

    # --- commands ----------------------------------------------------------------------------

    def start_or_resume(self, now_s: float, position_ne: tuple[float, float]) -> bool:
        """Entering AUTO (MIS_RESTART 0): resume, or start over after a completed mission."""
        if not self.has_mission:
            return False
        if self.state == COMPLETE and not self._home_at_zero:
            return True  # PX4: Mission::on_activation finds no item left; still finished, loitering
        if self.state == COMPLETE:
            self.current_seq = self.first_seq
            self._jumps.clear()
            self._nav_loaded = False
        self.state = RUNNING
        self._origin = position_ne
        self._restart_nav(now_s)
        self.dirty = True
        return True

    def stop(self) -> None:
        """Leaving AUTO: the mission stops where it is."""
        if self.state == RUNNING:
            self.state = STOPPED
            self._nav_loaded = False
            self.dirty = True

    def set_current(
        self,
        seq: int,
        now_s: float,
        position_ne: tuple[float, float],
        reset: bool = False,
        *,
        in_auto: bool = False,
        texts: list[tuple[int, str]] | None = None,
    ) -> bool:
        """``AP_Mission::set_current_cmd`` (PX4: ``Mission::set_current_mission_index``).

        ``False`` (nothing changes) if ``seq`` does not exist. ``in_auto``: the vehicle is in AUTO (PX4 then
        runs a finished mission again from ``seq`` and says so in ``texts``).
        """
        count = len(self._items)
        if seq < 0 or seq >= count or (self._home_at_zero and count == 1):
            return False
        if not self._home_at_zero:
            return self._px4_set_current(seq, now_s, position_ne, in_auto, texts)
        if reset or seq == 0 or self.state == COMPLETE:
            self._jumps.clear()
        if self._home_at_zero and seq == 0:
            seq = 1
        found = self._next_nav(seq, execute=False)
        if found is None:
            return False
        self.current_seq = found
        self._nav_loaded = False
        if self.state != RUNNING:
            self.state = STOPPED
        else:
            self._origin = position_ne
            self._restart_nav(now_s)
        self.dirty = True
        return True

    def _px4_set_current(
        self,
        seq: int,
        now_s: float,
        position_ne: tuple[float, float],
        in_auto: bool,
        texts: list[tuple[int, str]] | None,
    ) -> bool:
        found = self._next_nav(seq, execute=False)
        if found is None:
            return False
        was_complete = self.state == COMPLETE
        self.current_seq = found
        self._nav_loaded = False
        self.dirty = True
        if in_auto:
            if was_complete and texts is not None:
                texts.append((6, "Executing Mission"))
            self.state = RUNNING
            self._origin = position_ne
            self._restart_nav(now_s)
        else:
            self.state = STOPPED
        return True

    # --- running ------------------------------------------------------------------------------

    def update(self, now_s: float, position_ne: tuple[float, float], radius_m: float) -> SequencerEvents:
        """One ``AP_Mission::update`` in AUTO: verify the current item, advance or complete."""
        events = SequencerEvents([], [])
        if self.state != RUNNING:
            return events
        for _ in range(len(self._items) + 1):  # bounded: each pass completes one item
            if not self._nav_loaded:
                self._restart_nav(now_s)
            item = self._items[self.current_seq]
            if not self._verify(item, now_s, position_ne, radius_m, events):
                return events
            events.reached.append(item.seq)
            destination = self._destination(item)
            self._origin = destination if destination is not None else position_ne
            found = self._next_nav(item.seq + 1, execute=True, events=events)
            if found is None:
                self.state = COMPLETE
                self.dirty = True
                events.completed = True
                if self._home_at_zero:
                    events.texts.append((5, "Mission Complete"))
                else:  # PX4 Mission::set_mission_items (mavlink_log_info)
                    events.texts.append((6, "Mission finished, loitering."))
                return events
            self.current_seq = found
            self._nav_loaded = False
            self.dirty = True
        return events

    def _restart_nav(self, now_s: float) -> None:
        self._nav_loaded = True
        self._arrived_s = None
        self._started_s = now_s

    def _verify(  # noqa: PLR0911 - one rule per navigation command, as verify_command's switch
        self,
        item: MissionItem,
        now_s: float,
        position_ne: tuple[float, float],
        radius_m: float,
        events: SequencerEvents,
    ) -> bool:
        command = item.command
        if command == _DELAY:
            return now_s - self._started_s > max(0.0, item.param1)
        if command == _GUIDED_ENABLE:
            if item.param1 <= 0.0:
                return True
            if item.x == 0 and item.y == 0:
                return False
        destination = self._destination(item)
        if destination is None:
            return True  # not a command the vehicle can run: skipped, as verify_command's default
        if self._arrived_s is None:
            if not self._arrived(destination, position_ne, radius_m, item):
                return False
            self._arrived_s = now_s
            hold_s = max(0.0, item.param1) if command in (_WAYPOINT, _LOITER_TIME) else 0.0
            if command in (_WAYPOINT, _LOITER_TIME, _LOITER_UNLIM) and self._home_at_zero:  # PX4: no text
                text = f"Reached waypoint #{item.seq}"
                if hold_s > 0.0:
                    text += f". Loiter for {int(hold_s)} seconds"
                events.texts.append((6, text))
        if command == _LOITER_UNLIM:
            return False
        if command in (_WAYPOINT, _LOITER_TIME):
            return math.floor(now_s - self._arrived_s) >= int(max(0.0, item.param1))
        return True

    def _arrived(
        self, destination: tuple[float, float], position_ne: tuple[float, float], radius_m: float, item: MissionItem
    ) -> bool:
        north, east = position_ne
        d_north, d_east = north - destination[0], east - destination[1]
        if not self._home_at_zero:  # PX4: the item's acceptance radius, else NAV_ACC_RAD; no passed-line check
            radius = item.param2 if item.command == _WAYPOINT and item.param2 > 0.0 else radius_m
            return math.hypot(d_north, d_east) <= radius
        if math.hypot(d_north, d_east) <= radius_m:
            return True
        origin = self._origin
        if origin is None:
            return False
        leg_north, leg_east = destination[0] - origin[0], destination[1] - origin[1]
        if leg_north == 0.0 and leg_east == 0.0:
            return False
        return d_north * leg_north + d_east * leg_east >= 0.0  # past the finish line through the destination

    def destination_ne(self) -> tuple[float, float] | None:
        """Where the current item leads (north, east), or None (no mission, or not a navigation item)."""
        if not self._items or not 0 <= self.current_seq < len(self._items):
            return None
        return self._destination(self._items[self.current_seq])

    def _destination(self, item: MissionItem) -> tuple[float, float] | None:
        command = item.command
        if command == _RTL:
            home = self._items[0] if self._home_at_zero and self._items else None
            return self._to_local(home.x * 1e-7, home.y * 1e-7) if home is not None else None
        if command in (_WAYPOINT, _LOITER_UNLIM, _LOITER_TURNS, _LOITER_TIME, _GUIDED_ENABLE):
            return self._to_local(item.x * 1e-7, item.y * 1e-7)
        return None

    def _next_nav(self, seq: int, *, execute: bool, events: SequencerEvents | None = None) -> int | None:
        """The next navigation item from ``seq`` on, following DO_JUMPs; ``None`` at the end."""
        items = self._items
        for _ in range(4 * len(items) + 4):  # bounded: jumps with a repeat count end, -1 is walked a few times
            if seq >= len(items):
                return None
            item = items[seq]
            if item.command < _NAV_LAST:
                return seq
            if item.command == _DO_JUMP:
                target, repeat = int(item.param1), int(item.param2)
                done = self._jumps.get(seq, 0)
                if repeat < 0 or done < repeat:
                    if execute:
                        self._jumps[seq] = done + 1
                    if 0 <= target < len(items) and target != seq:
                        seq = target
                        continue
            elif item.command == _DO_CHANGE_SPEED and execute and events is not None and item.param2 > 0.0:
                events.speed_m_s = float(item.param2)
            seq += 1
        return None

    # --- reporting ----------------------------------------------------------------------------

    def mission_state(self) -> int:
        """MISSION_STATE as ArduPilot reports it (``GCS_MAVLINK::mission_state``): never PAUSED."""
        if not self.has_mission:
            return 1  # NO_MISSION
        if self.state == RUNNING:
            return 3  # ACTIVE
        if self.state == COMPLETE:
            return 5  # COMPLETE
        return 2  # NOT_STARTED
