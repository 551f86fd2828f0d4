#!/usr/bin/env python3
"""A broker outage of a given length mid-mission, measured (the figure behind issue 9's MQTT item).

The same set-up as ``tests/companion/test_broker_outage.py`` but in real time (the simulator at
``--speedup``, default 1) and with an outage measured on the wall clock: ``nsb-sim`` over UDP with Echo
Park preloaded, the companion in-process with its MQTT bridge, a real mosquitto and a pymavlink ground
station. After the first target the broker is stopped for ``--outage-s`` seconds, then started again on the
same port. Prints: targets reached and the companion's internals rate (U_NSB, NAMED_VALUE_FLOAT at the
ground station) before and during the outage, the events buffered, how long the backlog took to arrive
after the broker returned, and whether the subscriber saw every event once (bridge_seq 1..N).

Usage: .venv/bin/python scripts/mqtt_outage.py [--outage-s 60] [--speedup 1]
"""

from __future__ import annotations

import argparse
import asyncio
import importlib.resources
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pymavlink.dialects.v20 import ardupilotmega as mavlink  # noqa: E402

from companion.app import Companion, CompanionConfig, run  # noqa: E402
from companion.mqtt import MqttConfig  # noqa: E402
from companion.paramserver import COMPONENT_SPECS  # noqa: E402
from mavlink_sim.pytest_plugin import start_simulator  # noqa: E402
from params import ParamValues  # noqa: E402
from tests.companion.peers import GroundStation  # noqa: E402
from tests.companion_logs.broker import Mosquitto  # noqa: E402
from tests.companion_logs.subscriber import Subscriber  # noqa: E402

PLAN = Path(str(importlib.resources.files("mavlink_sim") / "scenarios" / "echo_park" / "mission.plan"))


def reached(gcs):
    return list(dict.fromkeys(m.seq for m in gcs.of_type("MISSION_ITEM_REACHED") if m.get_srcComponent() == 191))


def u_nsb_count(gcs, since=0):
    return sum(1 for m in gcs.of_type("NAMED_VALUE_FLOAT", since) if m.name == "U_NSB")


async def command(gcs, cmd, *params):
    since = len(gcs.received)
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    gcs.send(mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p))
    ack = await gcs.wait_message("COMMAND_ACK", lambda m: m.command == cmd and m.get_srcComponent() == 1, since=since)
    return int(ack.result)


async def until(condition, timeout_s):
    async with asyncio.timeout(timeout_s):
        while not condition():  # noqa: ASYNC110 (polling read-only counters of the bridge)
            await asyncio.sleep(0.05)


async def main(outage_s: float, speedup: float) -> int:  # noqa: PLR0915 (one measurement, step by step)
    with tempfile.TemporaryDirectory() as tmp, Mosquitto(Path(tmp) / "mosquitto") as broker:
        sim = start_simulator(plan=PLAN, speedup=speedup)
        gcs = GroundStation()
        gcs_port = await gcs.open()
        mqtt = MqttConfig.from_url(broker.url, vessel_id="boat")
        config = CompanionConfig(
            fc=sim.client_endpoint,
            gcs=(f"udpout:127.0.0.1:{gcs_port}",),
            values=ParamValues(COMPONENT_SPECS),
            state_dir=Path(tmp) / "state",
            mqtt=(mqtt,),
        )
        stop = asyncio.Event()
        ready: asyncio.Future[Companion] = asyncio.get_running_loop().create_future()

        async def heartbeats():
            while True:
                gcs.heartbeat()
                await asyncio.sleep(1.0)

        async with Subscriber(broker.host, broker.port, "nsb/#", persistent=True) as sub:
            task = asyncio.create_task(run(config, ready=ready.set_result, stop=stop))
            beat = asyncio.create_task(heartbeats())
            try:
                bridge = (await asyncio.wait_for(ready, 10)).bridges[0]
                await gcs.wait_for(lambda: any(t.startswith("Mission:") for t in gcs.texts()), timeout=60)
                async with asyncio.timeout(60):
                    while await command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) != 0:  # noqa: ASYNC110
                        await asyncio.sleep(0.5)  # pre-arm checks (GPS fix) clear on their own
                assert await command(gcs, mavlink.MAV_CMD_MISSION_START, 0.0, 0.0) == 0
                t_start = time.monotonic()
                await gcs.wait_for(lambda: len(reached(gcs)) >= 1, timeout=600)
                before_s = time.monotonic() - t_start
                before_targets, before_u = len(reached(gcs)), u_nsb_count(gcs)
                await until(lambda: bridge.events_pending == 0, 10)
                broker.stop()
                mark, t_down = len(gcs.received), time.monotonic()
                await asyncio.sleep(outage_s)
                during_targets = len(reached(gcs)) - before_targets
                during_u = u_nsb_count(gcs, mark)
                pending, published_before = bridge.events_pending, bridge.events_published
                down_s = time.monotonic() - t_down
                broker.start()
                t_up = time.monotonic()
                await until(lambda: bridge.is_connected and bridge.events_pending == 0, 60)
                flush_s = time.monotonic() - t_up
            finally:
                beat.cancel()
                stop.set()
                await asyncio.wait_for(task, 15)
                gcs.close()
                sim.stop()
            await sub.wait_until(lambda: sub.on(bridge.topics.status)[-1].payload == b"offline", timeout_s=10)
        seqs = [m.json()["bridge_seq"] for m in sub.on(bridge.topics.events)]
        targets = [m.json()["seq"] for m in sub.on(bridge.topics.events) if m.json().get("kind") == "target_reached"]
    once = seqs == list(range(1, len(seqs) + 1))
    print(f"before the outage: {before_targets} target(s) in {before_s:.1f} s, U_NSB {before_u / before_s:.1f} Hz")
    print(
        f"broker down {down_s:.1f} s: {during_targets} targets reached, U_NSB {during_u / down_s:.1f} Hz, "
        f"{pending} events buffered (published before: {published_before})"
    )
    print(f"broker back: backlog delivered in {flush_s:.2f} s (reconnect back-off included)")
    print(
        f"subscriber: {len(seqs)} events, bridge_seq 1..N each once: {once}; target_reached == reached at the "
        f"ground station: {targets == reached(gcs)}; dropped {bridge.events_dropped}; connections {bridge.connections}"
    )
    return 0 if once and targets == reached(gcs) else 1


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--outage-s", type=float, default=60.0, help="how long the broker stays down (s)")
    parser.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second")
    args = parser.parse_args()
    sys.exit(asyncio.run(main(args.outage_s, args.speedup)))
