"""The MQTT bridge against a real mosquitto, checked by an independent aiomqtt subscriber."""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import os
import ssl
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from urllib.parse import quote

import pytest

from companion.mqtt import STATUS_OFFLINE, STATUS_ONLINE, MqttBridge, MqttConfig
from guidance.types import Event, EventKind
from tests.companion_logs.broker import AUTH_PASSWORD, AUTH_USER, Mosquitto, free_port
from tests.companion_logs.subscriber import Subscriber, running

pytestmark = pytest.mark.integration

FAST = {"reconnect_min_s": 0.02, "reconnect_max_s": 0.2, "keepalive_s": 5, "connect_timeout_s": 2.0}
ROOT = Path(__file__).resolve().parents[2]


def _bridge(broker: Mosquitto, vessel_id: str = "boat", **overrides: object) -> MqttBridge:
    return MqttBridge(MqttConfig.from_url(broker.url, vessel_id=vessel_id, **{**FAST, **overrides}))


def _event_seqs(sub: Subscriber, topic: str) -> list[int]:
    return [m.json()["bridge_seq"] for m in sub.on(topic) if "bridge_seq" in m.json()]


@pytest.mark.timeout(20)
async def test_subscriber_receives_state_internals_events_and_status(mosquitto_broker: Mosquitto) -> None:
    async with Subscriber(mosquitto_broker.host, mosquitto_broker.port, "nsb/#") as sub:
        bridge = _bridge(mosquitto_broker, state_rate_hz=50.0)
        topics = bridge.topics
        async with running(bridge):
            await sub.wait_until(lambda: bool(sub.on(topics.status)))
            bridge.publish_state({"lat_deg": 34.0731, "lon_deg": -118.2606, "heading_rad": math.nan, "armed": True})
            bridge.publish_internals({"U_NSB": 1.2, "CHI_NSB": -0.5, "TASKS": ("obstacle", "target")})
            bridge.publish_event({"kind": "avoidance_on", "zone": "fountain", "time_s": 3.5})
            bridge.publish_event(dataclasses.asdict(Event(EventKind.TARGET_REACHED, 4.0, seq=7, detail="5/22")))
            await sub.wait_until(
                lambda: bool(sub.on(topics.state) and sub.on(topics.internals)) and len(sub.on(topics.events)) == 2
            )
        await sub.wait_until(lambda: sub.on(topics.status)[-1].payload == STATUS_OFFLINE.encode())
    assert [m.payload for m in sub.on(topics.status)] == [STATUS_ONLINE.encode(), STATUS_OFFLINE.encode()]
    assert sub.on(topics.state)[0].json() == {
        "lat_deg": 34.0731,
        "lon_deg": -118.2606,
        "heading_rad": None,
        "armed": True,
    }
    assert sub.on(topics.internals)[0].json() == {"U_NSB": 1.2, "CHI_NSB": -0.5, "TASKS": ["obstacle", "target"]}
    first, second = (m.json() for m in sub.on(topics.events))
    assert isinstance(first.pop("bridge_unix_s"), float)
    assert first == {"kind": "avoidance_on", "zone": "fountain", "time_s": 3.5, "bridge_seq": 1}
    del second["bridge_unix_s"]
    assert second == {"kind": "target_reached", "time_s": 4.0, "seq": 7, "detail": "5/22", "bridge_seq": 2}
    assert bridge.events_published == 2
    assert bridge.events_pending == 0


@pytest.mark.timeout(20)
async def test_status_is_retained_for_late_subscribers(mosquitto_broker: Mosquitto) -> None:
    host, port = mosquitto_broker.host, mosquitto_broker.port
    bridge = _bridge(mosquitto_broker)
    async with running(bridge):
        async with Subscriber(host, port, bridge.topics.status) as first:  # live or retained: online is out
            await first.wait_until(lambda: any(m.payload == b"online" for m in first.received))
        async with Subscriber(host, port, bridge.topics.status) as late:
            await late.wait_until(lambda: bool(late.received))
        assert late.received[0].retain
        assert late.received[0].payload == b"online"
    async with Subscriber(host, port, bridge.topics.status) as later:
        await later.wait_until(lambda: bool(later.received))
    assert later.received[0].retain
    assert later.received[0].payload == b"offline"


