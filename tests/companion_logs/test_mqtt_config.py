"""MqttConfig.from_url, config validation and the strict JSON encoding (no broker needed)."""

from __future__ import annotations

import enum
import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.mqtt import MqttBridge, MqttConfig, Topics, to_json
from guidance.types import Event, EventKind

pytestmark = pytest.mark.timeout(30)


def _strict(data: bytes) -> object:
    def refuse(token: str) -> None:
        raise AssertionError(f"non-standard JSON token {token}")

    return json.loads(data, parse_constant=refuse)


# -- URLs -------------------------------------------------------------------------------------------
def test_full_url() -> None:
    config = MqttConfig.from_url("mqtt://pilot:p%40ss%3Aword@broker.lan:1884?vessel_id=b2&topic_prefix=fleet/nsb")
    assert (config.host, config.port, config.tls) == ("broker.lan", 1884, False)
    assert (config.username, config.password) == ("pilot", "p@ss:word")
    assert Topics.of(config).state == "fleet/nsb/b2/state"
    assert "p@ss" not in repr(config)


def test_defaults_and_overrides() -> None:
    plain = MqttConfig.from_url("mqtt://localhost")
    assert (plain.port, plain.tls, plain.username, plain.password) == (1883, False, None, None)
    assert Topics.of(plain) == Topics("nsb/boat/status", "nsb/boat/state", "nsb/boat/internals", "nsb/boat/events")
    secure = MqttConfig.from_url("MQTTS://[::1]/?state_rate_hz=5&event_buffer=10", vessel_id="x")
    assert (secure.host, secure.port, secure.tls) == ("::1", 8883, True)
    assert (secure.state_rate_hz, secure.event_buffer, secure.vessel_id) == (5.0, 10, "x")
    assert secure.address == "[::1]:8883"


@pytest.mark.parametrize(
    ("url", "part"),
    [
        ("http://host:1883", "scheme 'http'"),
        ("host:1883", "scheme"),
        ("mqtt://:1883", "host is missing"),
        ("mqtt://user:pw@", "host is missing"),
        ("mqtt://host:abc", "port 'abc'"),
        ("mqtt://host:70000", "port '70000'"),
        ("mqtt://host:0", "port 0"),
        ("mqtt://host/topic", "path '/topic'"),
        ("mqtt://host?colour=red", "query key 'colour'"),
        ("mqtt://host?state_rate_hz=fast", "query key 'state_rate_hz': 'fast'"),
        ("mqtt://host?state_rate_hz=0", "state_rate_hz 0.0"),
        ("mqtt://host?vessel_id=a/b", "vessel_id 'a/b'"),
        ("mqtt://host?ca_file=/x.pem", "ca_file: given but TLS is off"),
        ("mqtt://host#frag", "fragment"),
    ],
)
def test_bad_url_names_the_part(url: str, part: str) -> None:
    with pytest.raises(ValueError, match="MQTT URL") as info:
        MqttConfig.from_url(url)
    assert part in str(info.value)


def test_password_never_echoed() -> None:
    with pytest.raises(ValueError, match="port") as info:
        MqttConfig.from_url("mqtt://pilot:topsecret@host:nope")
    assert "topsecret" not in str(info.value)
    assert "pilot:***@" in str(info.value)


def test_unknown_override_is_a_type_error() -> None:
    with pytest.raises(TypeError, match="colour"):
        MqttConfig.from_url("mqtt://host", colour="red")


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"host": ""}, "host"),
        ({"host": "h", "port": 0}, "port"),
        ({"host": "h", "password": "x"}, "password: given without a username"),
        ({"host": "h", "event_buffer": 0}, "event_buffer"),
        ({"host": "h", "state_rate_hz": math.nan}, "state_rate_hz"),
        ({"host": "h", "reconnect_min_s": 1.0, "reconnect_max_s": 0.5}, "reconnect_max_s"),
        ({"host": "h", "topic_prefix": "a//b"}, "topic_prefix"),
        ({"host": "h", "topic_prefix": "nsb/#"}, "topic_prefix"),
        ({"host": "h", "tls": True, "key_file": "k.pem"}, "key_file: given without a cert_file"),
    ],
)
def test_bad_config_names_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ValueError, match="MQTT config") as info:
        MqttConfig(**kwargs)  # type: ignore[arg-type]
    assert field in str(info.value)


