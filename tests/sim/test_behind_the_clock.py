"""A simulator behind the clock (a loaded machine) drops stream slots, never hangs, and keeps its time-outs.

``Simulation.advance_to`` gives up building telemetry for the rest of a frame when it has spent more than
``_ADVANCE_BUDGET_S`` of wall time on it (streams asked for more than the machine can build). That once
looped forever while a peer had stream rates of its own: the skip rescheduled the unused shared table's
streams, which the next tick does not advance, so the frame never ended (found by two suites at once at
load 10: a simulator at 25 % CPU and a track frozen for 13 minutes, the companion's "Position lost").
Here the budget is always exceeded (set below zero), with the companion's own rates on the one peer:
every frame must end at its time, positions keep coming, and the ArduPilot RC override time-out still
brings the pass-through thrusters back to the receiver's trim (a check that is due is run late, never dropped).
"""

from __future__ import annotations

import pytest

import mavlink_sim.app
from mavlink_sim.app import SimConfig, Simulation, default_world_path
from mavlink_sim.codec import Packer, Parser, mavlink
from mavlink_sim.transport import Channel

_GLOBAL_POSITION_INT = 33


def test_a_frame_over_its_wall_budget_ends_and_the_override_still_times_out(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(mavlink_sim.app, "_ADVANCE_BUDGET_S", -1.0)  # every advance_to is behind the clock
    # a receiver on the RC input (SIM_RC_RX 1): an expired override falls back to its trim sticks
    sim = Simulation(SimConfig(world_path=default_world_path(), listen=(), params=(("SIM_RC_RX", 1.0),)))
    sent: list[bytes] = []
    channel = Channel("peer", sent.append, is_datagram=True)
    sim.router.add(channel)
    peer = Packer(255, 190)  # SYSID_MYGCS: the only system whose RC override ArduPilot takes
    setup = b"".join(  # the companion's own rates (per-link table): ATTITUDE, GLOBAL_POSITION_INT, EKF
        peer.pack(mavlink.MAVLink_command_long_message(1, 1, 511, 0, msg_id, interval_us, 0, 0, 0, 0, 0))
        for msg_id, interval_us in ((33, 100_000), (30, 100_000), (193, 500_000))
    )
    sim.router.on_data(channel, setup)
    override = peer.pack(mavlink.MAVLink_rc_channels_override_message(1, 1, 1800, 1500, 1900, *([65535] * 15)))
    parser = Parser(datagrams=True)
    positions_after: dict[int, int] = {}
    for frame in range(1, 101):
        sim.advance_to(frame * 0.1)
        sim.router.flush()
        assert sim.now_s == pytest.approx(frame * 0.1)
        if frame <= 30:  # the companion answers the first 3 s, then dies
            sim.router.on_data(channel, override)
            sim.autopilot.settle_outputs()
        positions_after[frame] = sum(
            1 for data in sent for m in parser.feed(data) if m.get_msgId() == _GLOBAL_POSITION_INT
        )
        sent.clear()
        if frame == 30:
            assert sim.autopilot.outputs.actuators() != (0.0, 0.0, 0.0)  # driven by the override
    assert sim.streams_skipped >= 100
    # the streams still run behind the clock: a position report in most frames
    assert sum(1 for n in positions_after.values() if n) >= 50
    # RC_OVERRIDE_TIME (default 3 s) after the last override the outputs are back to trim
    assert sim.autopilot.outputs.actuators() == (0.0, 0.0, 0.0)