@pytest.mark.timeout(20)
async def test_shutdown_delivers_buffered_events_before_offline(mosquitto_broker: Mosquitto) -> None:
    bridge = _bridge(mosquitto_broker)
    async with Subscriber(mosquitto_broker.host, mosquitto_broker.port, "nsb/#") as sub:
        async with running(bridge):
            await sub.wait_until(lambda: bool(sub.on(bridge.topics.status)))
            for n in range(50):  # no await until the cancel: only the shutdown path can send these
                bridge.publish_event({"kind": "last_words", "n": n})
        await sub.wait_until(lambda: sub.received[-1].payload == b"offline")
    assert [m.json()["n"] for m in sub.on(bridge.topics.events)] == list(range(50))
    assert bridge.events_pending == 0


@pytest.mark.timeout(20)
async def test_events_published_while_broker_is_down_arrive_in_order_after_restart(
    mosquitto_broker: Mosquitto,
) -> None:
    host, port = mosquitto_broker.host, mosquitto_broker.port
    bridge = _bridge(mosquitto_broker)
    events = bridge.topics.events
    # A persistent session: the broker (persistence on) keeps the subscription and queues QoS 1
    # messages for it while it is away, across the broker restart.
    async with Subscriber(host, port, "nsb/#", persistent=True) as sub, running(bridge):
        await sub.wait_until(lambda: bool(sub.on(bridge.topics.status)))
        bridge.publish_event({"kind": "before", "n": 0})
        await sub.wait_until(lambda: len(sub.on(events)) == 1)

        mosquitto_broker.stop()
        await asyncio.wait_for(_until(lambda: not bridge.is_connected), 5)
        for n in range(1, 31):
            bridge.publish_event({"kind": "during_outage", "n": n})
            bridge.publish_state({"n": n})  # latest-value: must not pile up
        assert bridge.events_pending == 30

        mosquitto_broker.start()  # same port, same persisted sessions
        await sub.wait_until(lambda: len(set(_event_seqs(sub, events))) == 31, timeout_s=10)
        bridge.publish_event({"kind": "after", "n": 31})
        await sub.wait_until(lambda: 32 in _event_seqs(sub, events))
    seqs = _event_seqs(sub, events)
    assert sorted(set(seqs)) == list(range(1, 33))
    assert seqs == sorted(seqs), "events out of order"  # QoS 1 may repeat one, never reorder
    ns = [m.json()["n"] for m in sub.on(events)]
    assert list(dict.fromkeys(ns)) == list(range(32))
    assert bridge.connections == 2
    assert bridge.events_pending == 0
    assert bridge.events_dropped == 0


async def _until(condition: Callable[[], bool], poll_s: float = 0.01) -> None:
    """Wait for a state of the bridge (its counters have no event to wait on)."""
    while not condition():  # noqa: ASYNC110 (polling read-only counters of the code under test)
        await asyncio.sleep(poll_s)


@pytest.mark.timeout(20)
async def test_full_buffer_drops_oldest_and_reports_the_count(mosquitto_broker: Mosquitto) -> None:
    bridge = _bridge(mosquitto_broker, event_buffer=5)
    for n in range(12):  # before run(): nothing can be delivered yet
        bridge.publish_event({"kind": "queued", "n": n})
    assert (bridge.events_pending, bridge.events_dropped) == (5, 7)
    async with (
        Subscriber(mosquitto_broker.host, mosquitto_broker.port, bridge.topics.events) as sub,
        running(bridge),
    ):
        await sub.wait_until(lambda: len(sub.received) == 6)
    payloads = [m.json() for m in sub.received]
    assert payloads[0] == {"kind": "events_dropped", "dropped": 7, "dropped_total": 7}
    assert [p["n"] for p in payloads[1:]] == [7, 8, 9, 10, 11]
    assert [p["bridge_seq"] for p in payloads[1:]] == [8, 9, 10, 11, 12]


