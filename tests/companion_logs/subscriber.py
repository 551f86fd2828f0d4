"""An outside MQTT client for tests: subscribes, records everything, reconnects across broker restarts."""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from typing import Any

import aiomqtt

from companion.mqtt import MqttBridge

__all__ = ["Received", "Subscriber", "running"]


@dataclass(frozen=True)
class Received:
    """One message as the subscriber saw it."""

    topic: str
    payload: bytes
    retain: bool

    def json(self) -> Any:
        """The payload parsed as strict JSON (NaN/Infinity tokens are an error)."""

        def refuse(token: str) -> None:
            msg = f"non-standard JSON token {token} in {self.payload!r}"
            raise ValueError(msg)

        return json.loads(self.payload, parse_constant=refuse)


@dataclass
class Subscriber:
    """Subscribes to ``topic`` on ``host:port`` (QoS 1) and keeps every message in ``received``.

    With ``persistent=True`` it uses a fixed client id and ``clean_session=False``, so a broker
    with persistence queues QoS 1 messages for it while it is away (e.g. across a broker restart).
    """

    host: str
    port: int
    topic: str = "#"
    persistent: bool = False
    identifier: str | None = None
    username: str | None = None
    password: str | None = None
    tls_context: Any = None
    received: list[Received] = field(default_factory=list)
    connections: int = 0
    _changed: asyncio.Event = field(default_factory=asyncio.Event)
    _task: asyncio.Task[None] | None = None

    async def _loop(self) -> None:
        while True:
            try:
                async with aiomqtt.Client(
                    self.host,
                    self.port,
                    identifier=self.identifier,
                    clean_session=not self.persistent,
                    username=self.username,
                    password=self.password,
                    tls_context=self.tls_context,
                    timeout=5,
                ) as client:
                    await client.subscribe(self.topic, qos=1)
                    self.connections += 1
                    self._changed.set()
                    async for message in client.messages:
                        payload = message.payload
                        data = payload if isinstance(payload, bytes) else str(payload).encode()
                        self.received.append(Received(str(message.topic), data, message.retain))
                        self._changed.set()
            except aiomqtt.MqttError:
                task = asyncio.current_task()
                if task is not None and task.cancelling():
                    # cancelled, and the client's disconnect failed on the way out: end, do not reconnect
                    raise asyncio.CancelledError from None
                await asyncio.sleep(0.02)

    async def __aenter__(self) -> Subscriber:
        if self.persistent and self.identifier is None:
            self.identifier = f"test-sub-{id(self)}"
        self._task = asyncio.create_task(self._loop(), name="test.subscriber")
        await self.wait_until(lambda: self.connections > 0)
        return self

    async def __aexit__(self, *exc: object) -> None:
        assert self._task is not None
        self._task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self._task

    async def wait_until(self, condition: Callable[[], bool], timeout_s: float = 5.0) -> None:
        """Wait until ``condition()`` holds (checked on each message or connection)."""
        async with asyncio.timeout(timeout_s):
            while not condition():
                self._changed.clear()
                await self._changed.wait()

    def on(self, topic: str) -> list[Received]:
        """Messages received on ``topic``."""
        return [m for m in self.received if m.topic == topic]


@contextlib.asynccontextmanager
async def running(bridge: MqttBridge) -> AsyncIterator[MqttBridge]:
    """Run ``bridge.run()`` as a task for the duration of the block, then cancel it."""
    task = asyncio.create_task(bridge.run(), name="test.mqtt-bridge")
    try:
        yield bridge
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
