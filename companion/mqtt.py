"""MQTT bridge: vessel state, guidance internals and events as JSON, for dashboards and fleet logs.

The bridge is a side channel. The control loop calls the synchronous ``publish_*`` methods, which
only store or queue a value and return (a few microseconds, never awaiting, never raising, whether
or not a broker is reachable). One task, :meth:`MqttBridge.run`, does all the network work with
aiomqtt: it connects, publishes, and reconnects with exponential back-off forever.

Topics (``P`` = ``{topic_prefix}/{vessel_id}``, e.g. ``nsb/boat``)
    ``P/status``
        ``online`` (retained, QoS 1) once connected; ``offline`` (retained, QoS 1) on a clean
        shutdown, and as the connection's will, so the broker publishes it if the bridge dies or
        loses its link without saying goodbye. Plain text, not JSON (as Home Assistant's
        availability topics).
    ``P/state``
        The latest mapping given to :meth:`MqttBridge.publish_state`, as a JSON object, QoS 0, at
        most ``state_rate_hz``. Values are never queued: a newer one replaces an unsent older one
        (a stale vessel state is worth less than none).
    ``P/internals``
        Same for :meth:`MqttBridge.publish_internals` (guidance internals), also at most
        ``state_rate_hz``.
    ``P/events``
        Every mapping given to :meth:`MqttBridge.publish_event`, in order, QoS 1, each as a JSON
        object with two keys added: ``bridge_seq`` (1, 2, 3 ... per bridge; gaps are drops, repeats
        are the at-least-once redelivery that QoS 1 allows) and ``bridge_unix_s`` (wall-clock time
        the event was queued, since it may be delivered much later). Events wait in a bounded
        buffer (``event_buffer``) while the broker is away and are delivered, in order, after it
        returns; an event leaves the buffer only once the broker has acknowledged it (PUBACK). When
        the buffer is full the oldest event is dropped and counted; before the next delivered event
        the bridge publishes ``{"kind": "events_dropped", "dropped": N, "dropped_total": M}`` there.

JSON is strict (RFC 8259): non-finite floats become ``null``; enums become their value; dataclasses,
tuples, sets and numpy scalars/arrays become objects, arrays and numbers; anything else its ``str``.
The ``publish_*`` methods only take a shallow copy; the bridge task encodes (state and internals
only for what it actually sends). A value that cannot be encoded (its ``__str__`` raises) is
dropped, counted (:attr:`MqttBridge.encode_failures`) and logged once; the session goes on.

Connection. A new aiomqtt client per attempt (MQTT 3.1.1, clean session: the bridge's own buffer,
not the broker's session, holds what is undelivered). Back-off from ``reconnect_min_s``, doubling
to ``reconnect_max_s``, reset after each successful connection. A closed connection is noticed at
once; a silent one (cable cut) after the keep-alive, 1.5 x ``keepalive_s``.

Shutdown. Cancelling :meth:`MqttBridge.run` delivers the buffered events, then the retained
``offline``, within ``shutdown_timeout_s``, disconnects cleanly and re-raises the cancellation.

Errors. A bad URL or configuration raises :class:`ValueError` naming the bad part (scheme, host,
port, a query key, a TLS file) when the config (:mod:`companion.mqtt_config`, re-exported here) or
the bridge is built, i.e. at start-up. After that
nothing raises out of :meth:`MqttBridge.run` but cancellation: broker errors are logged as WARNING
on each change of state (first failure, connection lost) and at DEBUG while still failing, INFO
when connected, and counted; an unexpected error is logged with its traceback and retried like a
broker error, so the MQTT side channel can never take the control loop down with it. paho's own
messages go to the ``companion.mqtt.client`` logger.

Library workarounds (Python 3.11.7, aiomqtt 2.5.1, paho-mqtt 2.2): the session's tasks are
supervised by hand, not by a TaskGroup (see :meth:`MqttBridge._supervise`); sockets that aiomqtt or
paho leave open after a failed connect are closed (:func:`_close_socket`, and the TLS context's
sockets, see :mod:`companion.mqtt_config`).

Single thread. The ``publish_*`` methods must be called from the event loop's thread.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import enum
import json
import logging
import math
import numbers
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final

import aiomqtt

from companion.mqtt_config import MqttConfig

__all__ = ["STATUS_OFFLINE", "STATUS_ONLINE", "MqttBridge", "MqttConfig", "Topics", "to_json"]

_LOG = logging.getLogger(__name__)

STATUS_ONLINE: Final = "online"
STATUS_OFFLINE: Final = "offline"


@dataclass(frozen=True)
class Topics:
    """The four topics of one vessel."""

    status: str
    state: str
    internals: str
    events: str

    @classmethod
    def of(cls, config: MqttConfig) -> Topics:
        """Topics ``{topic_prefix}/{vessel_id}/...`` of ``config``."""
        base = f"{config.topic_prefix}/{config.vessel_id}"
        return cls(f"{base}/status", f"{base}/state", f"{base}/internals", f"{base}/events")


# -------------------------------------------------------------------------------------------------
# strict JSON
# -------------------------------------------------------------------------------------------------
_MAX_DEPTH: Final = 32


def _plain(value: object, depth: int = 0) -> object:  # noqa: PLR0911, PLR0912 (one case per kind of value)
    """``value`` as JSON-ready Python: finite numbers or None, str, bool, lists, str-keyed dicts."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, enum.Enum):
        inner = value.value
        return inner if isinstance(inner, str | int) and not isinstance(inner, bool) else value.name
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value) if math.isfinite(value) else None
    if depth >= _MAX_DEPTH:
        return str(value)
    if isinstance(value, Mapping):
        return {_key(k): _plain(v, depth + 1) for k, v in value.items()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name), depth + 1) for f in dataclasses.fields(value)}
    if isinstance(value, list | tuple):
        return [_plain(v, depth + 1) for v in value]
    if isinstance(value, set | frozenset):
        items = [_plain(v, depth + 1) for v in value]
        with contextlib.suppress(TypeError):
            items.sort()
        return items
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        number = float(value)
        return number if math.isfinite(number) else None
    if isinstance(value, bytes | bytearray | memoryview):
        return bytes(value).hex()
    tolist = getattr(value, "tolist", None)  # numpy arrays and scalars, without importing numpy
    if callable(tolist):
        return _plain(tolist(), depth + 1)
    return str(value)


