"""A lossy radio between a ground station and the simulator, and a pymavlink plan uploader to drive through it.

:class:`LossyProxy` is a small asyncio UDP relay run in its own thread: the ground station talks to
``127.0.0.1:proxy.port``, the proxy talks to the simulator's ``udpin`` port. Each direction has its own
:class:`Impairment` (drop, duplicate and reorder probabilities per datagram, a fixed delay plus jitter) and
its own seeded random generator, so a run is repeatable in what it drops (not in wall-clock timing).

:func:`upload_items` uploads one list with pymavlink's message classes as the MAVLink mission protocol
says (mavlink-devguide en/services/mission.md, "Timeouts and Retries": a message that needs an answer is
sent again after 1.5 s, at most 5 times): MISSION_COUNT sent again while no request came, every
MISSION_REQUEST(_INT) answered with its item at once, the *last* item sent again while its final
MISSION_ACK does not come; MISSION_ACK ACCEPTED ends it, any other ACK but INVALID_SEQUENCE fails it, no
request for 10 s fails it.

``python -m tests.sim.lossy [N] [LOSS] [DELAY_S]`` runs N plan uploads (default 20 at 30 % loss each way
and 200 ms delay) against a fresh simulator and prints how many completed and, for each failure, what
plan the vehicle kept.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import socket
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_sim import codec
from mavlink_sim.codec import MissionItem
from mavlink_sim.plan import read_plan
from mavlink_sim.radio import Impairment, LossyProxy

__all__ = [
    "ECHO_PARK",
    "Impairment",
    "LossyProxy",
    "Station",
    "download_items",
    "measure",
    "outcome",
    "plan_lists",
    "upload_items",
    "upload_through",
]

M = mavlink
Msg = Any  # a pymavlink message (pymavlink is untyped)
ECHO_PARK = Path(__file__).resolve().parents[2] / "mavlink_sim" / "scenarios" / "echo_park" / "mission.plan"


# --- the ground station ----------------------------------------------------------------------------------


class Station:
    """A pymavlink ground station (255/190) on a plain UDP socket to ``port``."""

    def __init__(self, port: int, system_id: int = 255) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(0.05)
        self.address = ("127.0.0.1", port)
        self.mav = M.MAVLink(None, srcSystem=system_id, srcComponent=190)
        self.mav.robust_parsing = True

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    def send(self, message: Msg) -> None:
        """Send one message (each with the next MAVLink sequence number, as ``MAVLink.send`` does)."""
        data = message.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        with contextlib.suppress(OSError):
            self.sock.sendto(data, self.address)

    def receive(self, timeout_s: float) -> list[Msg]:
        """Everything that arrives within ``timeout_s`` (at least one read)."""
        out: list[Msg] = []
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                data = self.sock.recv(65536)
            except (TimeoutError, OSError):
                data = b""
            if data:
                out += [m for m in self.mav.parse_buffer(data) or [] if m.get_msgId() >= 0]
            if time.monotonic() >= deadline:
                return out


def _item_message(item: MissionItem) -> Msg:
    return codec.mission_item_int(1, 1, item)


def upload_items(station: Station, items: Sequence[MissionItem], mission_type: int) -> str:
    """Upload one list; returns ``"accepted"`` or why it failed."""
    station.send(M.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    counts_sent, requested, last_heard = 1, False, time.monotonic()
    last_sent_s, last_resends = math.inf, 0  # the last item: when it went, how often it went again
    while True:
        for msg in station.receive(0.05):
            if getattr(msg, "mission_type", 0) != mission_type:
                continue
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and 0 <= msg.seq < len(items):
                requested, last_heard = True, time.monotonic()
                station.send(_item_message(items[msg.seq]))
                last_sent_s = last_heard if msg.seq == len(items) - 1 else math.inf
            elif kind == "MISSION_ACK":
                if msg.type == M.MAV_MISSION_ACCEPTED:
                    return "accepted"
                if msg.type != M.MAV_MISSION_INVALID_SEQUENCE:
                    return f"ack {msg.type}"
        silent = time.monotonic() - last_heard
        if time.monotonic() - last_sent_s > 1.5 and last_resends < 5:  # no final ACK: the last item again
            station.send(_item_message(items[-1]))
            last_sent_s, last_resends = time.monotonic(), last_resends + 1
        if not requested and silent > 1.5:
            if counts_sent >= 5:
                return "no request"
            station.send(M.MAVLink_mission_count_message(1, 1, len(items), mission_type))
            counts_sent, last_heard = counts_sent + 1, time.monotonic()
        elif requested and silent > 10.0:
            return "stalled"


def download_items(station: Station, mission_type: int, timeout_s: float = 10.0) -> list[tuple[int, int, int]]:
    """(command, x, y) of every stored item, over a clean link (asking again for what did not come)."""
    deadline = time.monotonic() + timeout_s
    count: int | None = None
    got: dict[int, tuple[int, int, int]] = {}
    denied = 0
    asked_s = -math.inf
    while time.monotonic() < deadline:
        if time.monotonic() - asked_s > 1.0:
            asked_s = time.monotonic()
            if count is None:
                station.send(M.MAVLink_mission_request_list_message(1, 1, mission_type))
            for seq in range(count or 0):
                if seq not in got:
                    station.send(M.MAVLink_mission_request_int_message(1, 1, seq, mission_type))
        for msg in station.receive(0.05):
            if getattr(msg, "mission_type", -1) != mission_type:
                continue
            if msg.get_type() == "MISSION_COUNT" and count is None:
                count = msg.count
                asked_s = -math.inf
            elif msg.get_type() == "MISSION_ITEM_INT":
                got[msg.seq] = (msg.command, msg.x, msg.y)
            elif msg.get_type() == "MISSION_ACK" and msg.type == M.MAV_MISSION_DENIED:
                denied += 1
        if count is not None and len(got) >= count:
            return [got[k] for k in range(count)]
    msg = f"download of type {mission_type} did not finish (count {count}, {len(got)} items, {denied} denied)"
    raise AssertionError(msg)


def plan_lists(variant: int, path: Path = ECHO_PARK) -> dict[int, list[MissionItem]]:
    """Mission, fence and rally of a plan; ``variant`` shifts every position by ``variant`` x 1e-7 deg."""
    plan = read_plan(path)
    return {
        kind: [dataclasses.replace(it, x=it.x + variant) for it in items]
        for kind, items in ((0, plan.mission), (1, plan.fence), (2, plan.rally))
    }


def _signature(items: Sequence[MissionItem]) -> list[tuple[int, int, int]]:
    return [(it.command, it.x, it.y) for it in items]


def upload_through(
    sim_port: int, radio: Impairment, seed: int, wanted: dict[int, list[MissionItem]], kinds: Sequence[int] = (0, 1, 2)
) -> dict[int, str]:
    """Upload ``wanted`` (the lists of ``kinds``) through a fresh proxy; the station's result per kind."""
    with LossyProxy(sim_port, radio, radio, seed=seed) as proxy:
        station = Station(proxy.port)
        try:
            return {kind: upload_items(station, wanted[kind], kind) for kind in kinds}
        finally:
            station.close()


