"""The companion's core and the simulator's autopilot, paired in memory under one test clock.

No sockets and no sleeps: :class:`Pair` owns a :class:`companion.core.CompanionCore`, the simulator's
sans-I/O :class:`mavlink_sim.autopilot.Autopilot` with its boat and sensors, and a ground station made of
a pymavlink ``MAVLink`` object. Every frame crosses as bytes (the simulator packs, the companion's
decoder frames; the companion packs, the simulator's parser and a pymavlink parser read), so the codecs
are in the loop; only the transports are left out. Time is one number, :attr:`Pair.t`: the autopilot's
telemetry comes due on it, the core is ticked every ``TICK_S`` of it, and :meth:`Pair.run` advances it.

Fault switches stand in for what a real link or a real flight controller does: ``drop_fc`` (frames from
the FC lost, by message type or all), ``alter_fc`` (a message changed on its way), ``gcs_alive`` (ground
station heartbeats), :meth:`Pair.reboot_fc` (a new autopilot whose clock starts again at zero).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import codec
from companion.core import FC, TICK_S, CompanionCore, CoreConfig, Transmit
from companion.paramserver import COMPONENT_SPECS
from companion.persistence import MemoryStore
from companion.signing import EPOCH_UNIX_S, UNITS_PER_S, Signing
from mavlink_sim.autopilot import Autopilot, Mode
from mavlink_sim.boat import Boat
from mavlink_sim.codec import Packer, Parser
from mavlink_sim.missions import FENCE, MISSION, RALLY
from mavlink_sim.modes import PX4_ENCODE
from mavlink_sim.plan import read_plan
from mavlink_sim.sensors import Sensors
from mavlink_sim.world import load_world
from params import ParamValues
from params._autopilot import AUTOPILOT_SPECS, PX4_SPECS
from params._sim import SIM_SPECS
from params.vessels import vessel

Msg = Any
SMALL = Path(__file__).resolve().parent.parent / "runner" / "data" / "small"
GCS = "gcs0"
AUTO, GUIDED, HOLD, LOITER, MANUAL = Mode.AUTO, Mode.GUIDED, Mode.HOLD, Mode.LOITER, Mode.MANUAL
#: The wall clock at simulated time 0 (signing timestamps): 2026-01-01.
UNIX_OFFSET_S = 1_767_225_600.0


class Pair:
    """A companion core and a simulated flight controller, wired in memory.

    Parameters
    ----------
    world, plan
        The simulator's world and the plan loaded into its mission store (default: the small pond).
    params
        Companion parameter overrides.
    sim_params
        Autopilot/simulator parameter overrides.
    store
        The companion's store (default: a fresh :class:`MemoryStore`).
    px4
        PX4 flavour of the autopilot.
    scripts
        Lua scripts the autopilot runs (with ``SCR_ENABLE`` 1 in ``sim_params``).
    """

    def __init__(
        self,
        world: Path = SMALL / "world.toml",
        plan: Path | None = SMALL / "mission.plan",
        *,
        params: Mapping[str, float] | None = None,
        sim_params: Mapping[str, float] | None = None,
        store: MemoryStore | None = None,
        px4: bool = False,
        signing: Signing | None = None,
        gcs_key: bytes | None = None,
        scripts: tuple[Path, ...] = (),
    ) -> None:
        self.world = load_world(str(world))
        self.px4 = px4
        self.sim_values = ParamValues((PX4_SPECS if px4 else AUTOPILOT_SPECS) + SIM_SPECS, dict(sim_params or {}))
        seed = self.world.seed
        self.boat = Boat(self.world, vessel(self.world.vessel_profile), seed)
        self.sensors = Sensors(self.world.sensors, seed + 1, noise=self.world.sensor_noise)
        self.plan = read_plan(plan, home_at_zero=not px4) if plan is not None else None
        self.scripts = scripts
        self.t = 0.0
        self._epoch = 0.0  # autopilot time = t - epoch (a reboot starts its clock again)
        self.autopilot = self._new_autopilot()
        self.store = store if store is not None else MemoryStore()
        values = ParamValues(COMPONENT_SPECS, dict(params or {}))
        self._core_config = CoreConfig(values, (GCS,), signing=signing, unix_offset_s=UNIX_OFFSET_S)
        self.core = CompanionCore(self._core_config, self.store)
        #: False after :meth:`kill_companion`: the core neither runs nor receives (a process killed -9).
        self.companion_alive = True
        self.decoder = codec.Decoder(datagrams=True)
        self.sim_parser = Parser(datagrams=True)
        self.gcs_mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.gcs_parser = mavlink.MAVLink(None)
        self.gcs_parser.robust_parsing = True
        if gcs_key is not None:  # a signing ground station (it still reads the FC's unsigned telemetry)
            for mav in (self.gcs_mav, self.gcs_parser):
                mav.signing.secret_key = gcs_key
                mav.signing.link_id = 2
                mav.signing.timestamp = int(UNIX_OFFSET_S - EPOCH_UNIX_S) * UNITS_PER_S
                mav.signing.allow_unsigned_callback = lambda mav, msg_id: True
            self.gcs_mav.signing.sign_outgoing = True
        #: Everything the ground station received, decoded by pymavlink.
        self.gcs_received: list[Msg] = []
        #: Everything the autopilot received from the companion (decoded by the simulator's parser).
        self.fc_received: list[Msg] = []
        #: When each of :attr:`fc_received` arrived.
        self.fc_received_at: list[float] = []
        #: Everything the autopilot sent, with the time: (t, message), whether the companion got it or not.
        self.fc_sent: list[tuple[float, Msg]] = []
        self.drop_fc: Callable[[Msg], bool] = lambda m: False
        self.alter_fc: Callable[[Msg], Msg] = lambda m: m
        self.gcs_alive = True
        self._next_tick_s = 0.0
        self._next_gcs_heartbeat_s = 0.0
        self._texts: list[str] = []
        self._texts_seen = 0
        self._open_text_id = 0

    def _new_autopilot(self) -> Autopilot:
        autopilot = Autopilot(self.world, self.boat, self.sensors, self.sim_values, px4=self.px4, scripts=self.scripts)
        if self.plan is not None:
            for kind, items in ((MISSION, self.plan.mission), (FENCE, self.plan.fence), (RALLY, self.plan.rally)):
                autopilot.missions.replace(kind, items)
        self.packer = Packer(autopilot.system_id, 1)
        return autopilot

    # --- wiring ---------------------------------------------------------------------------------
    @property
    def fc_time(self) -> float:
        """The autopilot's own clock (time since its boot)."""
        return self.t - self._epoch

    def _from_fc(self, messages: Iterable[Msg]) -> None:
        for message in messages:
            self.fc_sent.append((self.t, message))
            if self.drop_fc(message) or not self.companion_alive:
                continue
            data = self.packer.pack(self.alter_fc(message))
            for frame in self.decoder.feed(data):
                self._deliver(self.core.receive(FC, frame, self.t))
                self._deliver(self.core.after_outputs(self.t))

    def _deliver(self, transmits: list[Transmit]) -> None:
        for transmit in transmits:
            if GCS in transmit.links:
                self.gcs_received.extend(
                    m for m in self.gcs_parser.parse_buffer(transmit.data) or [] if m.get_msgId() >= 0
                )
            if FC in transmit.links:
                for message in self.sim_parser.feed(transmit.data):
                    self.fc_received.append(message)
                    self.fc_received_at.append(self.t)
                    self._from_fc(self.autopilot.receive(message, self.fc_time))

    def gcs_send(self, message: Msg) -> None:
        """A ground station's message, through the companion (which routes it to the FC or answers it)."""
        if not self.companion_alive:
            return
        data = bytes(message.pack(self.gcs_mav))
        for frame in self.decoder.feed(data):
            self._deliver(self.core.receive(GCS, frame, self.t))

    def gcs_command(self, command: int, *params: float, target: tuple[int, int] = (1, 1)) -> None:
        p = [*params] + [0.0] * (7 - len(params))
        self.gcs_send(mavlink.MAVLink_command_long_message(*target, command, 0, *p))

    # --- time -----------------------------------------------------------------------------------
    def run(self, duration_s: float, *, until: Callable[[], bool] | None = None) -> bool:
        """Advance ``duration_s`` of simulated time (or until ``until()``); whether ``until`` came true."""
        end = self.t + duration_s
        while self.t < end - 1e-9:
            if until is not None and until():
                return True
            due = min(self.autopilot.next_due_s() + self._epoch, self._next_tick_s, end)
            due = max(due, self.t)
            if due > self.t:
                self.boat.advance(due - self.t)
                self.t = due
            fc_due = self.autopilot.next_due_s()
            if fc_due + self._epoch <= self.t + 1e-9:
                self._from_fc(self.autopilot.tick(max(self.fc_time, fc_due)))  # no rounding may stall it
            if self._next_tick_s <= self.t + 1e-9 and self.companion_alive:
                self._next_tick_s = self.t + TICK_S
                if self.gcs_alive and self.t >= self._next_gcs_heartbeat_s:
                    self._next_gcs_heartbeat_s = self.t + 1.0
                    self.gcs_send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
                self._deliver(self.core.tick(self.t))
        return until is not None and until()

    def kill_companion(self) -> None:
        """The companion process dies at once (kill -9): nothing more from it, nothing reaches it."""
        self.companion_alive = False
        self._next_tick_s = math.inf

    def restart_companion(self) -> None:
        """A new companion process (same parameters and store) starts now."""
        self.core = CompanionCore(self._core_config, self.store)
        self.decoder = codec.Decoder(datagrams=True)
        self.companion_alive = True
        self._next_tick_s = self.t
        self._next_gcs_heartbeat_s = self.t

    def reboot_fc(self) -> None:
        """The flight controller restarts: a new autopilot (disarmed, its clock from zero), the same boat."""
        self._epoch = self.t
        self.sensors = Sensors(self.world.sensors, self.world.seed + 2, noise=self.world.sensor_noise)
        self.autopilot = self._new_autopilot()

    # --- operator actions -----------------------------------------------------------------------
    def start(self, mode: int = AUTO, *, sync_s: float = 10.0) -> None:
        """Wait for the plan to sync, then arm and set ``mode`` through the companion, as a GCS would."""
        assert self.run(sync_s, until=lambda: self.core.controller.mission is not None), self.texts()
        self.set_mode(mode)
        self.gcs_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        assert self.autopilot.armed, self.texts()

    def upload(self, mission_type: int, items: list[Msg]) -> int:
        """Upload ``items`` (MISSION_ITEM_INT) as a GCS does, through the companion; the MISSION_ACK result."""
        mark = len(self.gcs_received)
        self.gcs_send(mavlink.MAVLink_mission_count_message(1, 1, len(items), mission_type))
        sent = 0
        while True:
            fresh = self.gcs_received[mark:]
            mark = len(self.gcs_received)
            for m in fresh:
                if m.get_type() == "MISSION_ACK" and m.mission_type == mission_type:
                    return int(m.type)
                if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and m.mission_type == mission_type:
                    item = items[m.seq]
                    item.target_system, item.target_component, item.seq = 1, 1, m.seq
                    self.gcs_send(item)
                    sent += 1
            if sent > 3 * len(items) + 3 or not fresh:
                self.run(0.1)

    def set_mode(self, mode: int) -> None:
        """DO_SET_MODE with a custom mode (Rover numbers; the PX4 flavour sends their main/sub mode pair)."""
        flag = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.px4:
            main, sub = PX4_ENCODE[mode]
            self.gcs_command(mavlink.MAV_CMD_DO_SET_MODE, flag, float(main), float(sub))
        else:
            self.gcs_command(mavlink.MAV_CMD_DO_SET_MODE, flag, float(mode))

    # --- what was seen --------------------------------------------------------------------------
    def forget_received(self) -> None:
        """Drop what the ground station and the FC received and sent so far (long runs keep memory flat)."""
        self.gcs_received.clear()
        self.fc_received.clear()
        self.fc_received_at.clear()
        self.fc_sent.clear()
        self._texts, self._texts_seen, self._open_text_id = [], 0, 0

    def texts(self, since: int = 0) -> list[str]:
        """The operator texts, chunked ones joined by their id (as QGroundControl shows them).

        From the start (``since`` 0) the texts are kept as they arrive, so that a ``run(until=...)``
        watching them stays linear in the messages received.
        """
        if since:
            return _join_texts(self.gcs_received[since:], [], 0)[0]
        self._texts, self._open_text_id = _join_texts(
            self.gcs_received[self._texts_seen :], self._texts, self._open_text_id
        )
        self._texts_seen = len(self.gcs_received)
        return list(self._texts)

    def item(
        self, seq: int, command: int, north_m: float, east_m: float, *, p1: float = 0.0, mission_type: int = 0
    ) -> Msg:
        """A MISSION_ITEM_INT at a local point of the world."""
        lat, lon = self.autopilot.frame.to_geodetic(north_m, east_m)
        return mavlink.MAVLink_mission_item_int_message(
            1,
            1,
            seq,
            0 if command != 16 or seq == 0 else 3,
            command,
            0,
            1,
            p1,
            0.0,
            0.0,
            0.0,
            round(lat * 1e7),
            round(lon * 1e7),
            0.0,
            mission_type,
        )

    def servo_pwm(self) -> tuple[int, ...]:
        """The autopilot's outputs now (PWM per channel)."""
        return tuple(self.autopilot.outputs.pwm_us)

    def of_type(self, name: str, since: int = 0) -> list[Msg]:
        return [m for m in self.fc_received[since:] if m.get_type() == name]

    def distance_to(self, north_m: float, east_m: float) -> float:
        truth = self.boat.truth
        return math.hypot(truth.north_m - north_m, truth.east_m - east_m)


def _join_texts(messages: Iterable[Msg], out: list[str], open_id: int) -> tuple[list[str], int]:
    """STATUSTEXTs appended to ``out``, chunks joined by id; the id of a text still open."""
    for m in messages:
        if m.get_type() != "STATUSTEXT":
            continue
        if m.id and m.id == open_id:
            out[-1] += m.text
        else:
            out.append(m.text)
        open_id = m.id if m.id and len(m.text.encode()) == 50 else 0
    return out, open_id