def _key(key: object) -> str:
    if isinstance(key, str):
        return key
    if isinstance(key, enum.Enum):
        return str(key.value) if isinstance(key.value, str | int) else key.name
    return str(key)


def to_json(value: object) -> bytes:
    """Strict, compact UTF-8 JSON of ``value`` (non-finite floats as ``null``; see the module docstring).

    Plain values take the C encoder directly; only values it refuses (a NaN, an enum, a
    dataclass ...) go through the slower conversion.

    Raises
    ------
    Exception
        Only what a value's own ``__str__`` raises, for values of no known kind.
    """
    try:
        text = json.dumps(value, allow_nan=False, separators=(",", ":"), ensure_ascii=False)
    except (ValueError, TypeError):
        text = json.dumps(_plain(value), allow_nan=False, separators=(",", ":"), ensure_ascii=False)
    return text.encode()


# -------------------------------------------------------------------------------------------------
# the bridge
# -------------------------------------------------------------------------------------------------
@dataclass
class _Latest:
    """A latest-value mailbox: a newer value replaces an unsent older one."""

    value: dict[Any, Any] | None = None
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    last_sent_s: float = -math.inf
    sent: int = 0
    replaced: int = 0

    def put(self, value: dict[Any, Any]) -> None:
        if self.value is not None:
            self.replaced += 1
        self.value = value
        self.wake.set()


