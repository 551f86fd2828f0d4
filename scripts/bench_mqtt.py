#!/usr/bin/env python3
"""Cost of the MQTT bridge on the control loop, and event delivery after an outage.

Measures, per call, the synchronous ``publish_state`` / ``publish_internals`` / ``publish_event``
(what the control loop pays) with typical payloads, (a) on a bridge that never connects and (b)
on a bridge connected to a real mosquitto on loopback while its background tasks publish; then
``to_json`` of a state (paid by the bridge task at <= state_rate_hz, not by the caller); then how
fast a backlog of buffered events drains once the broker returns.

Usage: .venv/bin/python scripts/bench_mqtt.py [--calls N] [--backlog N]
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import math
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from companion.mqtt import MqttBridge, MqttConfig, to_json  # noqa: E402

STATE = {
    "time_s": 123.4,
    "lat_deg": 34.0731234,
    "lon_deg": -118.2606789,
    "north_m": 12.5,
    "east_m": -40.25,
    "heading_rad": 1.234,
    "course_rad": 1.301,
    "speed_m_s": 1.05,
    "yaw_rate_rad_s": 0.02,
    "armed": True,
    "mode": "AUTO",
    "target_seq": 7,
}
INTERNALS = {
    "U_NSB": 1.2,
    "CHI_NSB": 1.25,
    "U": 1.05,
    "CHI": 1.3,
    "E_CHI": -0.05,
    "E_U": 0.15,
    "TASKS": ("obstacle", "target"),
    "phase": "TRANSIT",
    "distance_to_target_m": 23.4,
    "escape": False,
}
EVENT = {"kind": "target_reached", "time_s": 123.4, "seq": 7, "detail": "Target 5/22 reached (seq 7)"}


def _stats(name: str, samples_ns: list[int]) -> None:
    samples_ns.sort()
    p50 = samples_ns[len(samples_ns) // 2] / 1000
    p99 = samples_ns[math.ceil(0.99 * len(samples_ns)) - 1] / 1000
    mean = statistics.fmean(samples_ns) / 1000
    worst = samples_ns[-1] / 1000
    print(f"  {name:<28} p50 {p50:6.2f} us   p99 {p99:6.2f} us   mean {mean:6.2f} us   max {worst:7.1f} us")


def _time_calls(bridge: MqttBridge, calls: int) -> dict[str, list[int]]:
    clock = time.perf_counter_ns
    out: dict[str, list[int]] = {"publish_state": [], "publish_internals": [], "publish_event": []}
    for _ in range(calls):
        t0 = clock()
        bridge.publish_state(STATE)
        t1 = clock()
        bridge.publish_internals(INTERNALS)
        t2 = clock()
        bridge.publish_event(EVENT)
        t3 = clock()
        out["publish_state"].append(t1 - t0)
        out["publish_internals"].append(t2 - t1)
        out["publish_event"].append(t3 - t2)
    return out


async def _until(condition: Callable[[], bool], poll_s: float = 0.001) -> None:
    while not condition():  # noqa: ASYNC110 (the bridge's counters have no event to wait on)
        await asyncio.sleep(poll_s)


async def _connected(calls: int, backlog: int) -> None:
    from tests.companion_logs.broker import Mosquitto  # noqa: PLC0415 (needs the broker only here)

    with tempfile.TemporaryDirectory() as tmp, Mosquitto(Path(tmp)) as broker:
        config = MqttConfig.from_url(broker.url, state_rate_hz=10.0, event_buffer=max(backlog, 1000))
        bridge = MqttBridge(config)
        task = asyncio.create_task(bridge.run())
        try:
            await _until(lambda: bridge.is_connected)
            samples: dict[str, list[int]] = {"publish_state": [], "publish_internals": [], "publish_event": []}
            for _ in range(calls // 100):
                for key, values in _time_calls(bridge, 100).items():
                    samples[key].extend(values)
                await asyncio.sleep(0)  # let the bridge publish, as a control loop would between steps
            print(f"(b) connected to mosquitto on loopback, {len(samples['publish_state'])} calls each:")
            for key, values in samples.items():
                _stats(key, values)
            await _until(lambda: bridge.events_pending == 0)

            broker.stop()
            await _until(lambda: not bridge.is_connected)
            for _ in range(backlog):
                bridge.publish_event(EVENT)
            before = bridge.events_published
            loop = asyncio.get_running_loop()
            start = loop.time()
            broker.start()
            await _until(lambda: bridge.events_pending == 0)
            elapsed = loop.time() - start
            delivered = bridge.events_published - before
            print(
                f"(d) {delivered} events buffered during an outage delivered in {elapsed * 1000:.0f} ms after the "
                f"broker restart (incl. reconnect back-off): {delivered / elapsed:.0f} events/s"
            )
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000)
    parser.add_argument("--backlog", type=int, default=1000)
    args = parser.parse_args()

    bridge = MqttBridge(MqttConfig(host="127.0.0.1", port=1, event_buffer=1000))
    print(f"(a) never-connected bridge (event buffer full after 1000: drop path), {args.calls} calls each:")
    for key, values in _time_calls(bridge, args.calls).items():
        _stats(key, values)

    clock = time.perf_counter_ns
    samples = []
    for _ in range(args.calls):
        t0 = clock()
        to_json(STATE)
        samples.append(clock() - t0)
    print("(c) bridge task, per state message:")
    _stats("to_json(state)", samples)

    asyncio.run(_connected(args.calls, args.backlog))


if __name__ == "__main__":
    main()