@pytest.mark.timeout(20)
async def test_unencodable_values_are_skipped_not_fatal(mosquitto_broker: Mosquitto) -> None:
    class Hostile:
        def __str__(self) -> str:
            raise RuntimeError("no")

    bridge = _bridge(mosquitto_broker, state_rate_hz=100.0)
    bridge.publish_event({"kind": "poison", "value": Hostile()})
    bridge.publish_event({"kind": "fine"})
    bridge.publish_state({"value": Hostile()})
    async with (
        Subscriber(mosquitto_broker.host, mosquitto_broker.port, "nsb/#") as sub,
        running(bridge),
    ):
        await sub.wait_until(lambda: bool(sub.on(bridge.topics.events)))
        bridge.publish_state({"value": 1})
        await sub.wait_until(lambda: bool(sub.on(bridge.topics.state)))
    assert [m.json()["kind"] for m in sub.on(bridge.topics.events)] == ["fine"]
    assert [m.json() for m in sub.on(bridge.topics.state)] == [{"value": 1}]
    assert bridge.encode_failures == 2
    assert bridge.connections == 1  # the session survived


@pytest.mark.timeout(20)
async def test_state_is_rate_limited_and_latest_wins(mosquitto_broker: Mosquitto) -> None:
    rate_hz = 10.0
    bridge = _bridge(mosquitto_broker, state_rate_hz=rate_hz)
    topics = bridge.topics
    loop = asyncio.get_running_loop()
    async with Subscriber(mosquitto_broker.host, mosquitto_broker.port, "nsb/#") as sub, running(bridge):
        await sub.wait_until(lambda: bool(sub.on(topics.status)))
        start_s = loop.time()
        n = 0
        while loop.time() - start_s < 0.5:  # a 200 Hz producer for half a second
            n += 1
            bridge.publish_state({"n": n})
            bridge.publish_internals({"n": n})
            await asyncio.sleep(0.005)
        elapsed_s = loop.time() - start_s
        await sub.wait_until(lambda: sub.on(topics.state)[-1].json()["n"] == n)
        await sub.wait_until(lambda: sub.on(topics.internals)[-1].json()["n"] == n)
    for topic in (topics.state, topics.internals):
        values = [m.json()["n"] for m in sub.on(topic)]
        assert values == sorted(values)
        assert values[-1] == n  # the latest value is never lost
        # at most one message per period (+1 for the first and +1 for the final catch-up)
        assert 2 <= len(values) <= math.floor(elapsed_s * rate_hz) + 2, (len(values), elapsed_s)
    assert n > 50


@pytest.mark.timeout(20)
async def test_unreachable_broker_never_blocks_the_publishers(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.DEBUG, logger="companion.mqtt")
    port = free_port()  # nobody listens there
    bridge = MqttBridge(MqttConfig(host="127.0.0.1", port=port, **FAST))  # type: ignore[arg-type]
    async with running(bridge):
        for i in range(200):  # while the bridge keeps failing to connect (cost: scripts/bench_mqtt.py)
            bridge.publish_state({"i": i})
            bridge.publish_event({"i": i})
            await asyncio.sleep(0)
        await _until(lambda: bridge.connect_failures >= 3)
    assert not bridge.is_connected
    assert bridge.events_pending == 200
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1, warnings  # the first failure; the rest are counted at DEBUG
    assert f"127.0.0.1:{port}" in warnings[0]
    assert "refused" in warnings[0].lower()