class MqttBridge:
    """Publishes vessel state, guidance internals and events to an MQTT broker (see the module docstring).

    Parameters
    ----------
    config
        Broker and topics.

    Raises
    ------
    ValueError
        If the TLS files in ``config`` cannot be loaded (naming the file).

    Examples
    --------
    >>> bridge = MqttBridge(MqttConfig.from_url("mqtt://127.0.0.1:1883"))  # doctest: +SKIP
    >>> async with asyncio.TaskGroup() as tg:  # doctest: +SKIP
    ...     tg.create_task(bridge.run(), name="companion.mqtt")
    ...     bridge.publish_state({"lat": 34.07, "lon": -118.26, "heading_rad": 1.2})
    ...     bridge.publish_event({"kind": "target_reached", "seq": 7, "time_s": 12.5})
    """

    def __init__(self, config: MqttConfig) -> None:
        self._config = config
        self._ssl_context = config.ssl_context()
        self._topics = Topics.of(config)
        self._state = _Latest()
        self._internals = _Latest()
        self._events: deque[tuple[int, dict[Any, Any]]] = deque()
        self._events_wake = asyncio.Event()
        self._events_idle = asyncio.Event()
        self._shutdown_deadline_s = -math.inf
        self._next_seq = 1
        self._events_published = 0
        self._events_dropped = 0
        self._drops_unreported = 0
        self._encode_failures = 0
        self._publishes_refused = 0
        self._events_refused = 0
        self._last_refusal = ""
        self._connected = False
        self._connections = 0
        self._failures = 0
        self._running = False

    # -- what the control loop calls -------------------------------------------------------------
    def publish_state(self, state: Mapping[str, object]) -> None:
        """Offer the vessel state; sent as JSON on ``.../state`` at most ``state_rate_hz`` (latest wins, QoS 0).

        Never blocks, never raises.
        """
        try:
            self._state.put(dict(state))
        except Exception:  # a side channel must not raise into the control loop
            self._encode_failed("state")

    def publish_internals(self, values: Mapping[str, object]) -> None:
        """Offer guidance internals; sent as JSON on ``.../internals`` like :meth:`publish_state`.

        Never blocks, never raises.
        """
        try:
            self._internals.put(dict(values))
        except Exception:
            self._encode_failed("internals")

    def publish_event(self, event: Mapping[str, object]) -> None:
        """Queue an event for ``.../events`` (QoS 1, in order, kept while the broker is away).

        The JSON gets ``bridge_seq`` and ``bridge_unix_s`` added. When ``event_buffer`` events are
        waiting, the oldest is dropped and counted. The event is copied (shallow) now and encoded
        by the bridge task. Never blocks, never raises.
        """
        try:
            seq = self._next_seq
            queued = {**event, "bridge_seq": seq, "bridge_unix_s": time.time()}
        except Exception:  # a side channel must not raise into the control loop
            self._encode_failed("event")
            return
        self._next_seq += 1
        if len(self._events) >= self._config.event_buffer:
            self._events.popleft()
            self._events_dropped += 1
            self._drops_unreported += 1
            if self._events_dropped == 1:
                _LOG.warning(
                    "MQTT event buffer full (%d events, broker %s away): dropping the oldest (counted)",
                    self._config.event_buffer,
                    self._config.address,
                )
        self._events.append((seq, queued))
        self._events_wake.set()

    # -- what an operator or a test may look at --------------------------------------------------
    @property
    def config(self) -> MqttConfig:
        """The configuration."""
        return self._config

    @property
    def topics(self) -> Topics:
        """The topics this bridge publishes to."""
        return self._topics

    @property
    def is_connected(self) -> bool:
        """Whether a broker connection is up right now."""
        return self._connected

    @property
    def connections(self) -> int:
        """Successful connections so far (1 + reconnections)."""
        return self._connections

    @property
    def connect_failures(self) -> int:
        """Connection attempts or sessions that failed."""
        return self._failures

    @property
    def events_pending(self) -> int:
        """Events waiting for the broker's acknowledgement."""
        return len(self._events)

    @property
    def events_published(self) -> int:
        """Events the broker acknowledged."""
        return self._events_published

    @property
    def events_dropped(self) -> int:
        """Events dropped because the buffer was full."""
        return self._events_dropped

    @property
    def states_published(self) -> int:
        """``state`` messages sent."""
        return self._state.sent

    @property
    def publishes_refused(self) -> int:
        """QoS 1 publishes (events, status) the broker refused in its PUBACK (MQTT 5.0 only; e.g. its ACL)."""
        return self._publishes_refused

    @property
    def events_refused(self) -> int:
        """Events dropped because the broker refused them (counted in :attr:`publishes_refused` too)."""
        return self._events_refused

    @property
    def encode_failures(self) -> int:
        """Values that could not be turned into JSON (each logged once per kind)."""
        return self._encode_failures

    # -- the task --------------------------------------------------------------------------------
    async def run(self) -> None:
        """Connect, publish and reconnect with exponential back-off, until cancelled.

        On cancellation it spends up to ``shutdown_timeout_s`` delivering buffered events and the
        retained ``offline`` status, disconnects cleanly and re-raises. It raises nothing else.

        Raises
        ------
        RuntimeError
            If this bridge is already running.
        """
        if self._running:
            msg = "MqttBridge.run: already running"
            raise RuntimeError(msg)
        self._running = True
        try:
            await self._run_forever()
        finally:
            self._running = False
            self._connected = False

    async def _run_forever(self) -> None:
        config = self._config
        delay_s = config.reconnect_min_s
        failing = False
        while True:
            reason = ""
            connections_before = self._connections
            try:
                await self._session()
            except (aiomqtt.MqttError, OSError) as exc:
                reason = _reason(exc)
            except Exception as exc:
                reason = _reason(exc)
                _LOG.exception("MQTT bridge: unexpected error (retrying)")
            self._failures += 1
            if self._connections > connections_before:  # it was up, then lost
                _LOG.warning(
                    "MQTT connection to %s lost: %s; %d events buffered, reconnecting",
                    config.address,
                    reason,
                    len(self._events),
                )
                delay_s = config.reconnect_min_s
                failing = False
            elif not failing:
                _LOG.warning(
                    "MQTT broker %s: cannot connect: %s; retrying with back-off up to %.1f s",
                    config.address,
                    reason,
                    config.reconnect_max_s,
                )
                failing = True
            else:
                _LOG.debug("MQTT broker %s: still failing: %s", config.address, reason)
            await asyncio.sleep(delay_s)
            delay_s = min(delay_s * 2.0, config.reconnect_max_s)

    async def _session(self) -> None:
        config = self._config
        client = aiomqtt.Client(
            config.host,
            config.port,
            username=config.username,
            password=config.password,
            identifier=config.client_id,
            will=aiomqtt.Will(self._topics.status, STATUS_OFFLINE, qos=1, retain=True),
            tls_context=self._ssl_context,
            keepalive=config.keepalive_s,
            timeout=config.connect_timeout_s,
            logger=logging.getLogger(__name__ + ".client"),
            **_session_options(config.protocol_level),
        )
        self._watch_refusals(client)
        try:
            async with client:
                self._connected = True
                self._connections += 1
                if self._connections == 1 and self._failures == 0:
                    _LOG.info("MQTT connected to %s, publishing under %s/", config.address, self._topics.status[:-7])
                else:
                    _LOG.info("MQTT connected to %s (connection %d)", config.address, self._connections)
                try:
                    await self._publish_checked(client, self._topics.status, STATUS_ONLINE, retain=True)
                    await self._supervise(client)
                except asyncio.CancelledError:
                    self._connected = False
                    await self._goodbye(client)
                    raise
                finally:
                    self._connected = False
        finally:
            _close_socket(client)

    def _watch_refusals(self, client: aiomqtt.Client) -> None:
        """Count a PUBACK whose reason code is a failure (MQTT 5.0: the broker refused the publish).

        aiomqtt 2.5 resolves a publish on any PUBACK and drops its reason code, so the paho client it
        wraps gets a callback in front of aiomqtt's own (which it then calls). Publishes are awaited one at
        a time per topic kind, so a count taken around one ``publish`` tells whether that one was refused.
        """
        paho = client._client  # no public hook for the reason code (see the module docstring)
        forward: Any = paho.on_publish  # paho types it as a union of its callback signatures

        def on_publish(c: Any, userdata: Any, mid: int, reason: Any, properties: Any) -> None:  # noqa: ANN401
            if getattr(reason, "is_failure", False):
                self._publishes_refused += 1
                self._last_refusal = str(reason)
            if forward is not None:
                forward(c, userdata, mid, reason, properties)

        paho.on_publish = on_publish

    async def _publish_checked(self, client: aiomqtt.Client, topic: str, payload: bytes | str, **options: Any) -> bool:  # noqa: ANN401
        """Publish with QoS 1 and wait for the PUBACK; False (logged, counted) if the broker refused it."""
        before = self._publishes_refused
        await client.publish(topic, payload, qos=1, **options)
        if self._publishes_refused == before:
            return True
        if self._publishes_refused == 1:
            _LOG.warning(
                "MQTT broker %s refused a publish to %s: %s (its ACL does not let this user publish there?); "
                "refused publishes are dropped and counted, the bridge goes on",
                self._config.address,
                topic,
                self._last_refusal,
            )
        else:
            _LOG.debug("MQTT broker refused a publish to %s: %s", topic, self._last_refusal)
        return False

    async def _supervise(self, client: aiomqtt.Client) -> None:
        """Run the session's tasks until one fails; raise its error (cancelled: cancel them all).

        Supervised by hand rather than with a TaskGroup: Python 3.11's TaskGroup leaves its parent
        task marked as cancelling when a child fails while the parent already waits in
        ``__aexit__`` (fixed in 3.12), which would make every later reconnect look like a shutdown.
        """
        tasks = [
            asyncio.create_task(self._watch(client), name="companion.mqtt.watch"),
            asyncio.create_task(self._send_events(client), name="companion.mqtt.events"),
            asyncio.create_task(
                self._send_latest(client, self._state, self._topics.state), name="companion.mqtt.state"
            ),
            asyncio.create_task(
                self._send_latest(client, self._internals, self._topics.internals), name="companion.mqtt.internals"
            ),
        ]
        try:
            done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_EXCEPTION)
        except asyncio.CancelledError:
            self._start_shutdown_clock()
            await self._let_events_finish(tasks[1])
            raise
        finally:
            for task in tasks:
                task.cancel()
            # Also retrieves every task's exception, so none is reported as "never retrieved".
            outcomes = await asyncio.gather(*tasks, return_exceptions=True)
        for task, outcome in zip(tasks, outcomes, strict=True):
            if task in done and isinstance(outcome, BaseException) and not isinstance(outcome, asyncio.CancelledError):
                raise outcome
        msg = "session ended"  # unreachable in practice: every task loops until it fails
        raise aiomqtt.MqttError(msg)

    @staticmethod
    async def _watch(client: aiomqtt.Client) -> None:
        """Notice a lost connection while idle: with no subscriptions the iterator only ends by raising."""
        async for _ in client.messages:
            pass
        msg = "connection closed"
        raise aiomqtt.MqttError(msg)

    async def _send_events(self, client: aiomqtt.Client) -> None:
        while True:
            self._events_wake.clear()
            self._events_idle.clear()
            await self._drain_events(client)
            self._events_idle.set()
            await self._events_wake.wait()

    def _start_shutdown_clock(self) -> None:
        now_s = asyncio.get_running_loop().time()
        if self._shutdown_deadline_s < now_s:
            self._shutdown_deadline_s = now_s + self._config.shutdown_timeout_s

    async def _let_events_finish(self, events_task: asyncio.Task[None]) -> None:
        """On shutdown, let an events task that is mid-publish finish draining, within the deadline.

        Cancelling it while it waits for a PUBACK would make the goodbye drain send that event twice.
        If it is idle it has nothing on the wire and is cancelled straight away.
        """
        if self._events_idle.is_set() or events_task.done():
            return
        idle = asyncio.create_task(self._events_idle.wait())
        try:
            timeout_s = max(0.0, self._shutdown_deadline_s - asyncio.get_running_loop().time())
            await asyncio.wait((events_task, idle), timeout=timeout_s, return_when=asyncio.FIRST_COMPLETED)
        finally:
            idle.cancel()
            await asyncio.gather(idle, return_exceptions=True)

    async def _drain_events(self, client: aiomqtt.Client) -> None:
        topic = self._topics.events
        while self._drops_unreported or self._events:
            if self._drops_unreported:
                dropped = self._drops_unreported
                report = {"kind": "events_dropped", "dropped": dropped, "dropped_total": self._events_dropped}
                await self._publish_checked(client, topic, to_json(report))
                self._drops_unreported -= dropped
                continue
            seq, event = self._events[0]
            payload = self._encode(event, "event")
            if payload is None:  # never retry an event that cannot be encoded
                self._events.popleft()
                continue
            accepted = await self._publish_checked(client, topic, payload)
            # While we waited for PUBACK the buffer may have overflowed and dropped this very event.
            if self._events and self._events[0][0] == seq:
                self._events.popleft()
            if accepted:
                self._events_published += 1
            else:  # the broker will not take it on a retry either (its ACL): dropped, counted
                self._events_refused += 1

    async def _send_latest(self, client: aiomqtt.Client, slot: _Latest, topic: str) -> None:
        loop = asyncio.get_running_loop()
        period_s = 1.0 / self._config.state_rate_hz
        while True:
            slot.wake.clear()
            if slot.value is None:
                await slot.wake.wait()
                continue
            wait_s = slot.last_sent_s + period_s - loop.time()
            if wait_s > 0.0:
                await asyncio.sleep(wait_s)
                continue  # take whatever is latest after the wait
            value, slot.value = slot.value, None
            slot.last_sent_s = loop.time()
            payload = self._encode(value, topic.rpartition("/")[2])
            if payload is not None:
                await client.publish(topic, payload, qos=0)
                slot.sent += 1

    async def _goodbye(self, client: aiomqtt.Client) -> None:
        """Best effort on shutdown: deliver the buffered events, then ``offline`` (a clean disconnect sends no will)."""
        self._start_shutdown_clock()
        try:
            async with asyncio.timeout_at(self._shutdown_deadline_s):
                await self._drain_events(client)
                await self._publish_checked(client, self._topics.status, STATUS_OFFLINE, retain=True)
        except (aiomqtt.MqttError, OSError, TimeoutError) as exc:
            _LOG.warning("MQTT shutdown: %s; %d events undelivered", str(exc) or type(exc).__name__, len(self._events))

    def _encode(self, value: dict[Any, Any], what: str) -> bytes | None:
        try:
            return to_json(value)
        except Exception:  # a value whose __str__ raises: drop it, do not kill the session
            self._encode_failed(what)
            return None

    def _encode_failed(self, what: str) -> None:
        self._encode_failures += 1
        if self._encode_failures == 1:
            _LOG.exception("MQTT %s could not be encoded as JSON (dropped; further failures counted)", what)


