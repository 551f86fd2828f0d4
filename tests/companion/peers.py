"""Outside peers for the companion's tests: a scripted pymavlink autopilot and a pymavlink ground station.

Both speak real UDP on loopback with their own pymavlink ``MAVLink`` objects (not the companion's
codec), so a codec bug cannot hide on both sides. The autopilot is scripted, not simulated: the test
says where the boat is and when time advances (``send_state``), so every run is deterministic.
Fault switches model lossy links: items answered late or twice, heartbeats stopped, commands refused.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import socket
import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

Msg = Any


class _Proto(asyncio.DatagramProtocol):
    def __init__(self, peer: UdpPeer) -> None:
        self.peer = peer

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.peer._datagram(data, addr)


class UdpPeer:
    """A pymavlink endpoint on 127.0.0.1 (bound to a free port), recording everything it receives."""

    def __init__(self, system: int, component: int) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.transport: asyncio.DatagramTransport | None = None
        self.remote: tuple[str, int] | None = None
        self.received: list[Msg] = []
        self.raw: list[bytes] = []
        self._changed = asyncio.Event()

    async def open(self, remote: tuple[str, int] | None = None) -> int:
        loop = asyncio.get_running_loop()
        transport, _ = await loop.create_datagram_endpoint(lambda: _Proto(self), local_addr=("127.0.0.1", 0))
        self.transport = transport
        sock = transport.get_extra_info("socket")
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)  # a sped-up sim streams a lot
        self.remote = remote
        return int(transport.get_extra_info("sockname")[1])

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
            self.transport = None

    def _datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.remote is None or self.learn_remote:
            self.remote = addr
        for msg in self.parser.parse_buffer(data) or []:
            if msg.get_msgId() < 0:
                continue
            self.received.append(msg)
            self.raw.append(bytes(msg.get_msgbuf()))
            self.on_message(msg)
        self._changed.set()

    learn_remote = True

    def on_message(self, msg: Msg) -> None:
        """Hook for subclasses."""

    def send(self, msg: Msg) -> bytes:
        data = bytes(msg.pack(self.mav))
        if self.transport is not None and self.remote is not None:
            self.transport.sendto(data, self.remote)
        return data

    def send_raw(self, data: bytes) -> None:
        if self.transport is not None and self.remote is not None:
            self.transport.sendto(data, self.remote)

    def of_type(self, name: str, since: int = 0) -> list[Msg]:
        return [m for m in self.received[since:] if m.get_type() == name]

    async def wait_for(self, predicate: Callable[[], Any], timeout: float = 5.0) -> Any:  # noqa: ASYNC109
        """Wait until ``predicate()`` is truthy (re-checked on every datagram); return its value."""
        async with asyncio.timeout(timeout):
            while True:
                value = predicate()
                if value:
                    return value
                self._changed.clear()
                await self._changed.wait()

    async def wait_message(
        self,
        name: str,
        cond: Callable[[Msg], bool] = lambda m: True,
        since: int = 0,
        timeout: float = 5.0,  # noqa: ASYNC109
    ) -> Msg:
        def find() -> Msg | None:
            for m in self.received[since:]:
                if m.get_type() == name and cond(m):
                    return m
            return None

        return await self.wait_for(find, timeout)

    def texts(self, since: int = 0) -> list[str]:
        return [m.text for m in self.of_type("STATUSTEXT", since)]


@dataclass
class Faults:
    """Switches for lossy-link and refusal cases."""

    drop_item_once: set[int] = field(default_factory=set)  # first request for these seqs is not answered
    duplicate_items: bool = False  # every item is sent twice
    drop_count_once: bool = False  # the first MISSION_REQUEST_LIST is not answered
    command_results: dict[int, int] = field(default_factory=dict)  # command id -> MAV_RESULT (default ACCEPTED)
    heartbeat: bool = True


def item(  # noqa: PLR0917
    seq: int,
    command: int,
    lat: float,
    lon: float,
    p1: float = 0.0,
    p2: float = 0.0,
    mission_type: int = 0,
    frame: int = 3,
) -> Msg:
    return mavlink.MAVLink_mission_item_int_message(
        0, 0, seq, frame, command, 0, 1, p1, p2, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0, mission_type
    )


class ScriptedAutopilot(UdpPeer):
    """Sysid 1 / compid 1, ArduPilot Rover flavour, mission/fence/rally stores, scripted state."""

    def __init__(self) -> None:
        super().__init__(1, 1)
        self.stores: dict[int, list[Msg]] = {0: [], 1: [], 2: []}
        self.faults = Faults()
        self.armed = False
        self.mode = 0
        self.mission_state = 2
        self.requests: list[tuple[int, int]] = []  # (mission_type, seq) of every MISSION_REQUEST_INT
        self.commands: list[Msg] = []
        self._dropped: set[int] = set()
        self._task: asyncio.Task[None] | None = None

    async def start(self) -> int:
        port = await self.open()
        self._task = asyncio.create_task(self._heartbeats())
        return port

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        self.close()

    async def _heartbeats(self) -> None:
        while True:
            if self.faults.heartbeat:
                self.heartbeat()
            await asyncio.sleep(0.2)

    def heartbeat(self) -> None:
        base = 1 | (128 if self.armed else 0)
        self.send(mavlink.MAVLink_heartbeat_message(11, 3, base, self.mode, 4 if self.armed else 3, 3))

    def set_mission(
        self,
        home: tuple[float, float],
        waypoints: list[tuple[float, float]],
        circles: Sequence[tuple[float, float, float]] = (),
        rally: Sequence[tuple[float, float]] = (),
    ) -> None:
        self.stores[0] = [item(0, 16, *home, frame=0)] + [
            item(i + 1, 16, lat, lon) for i, (lat, lon) in enumerate(waypoints)
        ]
        self.stores[1] = [
            item(i, 5004, lat, lon, p1=r, mission_type=1, frame=0) for i, (lat, lon, r) in enumerate(circles)
        ]
        self.stores[2] = [item(i, 5100, lat, lon, mission_type=2) for i, (lat, lon) in enumerate(rally)]

    def send_state(  # noqa: PLR0917
        self,
        time_s: float,
        lat: float,
        lon: float,
        yaw: float = 0.0,
        vn: float = 0.0,
        ve: float = 0.0,
        yaw_rate: float = 0.0,
    ) -> None:
        ms = round(time_s * 1000)
        self.send(mavlink.MAVLink_attitude_message(ms, 0.0, 0.0, yaw, 0.0, 0.0, yaw_rate))
        hdg = round(math.degrees(yaw) * 100) % 36000 if math.isfinite(yaw) else 65535
        self.send(
            mavlink.MAVLink_global_position_int_message(
                ms, round(lat * 1e7), round(lon * 1e7), 0, 0, round(vn * 100), round(ve * 100), 0, hdg
            )
        )

    def mission_current(self, seq: int = 1) -> None:
        self.send(mavlink.MAVLink_mission_current_message(seq, len(self.stores[0]) - 1, self.mission_state, 1))

    def on_message(self, msg: Msg) -> None:
        kind = msg.get_type()
        target = (getattr(msg, "target_system", 1), getattr(msg, "target_component", 1))
        if target[0] not in (0, 1) or target[1] not in (0, 1):
            return
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "MISSION_REQUEST_LIST":
            if self.faults.drop_count_once:
                self.faults.drop_count_once = False
                return
            store = self.stores[msg.mission_type]
            self.send(mavlink.MAVLink_mission_count_message(*sender, len(store), msg.mission_type))
        elif kind == "MISSION_REQUEST_INT":
            self.requests.append((msg.mission_type, msg.seq))
            if msg.mission_type == 0 and msg.seq in self.faults.drop_item_once and msg.seq not in self._dropped:
                self._dropped.add(msg.seq)
                return
            store = self.stores[msg.mission_type]
            if msg.seq >= len(store):
                self.send(mavlink.MAVLink_mission_ack_message(*sender, 13, msg.mission_type))
                return
            it = store[msg.seq]
            it.target_system, it.target_component = sender
            for _ in range(2 if self.faults.duplicate_items else 1):
                self.send(it)
        elif kind == "COMMAND_LONG":
            self.commands.append(msg)
            result = self.faults.command_results.get(msg.command, 0)
            self.send(mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0, *sender))

    def servo_commands(self, since: int = 0) -> list[Msg]:
        return [m for m in self.received[since:] if m.get_type() == "COMMAND_LONG" and m.command == 183]


class GroundStation(UdpPeer):
    """A pymavlink ground station (255/190 unless told otherwise) the companion sends to (udpout)."""

    def __init__(self, system: int = 255, component: int = 190) -> None:
        super().__init__(system, component)

    def heartbeat(self) -> None:
        self.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))


class BlockingStation:
    """A blocking pymavlink station on a simulator endpoint (udpin there: it answers whoever sends).

    For tests of real processes on the wall clock (kill -9, MAVProxy): :meth:`poll` reads for that many
    seconds and hands every message to :meth:`on_message`, which keeps the outputs (SERVO_OUTPUT_RAW 1-3);
    subclasses keep more.
    """

    def __init__(self, port: int, system_id: int = 250) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.peer = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.servo: tuple[int, int, int] | None = None

    def send(self, message: Any) -> None:
        self.sock.sendto(message.pack(self.mav), self.peer)

    def command(self, command: int, *params: float) -> None:
        p = [*params] + [0.0] * (7 - len(params))
        self.send(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p))

    def poll(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            for msg in self.parser.parse_buffer(data) or []:
                self.on_message(msg)

    def on_message(self, msg: Any) -> None:
        if msg.get_type() == "SERVO_OUTPUT_RAW":
            self.servo = (msg.servo1_raw, msg.servo2_raw, msg.servo3_raw)


def free_udp_port() -> int:
    """A UDP port free on loopback now (for an endpoint that must be named before it is opened)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class CompanionOnSim:
    """What :func:`companion_on_sim` yields: the clean station, the companion's GCS port, the running app(s)."""

    clean: Any  # tests.sim.lossy.Station on the simulator's second port
    gcs_port: int
    apps: list[Any]  # companion.app.Companion, once ready