def outcome(
    result: str, on_vehicle: list[tuple[int, int, int]], wanted: Sequence[MissionItem], before: Sequence[MissionItem]
) -> str:
    """Classify one upload: what the station said against what the vehicle stores now.

    A failure is clean when the station reported it and the vehicle kept the previous list, or (ArduPilot's
    mission and rally) holds what a failed non-atomic upload leaves: the new items received, then the old.
    """
    if result == "accepted":
        return "completed" if on_vehicle == _signature(wanted) else "ACCEPTED BUT NOT STORED"
    if on_vehicle == _signature(before):
        return f"failed cleanly ({result}), previous kept"
    if on_vehicle == _signature(wanted):
        return f"failed at the station ({result}) but stored"
    new, old = _signature(wanted), _signature(before)
    k = next((i for i, (a, b) in enumerate(zip(on_vehicle, new, strict=False)) if a != b), len(on_vehicle))
    if len(on_vehicle) == len(new) and on_vehicle[k:] == old[k : len(new)]:
        # ArduPilot's mission and rally uploads are not atomic (MissionItemProtocol_Waypoints/_Rally
        # truncate + replace_item): the items received so far over the old list, cut to the new length.
        return f"failed partly stored ({result}), as ArduPilot's non-atomic upload leaves it"
    return f"BROKEN ({result})"


def measure(runs: int, loss: float, delay_s: float, seed: int = 1) -> dict[str, int]:
    """``runs`` plan uploads through the proxy; counts of outcomes (see the module docstring)."""
    from mavlink_sim.pytest_plugin import start_simulator  # noqa: PLC0415 - only for the measurement

    sim = start_simulator()
    outcomes: dict[str, int] = {}
    try:
        clean = Station(sim.port, system_id=250)
        stored = plan_lists(0)
        radio = Impairment(drop=loss, delay_s=delay_s)
        for run in range(runs):
            wanted = plan_lists(run + 1)
            results = upload_through(sim.port, radio, seed + 2 * run, wanted)
            time.sleep(8.5)  # let a transfer the station gave up on time out on the vehicle
            for kind in (0, 1, 2):
                what = outcome(results[kind], download_items(clean, kind), wanted[kind], stored[kind])
                if "stored" in what or what == "completed":
                    stored[kind] = wanted[kind]
                key = f"{('mission', 'fence', 'rally')[kind]}: {what}"
                outcomes[key] = outcomes.get(key, 0) + 1
            complete = all(results[kind] == "accepted" for kind in (0, 1, 2))
            outcomes["plans complete"] = outcomes.get("plans complete", 0) + complete
            print(f"run {run + 1}: {results}", flush=True)
        clean.close()
    finally:
        sim.stop()
    return outcomes


if __name__ == "__main__":
    args = sys.argv[1:]
    n = int(args[0]) if args else 20
    loss_arg = float(args[1]) if len(args) > 1 else 0.3
    delay_arg = float(args[2]) if len(args) > 2 else 0.2
    for name, value in sorted(measure(n, loss_arg, delay_arg).items()):
        print(f"{name}: {value}")