def test_missing_tls_files_are_named(tmp_path: Path) -> None:
    missing = tmp_path / "nope-ca.pem"
    with pytest.raises(ValueError, match=r"nope-ca\.pem"):
        MqttBridge(MqttConfig(host="h", tls=True, ca_file=str(missing)))
    garbage = tmp_path / "garbage.pem"
    garbage.write_text("not a certificate\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"cert_file .*garbage\.pem"):
        MqttBridge(MqttConfig(host="h", tls=True, cert_file=str(garbage)))


# -- JSON -------------------------------------------------------------------------------------------
def test_non_finite_floats_become_null() -> None:
    data = to_json({"a": math.nan, "b": [math.inf, -math.inf, 1.5], "c": {"d": np.float32("nan")}})
    assert _strict(data) == {"a": None, "b": [None, None, 1.5], "c": {"d": None}}
    assert b"NaN" not in data
    assert b"Infinity" not in data


class _Colour(enum.Enum):
    RED = "red"
    BLUE = (0, 0, 255)


def test_rich_values_become_plain_json() -> None:
    event = Event(EventKind.TARGET_REACHED, 12.5, seq=7, detail="Target 5/22 reached (seq 7)")
    value = {
        "event": event,
        "tasks": ("obstacle", "target"),
        "visited": frozenset({3, 1, 2}),
        "colours": [_Colour.RED, _Colour.BLUE],
        "np_int": np.int64(4),
        "np_array": np.array([1.0, np.nan]),
        "np_bool": np.bool_(True),
        "raw": b"\x01\xff",
        "path": Path("/tmp/x"),
        3: "int key",
        _Colour.RED: "enum key",
    }
    assert _strict(to_json(value)) == {
        "event": {"kind": "target_reached", "time_s": 12.5, "seq": 7, "detail": "Target 5/22 reached (seq 7)"},
        "tasks": ["obstacle", "target"],
        "visited": [1, 2, 3],
        "colours": ["red", "BLUE"],
        "np_int": 4,
        "np_array": [1.0, None],
        "np_bool": True,
        "raw": "01ff",
        "path": "/tmp/x",
        "3": "int key",
        "red": "enum key",
    }


def test_self_referencing_value_does_not_recurse_forever() -> None:
    loop: list[object] = []
    loop.append(loop)
    assert isinstance(_strict(to_json(loop)), list)


# -- the control-loop side without any broker ---------------------------------------------------
@pytest.mark.timeout(10)
def test_publish_on_a_never_connected_bridge_neither_blocks_nor_raises() -> None:
    # No event loop is running at all: the publish_* calls must still just store and return.
    bridge = MqttBridge(MqttConfig(host="127.0.0.1", port=1, event_buffer=100))
    for i in range(1000):
        bridge.publish_state({"i": i, "x": math.nan})
        bridge.publish_internals({"U_NSB": 1.0, "TASKS": ("target",)})
        bridge.publish_event({"kind": "target_reached", "seq": i})
    assert not bridge.is_connected
    assert bridge.events_pending == 100
    assert bridge.events_dropped == 900
    assert bridge.events_published == 0
    assert bridge.encode_failures == 0


def test_unencodable_event_is_not_raised_into_the_caller() -> None:
    class Hostile:
        def __str__(self) -> str:
            raise RuntimeError("no")

    bridge = MqttBridge(MqttConfig(host="127.0.0.1"))
    bridge.publish_event({"bad": Hostile()})  # encoded later by the bridge task (see test_mqtt.py)
    bridge.publish_event({"fine": 1})
    assert bridge.events_pending == 2
    with pytest.raises(RuntimeError, match="no"):
        to_json({"bad": Hostile()})
