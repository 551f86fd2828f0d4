"""A held lockstep frame is repeated at once to a peer heard for the first time and after a peer's download.

In process, no sockets and no clock: the simulator's run loop holds its first frame (nobody drives), and
each datagram handed to its router is handled in the call, so what the simulator wrote meanwhile is what
that datagram caused.
"""

from __future__ import annotations

import asyncio

from mavlink_sim.app import SimConfig, Simulation, default_world_path
from mavlink_sim.codec import Packer, Parser, mavlink
from mavlink_sim.transport import Channel


def _kinds(written: list[bytes]) -> list[tuple[str, int]]:
    parser = Parser(datagrams=True)
    return [(m.get_type(), getattr(m, "time_boot_ms", 0)) for d in written for m in parser.feed(d)]


def test_a_new_peer_and_a_finished_download_get_the_held_frame_at_once() -> None:
    """Without this the peer waits for the next repeat (HOLD_REPEAT_S of wall time) for the heartbeat a
    ground station discovers the autopilot by, and for the position a companion starts its plan with."""

    async def scenario() -> list[list[tuple[str, int]]]:
        sim = Simulation(SimConfig(world_path=default_world_path(), listen=(), lockstep=True))
        written: list[bytes] = []
        sent = asyncio.Event()

        def write(data: bytes) -> None:
            written.append(data)
            sent.set()

        channel = Channel("peer", write, is_datagram=True)
        sim.router.add(channel)
        stop = asyncio.Event()
        run = asyncio.get_running_loop().create_task(sim.run(stop))
        await sent.wait()  # the first frame went out; the run loop holds it (no peer drives)
        await asyncio.sleep(0)
        peer = Packer(1, 191)
        heartbeat = peer.pack(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        ack = peer.pack(mavlink.MAVLink_mission_ack_message(1, 1, 0, 0))
        seen = []
        for data in (heartbeat, heartbeat, ack):
            written.clear()
            sim.router.on_data(channel, data)
            seen.append(_kinds(written))
        stop.set()
        await run
        sim.close()
        return seen

    first, again, after_ack = asyncio.run(scenario())
    for repeated in (first, after_ack):
        kinds = {kind for kind, _ in repeated}
        assert {"HEARTBEAT", "ATTITUDE", "GLOBAL_POSITION_INT"} <= kinds
        assert {t for kind, t in repeated if kind in ("ATTITUDE", "GLOBAL_POSITION_INT")} == {0}  # time held
    assert not [kind for kind, _ in again if kind in ("ATTITUDE", "GLOBAL_POSITION_INT")]  # a known peer waits


def test_a_datagram_that_releases_the_held_frame_is_not_answered_with_it() -> None:
    """A new peer's first datagram arms in GUIDED: the frame is released (its announcement goes out), and the
    held telemetry is not repeated after it, or the peer would answer that stale frame too and the next
    frame's answers would depend on the wall clock (tests/sim/test_lockstep.py, the busy-CPU case)."""

    async def scenario() -> list[tuple[str, int]]:
        sim = Simulation(SimConfig(world_path=default_world_path(), listen=(), lockstep=True))
        written: list[bytes] = []
        sent = asyncio.Event()

        def write(data: bytes) -> None:
            written.append(data)
            sent.set()

        channel = Channel("peer", write, is_datagram=True)
        sim.router.add(channel)
        stop = asyncio.Event()
        run = asyncio.get_running_loop().create_task(sim.run(stop))
        await sent.wait()
        await asyncio.sleep(0)
        peer = Packer(255, 190)
        setup = peer.pack(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        setup += peer.pack(mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, 15, 0, 0, 0, 0, 0))  # GUIDED
        written.clear()
        sim.router.on_data(channel, setup)
        seen = _kinds(written)
        stop.set()
        await run
        sim.close()
        return seen

    seen = asyncio.run(scenario())
    assert "HEARTBEAT" in {kind for kind, _ in seen}  # the announcement of the companion mode
    assert not [kind for kind, _ in seen if kind in ("ATTITUDE", "GLOBAL_POSITION_INT")]
