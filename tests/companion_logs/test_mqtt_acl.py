"""The MQTT bridge against a mosquitto with a password file and an ACL (issue 9).

The broker (``mosquitto_acl_broker``) lets the boat's user publish only under ``nsb/boat/`` and the
dashboard's user only read ``nsb/#``; an independent aiomqtt subscriber logged in as the dashboard sees what
the broker accepted. Over MQTT 5.0 (the bridge's default) mosquitto answers a refused QoS 1 publish with a
PUBACK carrying "Not authorized" (0x87); the bridge counts and logs it, drops that event and stays
connected. Over 3.1.1 the same broker drops the publish without a word (shown below, as the reason 5.0 is
the default).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable
from urllib.parse import quote

import pytest

from companion.mqtt import MqttBridge, MqttConfig
from tests.companion_logs.broker import AUTH_PASSWORD, AUTH_USER, DASHBOARD_PASSWORD, DASHBOARD_USER, Mosquitto
from tests.companion_logs.subscriber import Subscriber, running

pytestmark = pytest.mark.integration

FAST = {"reconnect_min_s": 0.02, "reconnect_max_s": 0.2, "keepalive_s": 5, "connect_timeout_s": 2.0}


def _boat(
    broker: Mosquitto, vessel_id: str = AUTH_USER, password: str = AUTH_PASSWORD, **options: object
) -> MqttBridge:
    url = f"mqtt://{AUTH_USER}:{quote(password, safe='')}@{broker.host}:{broker.port}"
    return MqttBridge(MqttConfig.from_url(url, vessel_id=vessel_id, **{**FAST, **options}))


def _dashboard(broker: Mosquitto) -> Subscriber:
    return Subscriber(broker.host, broker.port, "nsb/#", username=DASHBOARD_USER, password=DASHBOARD_PASSWORD)


async def _until(condition: Callable[[], bool], timeout_s: float = 5.0) -> None:
    """Wait for a state of the bridge (its counters have no event to wait on)."""
    async with asyncio.timeout(timeout_s):
        while not condition():  # noqa: ASYNC110 (polling read-only counters of the code under test)
            await asyncio.sleep(0.01)


@pytest.mark.timeout(30)
async def test_the_boat_publishes_under_its_prefix_and_a_publish_outside_is_refused_and_counted(
    mosquitto_acl_broker: Mosquitto, caplog: pytest.LogCaptureFixture
) -> None:
    broker = mosquitto_acl_broker
    caplog.set_level(logging.WARNING, logger="companion.mqtt")
    boat = _boat(broker, state_rate_hz=50.0)
    stray = _boat(broker, vessel_id="other")  # the same user, a vessel id its ACL does not cover: nsb/other/...
    async with _dashboard(broker) as dash, running(boat), running(stray):
        await dash.wait_until(lambda: bool(dash.on(boat.topics.status)))
        boat.publish_state({"lat_deg": 34.0731, "armed": True})
        boat.publish_internals({"U_NSB": 1.2})
        boat.publish_event({"kind": "target_reached", "seq": 3})
        await dash.wait_until(
            lambda: bool(dash.on(boat.topics.state) and dash.on(boat.topics.internals) and dash.on(boat.topics.events))
        )
        await _until(lambda: stray.is_connected)
        for n in range(3):
            stray.publish_event({"kind": "outside_acl", "n": n})
        stray.publish_state({"lat_deg": 0.0})  # QoS 0: refused too, but no PUBACK to say so
        await _until(lambda: stray.events_refused == 3)
        boat.publish_event({"kind": "still_fine"})  # the refusals broke nothing
        await dash.wait_until(lambda: len(dash.on(boat.topics.events)) == 2)
        assert stray.is_connected
    assert [m.json()["kind"] for m in dash.on(boat.topics.events)] == ["target_reached", "still_fine"]
    assert dash.on(boat.topics.state)[0].json() == {"lat_deg": 34.0731, "armed": True}
    assert boat.publishes_refused == 0
    assert boat.events_published == 2
    # The stray bridge: online, three events and (on shutdown) offline refused; nothing reached the dashboard.
    assert not [m for m in dash.received if m.topic.startswith("nsb/other/")]
    assert stray.events_refused == 3
    assert stray.events_published == 0
    assert stray.events_pending == 0  # dropped, not retried forever
    assert stray.publishes_refused >= 4
    assert stray.connections == 1  # refused publishes are no reason to reconnect
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING and "refused" in r.getMessage()]
    assert len(warnings) == 1, warnings  # logged once, counted after that
    assert "nsb/other/status" in warnings[0]
    assert "Not authorized" in warnings[0]


@pytest.mark.timeout(30)
async def test_over_mqtt_3_1_1_the_broker_drops_a_refused_publish_silently(mosquitto_acl_broker: Mosquitto) -> None:
    """Why the bridge speaks 5.0 by default: with 3.1.1 the PUBACK says nothing, so the refusal goes uncounted."""
    broker = mosquitto_acl_broker
    stray = _boat(broker, vessel_id="other", protocol_level=4)
    async with _dashboard(broker) as dash, running(stray):
        stray.publish_event({"kind": "outside_acl"})
        await _until(lambda: stray.events_published == 1)
        marker = _boat(broker)  # a permitted publish after it: once it is in, the refused one would have been too
        async with running(marker):
            marker.publish_event({"kind": "marker"})
            await dash.wait_until(lambda: bool(dash.on(marker.topics.events)))
    assert not [m for m in dash.received if m.topic.startswith("nsb/other/")]
    assert stray.publishes_refused == 0


@pytest.mark.timeout(30)
async def test_the_acl_broker_refuses_anonymous_and_wrong_credentials(
    mosquitto_acl_broker: Mosquitto, caplog: pytest.LogCaptureFixture
) -> None:
    broker = mosquitto_acl_broker
    caplog.set_level(logging.WARNING, logger="companion.mqtt")
    wrong = _boat(broker, password="wrong")
    anonymous = MqttBridge(MqttConfig.from_url(broker.url, vessel_id=AUTH_USER, **FAST))
    async with _dashboard(broker) as dash, running(wrong), running(anonymous):
        wrong.publish_event({"kind": "should_not_arrive"})
        anonymous.publish_event({"kind": "should_not_arrive"})
        await _until(lambda: wrong.connect_failures >= 2 and anonymous.connect_failures >= 2)
    assert wrong.connections == anonymous.connections == 0
    assert wrong.events_pending == anonymous.events_pending == 1  # kept for when the credentials are fixed
    assert not [m for m in dash.received if m.topic.startswith(f"nsb/{AUTH_USER}/")]
    warnings = " ".join(r.getMessage() for r in caplog.records)
    assert "not authori" in warnings.lower(), warnings
    assert "wrong" not in warnings  # the password is never logged
