"""The service's shell: open the links, feed the core, run its timer, until SIGTERM.

Everything the companion decides is in :class:`companion.core.CompanionCore` (sans I/O). This module
holds only what touches the world: the links (one receive callback each, decoding with one
:class:`companion.codec.Decoder` per link), the timer that calls :meth:`CompanionCore.tick` every
``TICK_S``, the signals, the files (tlog, progress and parameters through a
:class:`companion.persistence.FileStore`) and the MQTT bridges, which get the core's publications.

Tasks (``companion.*``): ``rx.<link>`` (one per link: waits for the link's failure; frames are handled
in the transport's callback, with no task switch per datagram), ``timer``, ``mqtt.<n>`` (optional
bridges) and ``shutdown`` (waits for the stop signal). If a task fails the group cancels the others
and the error surfaces; on stop the outputs are set neutral, the logs flushed, and :func:`run` returns.

What one datagram causes leaves as one batch per link, except actuator commands, which are flushed
at once (they leave before the position report that caused them is forwarded to the ground stations).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from companion import codec
from companion.core import FC, TICK_S, CompanionCore, CoreConfig, Publication, Transmit
from companion.link import Link, open_link
from companion.mqtt_config import MqttConfig
from companion.persistence import FileStore
from companion.signing import Signing
from companion.tlog import TlogWriter
from params import ParamValues

if TYPE_CHECKING:
    from companion.mqtt import MqttBridge

__all__ = ["Companion", "CompanionConfig", "run"]

_log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class CompanionConfig:
    """Everything :func:`run` needs, typed (built by ``__main__`` from the CLI and the TOML file)."""

    fc: str = "udpout:127.0.0.1:14560"
    gcs: tuple[str, ...] = ("udpout:127.0.0.1:14550",)
    values: ParamValues | None = None
    params_path: Path | None = None
    state_dir: Path = Path("companion-state")
    tlog: Path | None = None
    mqtt: tuple[MqttConfig, ...] = ()
    system_id: int = 1
    signing_key: bytes | None = None
    extra: dict[str, object] = field(default_factory=dict)


class _Stop(Exception):  # noqa: N818 - a signal, not an error
    """Raised by the shutdown task to end the TaskGroup."""


class Companion:
    """The running service: the core and the links, tlog and bridges it talks through."""

    def __init__(self, config: CompanionConfig, fc: Link, gcs: Sequence[Link], tlog: TlogWriter | None) -> None:
        from params.definitions import COMPANION_SPECS, GUIDANCE_SPECS  # noqa: PLC0415 - table only here

        values = config.values or ParamValues(GUIDANCE_SPECS + COMPANION_SPECS)
        self.config = config
        self.links: dict[str, Link] = {FC: fc} | {link.name: link for link in gcs}
        self.tlog = tlog
        self.bridges: list[MqttBridge] = []
        if config.mqtt:
            from companion.mqtt import MqttBridge  # noqa: PLC0415 - aiomqtt and paho load only for a broker

            self.bridges = [MqttBridge(c) for c in config.mqtt]
        self._loop = asyncio.get_running_loop()
        store = FileStore(config.state_dir, config.params_path)
        signing = None
        if config.signing_key is not None:
            grace_s = float(values["COMP_SIGN_GRACE"])
            signing = Signing(
                config.signing_key, unix_s=time.time(), stored=store.load_signing_timestamp(), grace_s=grace_s
            )
        core_config = CoreConfig(
            values,
            tuple(link.name for link in gcs),
            config.system_id,
            publish=bool(self.bridges),
            signing=signing,
            unix_offset_s=time.time() - self._loop.time(),
        )
        self.core = CompanionCore(core_config, store)
        self.stop = asyncio.Event()
        self._tlog_pending: list[bytes] | None = None
        self.faults: dict[str, int] = {}

    def _send(self, transmits: list[Transmit]) -> None:
        # Urgent frames (one period's actuator commands) leave together in one batch, before anything after them.
        links = self.links
        urgent: tuple[str, ...] = ()
        for transmit in transmits:
            if urgent and not transmit.urgent:
                for name in urgent:
                    links[name].flush()
                urgent = ()
            self._record(transmit.data)
            if transmit.alone:  # a datagram of its own: a radio that loses it loses nothing else
                for name in transmit.links:
                    links[name].flush()
                    links[name].send(transmit.data)
                    links[name].flush()
                continue
            for name in transmit.links:
                links[name].send(transmit.data)
            if transmit.urgent:
                urgent = transmit.links
        for name in urgent:
            links[name].flush()
        if self.core.publications:
            self._publish()

    def _record(self, data: bytes) -> None:
        pending = self._tlog_pending
        if pending is not None:
            pending.append(data)  # written as one batch when the received datagram is handled
        elif self.tlog is not None:
            self.tlog.write(data)

    def _publish(self) -> None:
        publications: list[Publication] = self.core.publications
        self.core.publications = []
        for bridge in self.bridges:
            for publication in publications:
                if publication.kind == "state":
                    bridge.publish_state(publication.payload)
                elif publication.kind == "internals":
                    bridge.publish_internals(publication.payload)
                else:
                    bridge.publish_event(publication.payload)

    async def rx(self, link: Link) -> None:
        """Decode and hand to the core everything a link receives (until the service stops)."""
        decoder = codec.Decoder(datagrams=link.datagrams)  # a datagram is a unit; a stream resynchronises
        name = link.name
        core = self.core
        links = tuple(self.links.values())
        closed: asyncio.Future[None] = self._loop.create_future()  # until the TaskGroup ends (cancelled)
        clock = self._loop.time
        tlog = self.tlog

        def handle(data: bytes) -> None:
            # Runs in the transport's callback (no task switch per datagram).
            try:
                self._tlog_pending = [] if tlog is not None else None
                for frame in decoder.feed(data):
                    self._record(frame.raw)
                    self._send(core.receive(name, frame, clock()))
                    if core.has_deferred:  # the period's actuator commands have left: now its reports
                        self._send(core.after_outputs(clock()))
                for out in links:  # what this datagram caused leaves now, one batch per link
                    out.flush()
            except Exception as exc:  # the core supervises itself; this is the shell's own last guard
                self._fault(f"rx.{name}", exc)
            finally:
                pending, self._tlog_pending = self._tlog_pending, None
                if pending and tlog is not None:
                    tlog.write_batch(pending)

        link.set_receiver(handle)
        try:
            await closed
        finally:
            link.set_receiver(None)

    async def timer(self) -> None:
        """:meth:`CompanionCore.tick` every ``TICK_S`` (heartbeat, failsafes, refreshes, time-outs)."""
        while True:
            try:
                self._send(self.core.tick(self._loop.time()))
                for link in self.links.values():
                    link.flush()
            except Exception as exc:  # a failing send must not stop the failsafes' clock
                self._fault("timer", exc)
            await asyncio.sleep(TICK_S)

    def _fault(self, where: str, exc: Exception) -> None:
        """Log once per (where, type), count, and go on: no single input may stop the service."""
        key = f"{where}: {type(exc).__name__}"
        self.faults[key] = self.faults.get(key, 0) + 1
        if self.faults[key] == 1:
            _log.error("internal error in %s (the service goes on)", where, exc_info=exc)

    async def wait_stop(self) -> None:
        """End the TaskGroup when asked to stop."""
        await self.stop.wait()
        raise _Stop

    def shutdown_outputs(self) -> None:
        """On exit: neutral outputs if we were driving, RC override released."""
        self._send(self.core.shutdown(self._loop.time()))
        for link in self.links.values():
            link.flush()


async def run(
    config: CompanionConfig,
    *,
    ready: Callable[[Companion], None] | None = None,
    stop: asyncio.Event | None = None,
) -> None:
    """Run the service until SIGTERM/SIGINT (or ``stop`` is set).

    Parameters
    ----------
    config
        The typed configuration.
    ready
        Called once every link is open (``__main__`` prints ``nsb-companion: ready``).
    stop
        Set it to stop; by default SIGTERM and SIGINT set it.
    """
    loop = asyncio.get_running_loop()
    async with contextlib.AsyncExitStack() as stack:
        fc = await stack.enter_async_context(open_link(config.fc, FC))
        gcs = [await stack.enter_async_context(open_link(ep, f"gcs{i}")) for i, ep in enumerate(config.gcs)]
        tlog = stack.enter_context(TlogWriter(config.tlog)) if config.tlog is not None else None
        app = Companion(config, fc, gcs, tlog)
        if stop is not None:
            app.stop = stop
        else:
            for sig in (signal.SIGTERM, signal.SIGINT):
                loop.add_signal_handler(sig, app.stop.set)
                stack.callback(loop.remove_signal_handler, sig)
        if ready is not None:
            ready(app)
        try:
            async with asyncio.TaskGroup() as tg:
                for link in app.links.values():
                    tg.create_task(app.rx(link), name=f"companion.rx.{link.name}")
                tg.create_task(app.timer(), name="companion.timer")
                for i, bridge in enumerate(app.bridges):
                    tg.create_task(bridge.run(), name=f"companion.mqtt.{i}")
                tg.create_task(app.wait_stop(), name="companion.shutdown")
        except* _Stop:
            _log.info("stopping")
        finally:
            app.shutdown_outputs()
            if tlog is not None:
                tlog.flush()
