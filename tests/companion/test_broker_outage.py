"""The MQTT broker goes down mid-mission while the companion drives the simulator (issue 9).

The real simulator (``nsb-sim`` over UDP, lockstep, Echo Park preloaded), the companion in-process with its
real links and its MQTT bridge, a real mosquitto and a pymavlink ground station. After the first target the
broker is stopped; while it is down the boat must go on reaching targets and the companion on streaming its
internals to the ground station (in lockstep the simulator advances only as the companion answers, so a
control loop held up by MQTT would stop the boat); the bridge buffers the events. When the broker is back,
every buffered event arrives: the ``bridge_seq`` numbers the subscriber sees are 1, 2, 3 ... without a gap,
and the ``target_reached`` events are exactly the targets the ground station saw reached.

A repeat is allowed, only around the broker's stop: QoS 1 is at-least-once (MQTT 3.1.1, 4.3.2). The event
whose PUBLISH the broker took just as it was stopped, before its PUBACK left, is sent again by the bridge on
its new connection; the broker may redeliver to the subscriber's persistent session what it had in flight.
A consumer drops repeats by ``bridge_seq`` (the bridge's documented contract). The CI run that showed it
had ``7`` twice.

The outage lasts three targets (some 20 simulated seconds), not a minute: the bridge's behaviour while the
broker is away depends on how many events wait (bounded by ``event_buffer``, 1000, far above what a minute
of a mission produces), not on how long it is away - its reconnect back-off is capped at
``reconnect_max_s``. The minute was measured once by hand for the issue's closing note.
"""

from __future__ import annotations

import asyncio
import importlib.resources
import itertools
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.app import Companion, CompanionConfig, run
from companion.mqtt import MqttBridge, MqttConfig
from companion.paramserver import COMPONENT_SPECS
from params import ParamValues
from tests.companion.peers import GroundStation
from tests.companion_logs.broker import Mosquitto
from tests.companion_logs.subscriber import Subscriber

pytestmark = [pytest.mark.integration, pytest.mark.slow]

SCENARIO = Path(str(importlib.resources.files("mavlink_sim") / "scenarios" / "echo_park"))
FAST = {"reconnect_min_s": 0.05, "reconnect_max_s": 0.5, "keepalive_s": 5, "connect_timeout_s": 2.0}
OUTAGE_TARGETS = 3


async def _command(gcs: GroundStation, command: int, *params: float) -> int:
    since = len(gcs.received)
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    gcs.send(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p))
    ack = await gcs.wait_message(
        "COMMAND_ACK", lambda m: m.command == command and m.get_srcComponent() == 1, since=since, timeout=5
    )
    return int(ack.result)


async def _until(condition: Callable[[], bool], timeout_s: float) -> None:
    """Wait for a state of the bridge (its counters have no event to wait on)."""
    async with asyncio.timeout(timeout_s):
        while not condition():  # noqa: ASYNC110 (polling read-only counters of the code under test)
            await asyncio.sleep(0.02)


def _reached(gcs: GroundStation, since: int = 0) -> list[int]:
    return [m.seq for m in gcs.of_type("MISSION_ITEM_REACHED", since) if m.get_srcComponent() == 191]


def _deliveries(sub: Subscriber, bridge: MqttBridge) -> list[dict[str, Any]]:
    return [m.json() for m in sub.on(bridge.topics.events)]


def _events(sub: Subscriber, bridge: MqttBridge) -> list[dict[str, Any]]:
    """The events as a consumer keeps them: the first delivery of each ``bridge_seq``."""
    seen: dict[int, dict[str, Any]] = {}
    for event in _deliveries(sub, bridge):
        seen.setdefault(event["bridge_seq"], event)
    return list(seen.values())


def _targets(sub: Subscriber, bridge: MqttBridge) -> list[int]:
    return [e["seq"] for e in _events(sub, bridge) if e.get("kind") == "target_reached"]