@contextlib.asynccontextmanager
async def companion_on_sim(nsb_sim_factory: Callable[..., Any], state_dir: Any) -> AsyncIterator[CompanionOnSim]:
    """The real simulator with two ports: the companion (in process) on the first as its FC link, a clean
    pymavlink station (system 250) on the second, and the companion's ground-station port free for the
    test's station; everything closed and the companion stopped afterwards."""
    from companion.app import CompanionConfig, run  # noqa: PLC0415 - the peers module serves tests that run no companion
    from companion.paramserver import COMPONENT_SPECS  # noqa: PLC0415
    from params import ParamValues  # noqa: PLC0415
    from tests.sim.lossy import Station  # noqa: PLC0415

    sim = nsb_sim_factory(listen=("udpin:127.0.0.1:0", "udpin:127.0.0.1:0"))
    fc_port, clean_port = (int(e.rsplit(":", 1)[1]) for e in sim.endpoints[:2])
    gcs_port = free_udp_port()
    apps: list[Any] = []
    config = CompanionConfig(
        fc=f"udpout:127.0.0.1:{fc_port}",
        gcs=(f"udpin:127.0.0.1:{gcs_port}",),
        values=ParamValues(COMPONENT_SPECS),
        state_dir=state_dir,
    )
    stop = asyncio.Event()
    task = asyncio.create_task(run(config, ready=apps.append, stop=stop))
    clean = Station(clean_port, system_id=250)
    try:
        yield CompanionOnSim(clean, gcs_port, apps)
    finally:
        clean.close()
        stop.set()
        await asyncio.wait_for(task, 10)