def _session_options(protocol_level: int) -> dict[str, Any]:
    """The protocol keywords for aiomqtt: a clean session (3.1.1), or a clean start without session expiry (5.0)."""
    if protocol_level == 4:
        return {"protocol": aiomqtt.ProtocolVersion.V311, "clean_session": True}
    return {"protocol": aiomqtt.ProtocolVersion.V5, "clean_start": True}


def _close_socket(client: aiomqtt.Client) -> None:
    """Close the paho socket of a finished session, if aiomqtt left it open.

    aiomqtt 2.5 leaves the socket open when the CONNACK never comes (a connect time-out, or a TLS 1.3
    broker that rejects the client certificate after the handshake) and after a forced disconnect;
    on a boat retrying for hours that leaks one descriptor per attempt. paho's ``_sock_close`` is
    idempotent and also unregisters aiomqtt's reader; it is looked up defensively because it is
    private to paho.
    """
    paho = getattr(client, "_client", None)
    close = getattr(paho, "_sock_close", None)
    if callable(close):
        try:
            close()
        except OSError:
            _LOG.debug("MQTT: closing the socket failed", exc_info=True)


def _reason(exc: BaseException) -> str:
    """A one-line reason for a failed connection or session."""
    text = str(exc)
    if isinstance(exc, aiomqtt.MqttError) and exc.__cause__ is not None:
        text = f"{text} ({exc.__cause__})"
    return text or type(exc).__name__