@pytest.mark.timeout(240)
async def test_a_broker_outage_mid_mission_leaves_control_alone_and_delivers_each_event_once(
    nsb_sim_factory: Callable[..., Any], mosquitto_broker: Mosquitto, tmp_path: Path
) -> None:
    broker = mosquitto_broker
    sim = nsb_sim_factory(lockstep=True, plan=SCENARIO / "mission.plan")
    gcs = GroundStation()
    gcs_port = await gcs.open()
    mqtt = MqttConfig.from_url(broker.url, vessel_id="boat", **FAST)
    config = CompanionConfig(
        fc=sim.client_endpoint,
        gcs=(f"udpout:127.0.0.1:{gcs_port}",),
        values=ParamValues(COMPONENT_SPECS),
        state_dir=tmp_path,
        mqtt=(mqtt,),
    )
    stop = asyncio.Event()
    ready: asyncio.Future[Companion] = asyncio.get_running_loop().create_future()

    async def heartbeats() -> None:  # a ground station heartbeats at 1 Hz, as QGC does
        while True:
            gcs.heartbeat()
            await asyncio.sleep(1.0)

    # A persistent session: the broker (persistence on) keeps the subscription and queues what arrives for
    # it across its own restart, so the subscriber sees everything the broker ever accepted.
    async with Subscriber(broker.host, broker.port, "nsb/#", persistent=True) as sub:
        task = asyncio.create_task(run(config, ready=ready.set_result, stop=stop))
        beat = asyncio.create_task(heartbeats())
        try:
            app = await asyncio.wait_for(ready, 10)
            bridge = app.bridges[0]
            await gcs.wait_for(lambda: "Mission: 22 targets, 5 zones" in gcs.texts(), timeout=30)
            async with asyncio.timeout(30):
                while await _command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) != 0:  # noqa: ASYNC110
                    await asyncio.sleep(0.5)  # pre-arm checks (GPS fix) clear on their own
            assert await _command(gcs, mavlink.MAV_CMD_MISSION_START, 0.0, 0.0) == 0

            await gcs.wait_for(lambda: len(_reached(gcs)) >= 1, timeout=90)
            await sub.wait_until(lambda: len(_targets(sub, bridge)) >= 1, timeout_s=10)
            await _until(lambda: bridge.events_pending == 0, 5)  # nothing in flight when the broker goes
            broker.stop()
            down_unix_s = time.time()
            await _until(lambda: not bridge.is_connected, 5)
            at_stop = len(gcs.received)
            reached_before = len(_reached(gcs))

            await gcs.wait_for(lambda: len(_reached(gcs)) >= reached_before + OUTAGE_TARGETS, timeout=120)
            assert not bridge.is_connected
            during = _reached(gcs, at_stop)
            internals = [m for m in gcs.of_type("NAMED_VALUE_FLOAT", at_stop) if m.name == "U_NSB"]
            pending = bridge.events_pending
            assert pending >= OUTAGE_TARGETS  # the targets' events (and their STATUSTEXTs) wait in the buffer
            assert not any(t.startswith(("Position lost", "Heading lost", "Contact")) for t in gcs.texts(at_stop))

            broker.start()  # same port, same persisted sessions
            up_unix_s = time.time()
            await _until(lambda: bridge.is_connected and bridge.events_pending == 0, 15)
        finally:
            beat.cancel()
            stop.set()
            await asyncio.wait_for(task, 15)
            gcs.close()
            sim.stop()
        reached_all = list(dict.fromkeys(_reached(gcs)))
        await sub.wait_until(lambda: sub.on(bridge.topics.status)[-1].payload == b"offline")
        await sub.wait_until(lambda: len(_targets(sub, bridge)) >= len(reached_all))

    # control went on: targets reached and internals streamed while the broker was down
    assert len(during) >= OUTAGE_TARGETS
    assert len(internals) >= 10
    # every event, in order, none lost: the bridge numbers them 1, 2, 3 ...
    events = _events(sub, bridge)
    seqs = [e["bridge_seq"] for e in events]
    assert seqs == list(range(1, len(seqs) + 1)), seqs
    # ... and a repeat only of what was in flight when the broker stopped: each event at most twice, the
    # repeats queued before the broker came back, and the deliveries still in order
    deliveries = _deliveries(sub, bridge)
    delivered = [e["bridge_seq"] for e in deliveries]
    repeated = {s for s in delivered if delivered.count(s) > 1}
    assert all(delivered.count(s) == 2 for s in repeated), delivered
    assert all(e["bridge_unix_s"] <= up_unix_s for e in events if e["bridge_seq"] in repeated), delivered
    assert len(repeated) <= 2, delivered  # the bridge's one PUBLISH in flight, the broker's one to the subscriber
    assert all(a <= b for a, b in itertools.pairwise(delivered)), delivered
    assert len(seqs) == bridge.events_published
    assert bridge.events_dropped == 0
    assert bridge.connections == 2
    # the targets on MQTT are the targets the ground station saw, each once, in order
    assert _targets(sub, bridge) == reached_all
    # the events of the outage were queued while it lasted and delivered after it
    queued_in_outage = [e for e in events if down_unix_s <= e["bridge_unix_s"] <= up_unix_s]
    assert len([e for e in queued_in_outage if e["kind"] == "target_reached"]) >= OUTAGE_TARGETS
    assert len(queued_in_outage) >= pending