@pytest.mark.timeout(20)
async def test_credentials(mosquitto_auth_broker: Mosquitto, caplog: pytest.LogCaptureFixture) -> None:
    broker = mosquitto_auth_broker
    url = f"mqtt://{AUTH_USER}:{quote(AUTH_PASSWORD, safe='')}@{broker.host}:{broker.port}"
    good = MqttBridge(MqttConfig.from_url(url, **FAST))
    async with (
        Subscriber(broker.host, broker.port, "nsb/#", username=AUTH_USER, password=AUTH_PASSWORD) as sub,
        running(good),
    ):
        good.publish_event({"kind": "hello"})
        await sub.wait_until(lambda: bool(sub.on(good.topics.events)))
    assert sub.on(good.topics.events)[0].json()["kind"] == "hello"

    caplog.set_level(logging.WARNING, logger="companion.mqtt")
    bad = MqttBridge(MqttConfig.from_url(f"mqtt://{AUTH_USER}:wrong@{broker.host}:{broker.port}", **FAST))
    anonymous = _bridge(broker)
    async with running(bad), running(anonymous):
        await _until(lambda: bad.connect_failures >= 2 and anonymous.connect_failures >= 2)
    assert bad.connections == anonymous.connections == 0
    warnings = " ".join(r.getMessage() for r in caplog.records)
    assert "not authori" in warnings.lower(), warnings
    assert "wrong" not in warnings


@pytest.mark.timeout(20)
async def test_tls_with_client_certificate(mosquitto_tls_broker: Mosquitto) -> None:
    broker = mosquitto_tls_broker
    tls = broker.tls
    assert tls is not None
    context = ssl.create_default_context(cafile=str(tls.ca_file))
    context.load_cert_chain(str(tls.client_cert), str(tls.client_key))
    url = f"{broker.url}?ca_file={tls.ca_file}&cert_file={tls.client_cert}&key_file={tls.client_key}"
    bridge = MqttBridge(MqttConfig.from_url(url, **FAST))
    # TLS 1.3: the broker rejects the missing client certificate after the handshake, so the
    # bridge only notices when the CONNACK does not come (connect_timeout_s).
    no_client_cert = MqttBridge(
        MqttConfig.from_url(broker.url, ca_file=str(tls.ca_file), **{**FAST, "connect_timeout_s": 0.3})
    )
    wrong_ca = MqttBridge(MqttConfig.from_url(broker.url, **FAST))  # system CAs do not know the test CA
    async with (
        Subscriber(broker.host, broker.port, "nsb/#", tls_context=context) as sub,
        running(bridge),
        running(no_client_cert),
        running(wrong_ca),
    ):
        bridge.publish_event({"kind": "over_tls"})
        await sub.wait_until(lambda: bool(sub.on(bridge.topics.events)))
        await _until(lambda: no_client_cert.connect_failures >= 1 and wrong_ca.connect_failures >= 1)
    assert sub.on(bridge.topics.events)[0].json()["kind"] == "over_tls"
    assert bridge.connections == 1
    assert no_client_cert.connections == wrong_ca.connections == 0


_DOOMED = textwrap.dedent(
    """
    import asyncio, sys
    from companion.mqtt import MqttBridge, MqttConfig
    asyncio.run(MqttBridge(MqttConfig.from_url(sys.argv[1], vessel_id="doomed")).run())
    """
)


@pytest.mark.timeout(30)
async def test_will_says_offline_when_the_bridge_dies(mosquitto_broker: Mosquitto) -> None:
    status = "nsb/doomed/status"
    async with Subscriber(mosquitto_broker.host, mosquitto_broker.port, status) as sub:
        process = await asyncio.create_subprocess_exec(
            sys.executable,
            "-c",
            _DOOMED,
            mosquitto_broker.url,
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            stdout=asyncio.subprocess.DEVNULL,
            stderr=asyncio.subprocess.DEVNULL,
        )
        try:
            await sub.wait_until(lambda: [m.payload for m in sub.received] == [b"online"], timeout_s=20)
        finally:
            process.kill()  # no goodbye: only the broker's will can tell
            await process.wait()
        await sub.wait_until(lambda: len(sub.received) == 2)
    assert sub.received[1].payload == b"offline"
