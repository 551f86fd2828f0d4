"""The simulator's own framing gives the bytes pymavlink gives, for everything the autopilot sends."""

from __future__ import annotations

import pytest

from mavlink_sim import codec
from mavlink_sim.app import SimConfig, Simulation, default_world_path
from mavlink_sim.codec import Packer, mavlink

pytestmark = [pytest.mark.timeout(60)]


def test_packer_matches_pymavlink_byte_for_byte_and_counts_sequence_numbers():
    sim = Simulation(SimConfig(world_path=default_world_path(), listen=()))
    autopilot = sim.autopilot
    messages = []
    for k in range(30):
        sim.advance_to(0.1 * k)
        messages += autopilot.tick(0.1 * k)
    built = [build(1.0) for build in autopilot.telemetry.builders.values()]
    messages += [m for m in built if m is not None]  # (NAV_CONTROLLER_OUTPUT: none outside Rover's autopilot modes)
    messages += [codec.statustext(4, "Contact: island"), codec.command_ack(400, 0, 255, 190)]
    reference = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    packer = Packer(1, 1)
    types = set()
    sequence = []
    for message in messages:
        reference.seq = packer._mav.seq
        frame = packer.pack(message)
        assert frame == bytes(message.pack(reference)), message.get_type()
        sequence.append(frame[4])
        types.add(message.get_type())
    sim.close()
    assert {"ATTITUDE", "GLOBAL_POSITION_INT", "HEARTBEAT", "SYS_STATUS", "BATTERY_STATUS", "STATUSTEXT"} <= types
    assert sequence[:300] == [k % 256 for k in range(min(300, len(sequence)))]
