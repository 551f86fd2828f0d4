"""asyncio MAVLink endpoints from pymavlink-style connection strings, and routing between them.

Endpoints (``--listen``, repeatable):

* ``udpin:HOST:PORT`` (also ``udp:``): bind and answer every address that has sent something; each
  remote address is its own channel. Port 0 binds a free port (see :attr:`Link.description`).
* ``udpout:HOST:PORT``: send to a fixed peer from the start (for clients such as MAVSDK that listen and
  wait for the vehicle to talk first). "Port unreachable" while nobody listens is ignored.
* ``tcpin:HOST:PORT``: a server; every accepted connection is a channel. ``tcp:HOST:PORT``: a client that
  reconnects every second.
* a serial device ``/dev/ttyUSB0:57600`` (or ``serial:/dev/ttyUSB0:57600``, ``DEVICE,BAUD``): opened raw
  with ``os.open`` + ``termios`` and read through ``loop.add_reader`` (pyserial is not needed). Writes
  that would block are dropped (the link is slower than the telemetry; counted in ``dropped_bytes``).

:class:`Router` parses each channel's bytes with its own parser, learns which (system, component) ids
live behind which channel, forwards every message unmodified to the other channels (broadcasts to
all, addressed messages only where their target has been seen), and hands messages addressed to the
local component (or broadcast) to a callback. A message of the local component that carries ``_sim_links``
goes to those channels only, one with ``_sim_except`` to every channel but those (per-link stream rates).
Outgoing messages are batched: :meth:`Router.send` queues
frames per channel and :meth:`Router.flush` writes each channel's queue as few datagrams as possible.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import re
import termios
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import cast

from mavlink_sim.codec import Message, Packer, Parser
from mavlink_sim.signing import SimSigning

__all__ = ["Channel", "EndpointError", "EndpointSpec", "Link", "Router", "open_link", "parse_endpoint"]

_MAX_DATAGRAM = 1400
_SETUP_SIGNING = 256
_LINKS_ATTR = "_sim_links"  # mavlink_sim.telemetry.LINKS_ATTR (the router does not import the autopilot)
_EXCEPT_ATTR = "_sim_except"  # mavlink_sim.telemetry.EXCEPT_ATTR
_Address = tuple[str, int]  # a socket address (host, port[, flow, scope])


class EndpointError(ValueError):
    """A connection string that cannot be used; the message names it and the reason."""


@dataclass(frozen=True, slots=True)
class EndpointSpec:
    """A parsed connection string."""

    kind: str  # udpin | udpout | tcpin | tcp | serial
    host: str
    port: int
    device: str = ""
    baud: int = 0

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"{self.device}:{self.baud}"
        return f"{self.kind}:{self.host}:{self.port}"


_BAUDS = {
    rate: getattr(termios, f"B{rate}")
    for rate in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 921600, 1000000, 1500000)
    if hasattr(termios, f"B{rate}")
}


def parse_endpoint(text: str) -> EndpointSpec:
    """Parse a connection string (``udpin:HOST:PORT``, ``DEVICE:BAUD``...); :class:`EndpointError` if bad."""
    raw = text.strip()
    lowered = raw.lower()
    for prefix in ("udpin", "udpout", "udp", "tcpin", "tcp"):
        if lowered.startswith(prefix + ":"):
            rest = raw[len(prefix) + 1 :].removeprefix("//")
            host, sep, port_text = rest.rpartition(":")
            if not sep or not host:
                msg = f"{text!r}: expected {prefix}:HOST:PORT"
                raise EndpointError(msg)
            if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
                msg = f"{text!r}: port {port_text!r} is not a number in 0..65535"
                raise EndpointError(msg)
            kind = "udpin" if prefix == "udp" else prefix
            if kind in ("udpout", "tcp") and int(port_text) == 0:
                msg = f"{text!r}: {kind} needs the peer's port (not 0)"
                raise EndpointError(msg)
            return EndpointSpec(kind, host.strip("[]"), int(port_text))
    device = raw.removeprefix("serial:")
    match = re.fullmatch(r"(.+?)[:,](\d+)", device)
    if match and (match.group(1).startswith("/") or match.group(1).upper().startswith("COM")):
        baud = int(match.group(2))
        if baud not in _BAUDS:
            msg = f"{text!r}: baud rate {baud} not supported (use one of {', '.join(map(str, sorted(_BAUDS)))})"
            raise EndpointError(msg)
        return EndpointSpec("serial", "", 0, match.group(1), baud)
    msg = (
        f"{text!r}: not a connection string "
        "(udpin:HOST:PORT, udpout:HOST:PORT, tcpin:HOST:PORT, tcp:HOST:PORT, DEVICE:BAUD)"
    )
    raise EndpointError(msg)


class Channel:
    """One peer stream: a UDP remote address, a TCP connection or a serial line.

    A UDP channel ``is_datagram``: its parser takes each datagram as a unit (a frame never spans two).
    """

    __slots__ = ("_write", "allow_unsigned", "closed", "is_datagram", "name", "out", "out_size", "parser")

    def __init__(
        self, name: str, write: Callable[[bytes], None], is_datagram: bool = False, allow_unsigned: bool = False
    ) -> None:
        self.name = name
        self.allow_unsigned = allow_unsigned
        """With signing on, accept unsigned frames on this channel (ArduPilot's channel 0; MAVSDK)."""
        self.is_datagram = is_datagram
        self._write = write
        self.parser = Parser(datagrams=is_datagram)
        self.out: list[bytes] = []
        self.out_size = 0
        self.closed = False

    def queue(self, frame: bytes) -> None:
        """Queue one frame for :meth:`flush`."""
        if self.out_size + len(frame) > _MAX_DATAGRAM:
            self.flush()
        self.out.append(frame)
        self.out_size += len(frame)

    def flush(self) -> None:
        """Write the queued frames (one datagram / write)."""
        if not self.out:
            return
        data = b"".join(self.out) if len(self.out) > 1 else self.out[0]
        self.out.clear()
        self.out_size = 0
        if not self.closed:
            with contextlib.suppress(OSError):
                self._write(data)


class Router:
    """Channels, the routing table, and delivery to the local component.

    Parameters
    ----------
    packer
        Frames the local component's messages.
    on_local
        Called with each message addressed to the local component (or broadcast) and its channel.
    """

    def __init__(
        self, packer: Packer, on_local: Callable[[Message, Channel], None], signing: SimSigning | None = None
    ) -> None:
        self.packer = packer
        self.signing = signing
        """Checks every received frame while active (a refused one is neither routed nor delivered)."""
        self.local_component = 1
        self._on_local = on_local
        self.channels: list[Channel] = []
        self._routes: dict[tuple[int, int], Channel] = {}
        self._systems: dict[int, set[Channel]] = {}
        self._dirty: set[Channel] = set()
        self.forwarded = 0
        self.hold_flush = False
        """While set, :meth:`on_data` leaves replies queued for the caller's next :meth:`flush` (lockstep:
        the answers to a frame's commands leave with the next frame's telemetry, one datagram)."""
        self.on_removed: Callable[[Channel], None] | None = None
        """Called with a channel that went away (its per-link state can go)."""
        self.after_data: Callable[[], None] | None = None
        """Called at the end of every :meth:`on_data` (lockstep: start the next frame once a datagram that
        answered the current one has been handled completely)."""

    def add(self, channel: Channel) -> None:
        """Start routing to and from ``channel``."""
        self.channels.append(channel)

    def remove(self, channel: Channel) -> None:
        """Forget ``channel`` (connection closed)."""
        if self.on_removed is not None:
            self.on_removed(channel)
        channel.closed = True
        if channel in self.channels:
            self.channels.remove(channel)
        for key in [k for k, c in self._routes.items() if c is channel]:
            del self._routes[key]
        for chans in self._systems.values():
            chans.discard(channel)
        self._dirty.discard(channel)

    def on_data(self, channel: Channel, data: bytes) -> None:
        """Bytes from ``channel``: parse, learn, forward, deliver."""
        messages = channel.parser.feed(data)
        if messages:
            self._deliver(channel, messages)
        if self.after_data is not None:
            self.after_data()

    def _deliver(self, channel: Channel, messages: list[Message]) -> None:
        own_system = self.packer.system_id
        single = len(self.channels) == 1
        signing = self.signing
        for message in messages:
            src = (message.get_srcSystem(), message.get_srcComponent())
            if src[0] == own_system and src[1] == self.local_component:
                continue  # our own frames looped back
            if signing is not None and signing.active:
                verdict = signing.check(bytes(message.get_msgbuf()), message.get_msgId(), channel.allow_unsigned)
                if not verdict.accepted:
                    continue
            if self._routes.get(src) is not channel:
                self._routes[src] = channel
                self._systems.setdefault(src[0], set()).add(channel)
            target_system = getattr(message, "target_system", 0) or 0
            target_component = getattr(message, "target_component", 0) or 0
            if not single:
                self._forward(message, channel, target_system, target_component)
            if target_system in (0, own_system) and target_component in (0, self.local_component):
                self._on_local(message, channel)
        if not self.hold_flush:
            self.flush()

    def _forward(self, message: Message, source: Channel, target_system: int, target_component: int) -> None:
        if message.get_msgId() == _SETUP_SIGNING:
            return  # a key is never passed on to another link
        frame = bytes(message.get_msgbuf())
        if target_system == 0:
            targets: Iterable[Channel] = self.channels
        elif target_component == 0:
            targets = self._systems.get(target_system, ())
        else:
            route = self._routes.get((target_system, target_component))
            targets = (route,) if route is not None else ()
        for channel in targets:
            if channel is not source:
                channel.queue(frame)
                self._dirty.add(channel)
                self.forwarded += 1

    def send(self, messages: Iterable[Message]) -> None:
        """Frame and queue the local component's messages (addressed ones only where the target lives).

        A message that no channel is to receive (a stream due only in the shared table while every link has
        rates of its own, or no peer yet) is not framed and uses no sequence number: in the MAVLink C library
        ArduPilot sends with, a frame takes the channel's next number when it is sent
        (``mavlink_helpers.h``, ``_mav_finalize_message_chan_send``).
        """
        pack = self.packer.pack
        channels = self.channels
        for message in messages:
            target_system = getattr(message, "target_system", 0) or 0
            chans: Iterable[Channel] = channels
            links = getattr(message, _LINKS_ATTR, None)  # a stream due on some links only (per-link rates)
            if links is not None:
                chans = links
            else:
                skipped = getattr(message, _EXCEPT_ATTR, None)
                if skipped:
                    chans = [c for c in channels if c not in skipped]
            if target_system:
                known = self._systems.get(target_system)
                if known:
                    target_component = getattr(message, "target_component", 0) or 0
                    route = self._routes.get((target_system, target_component)) if target_component else None
                    chans = (route,) if route is not None else known
            if not chans:
                continue  # due on no link (every link has rates of its own): not framed, no sequence number used
            frame = pack(message)
            for channel in chans:
                channel.queue(frame)
                self._dirty.add(channel)

    def flush(self) -> None:
        """Write every queued frame."""
        if self._dirty:
            for channel in self._dirty:
                channel.flush()
            self._dirty.clear()


class Link:
    """An open endpoint; :attr:`description` is its connection string with the actual port.

    ``allow_unsigned``: its channels accept unsigned frames while signing is on.
    """

    def __init__(self, spec: EndpointSpec, description: str, allow_unsigned: bool = False) -> None:
        self.spec = spec
        self.allow_unsigned = allow_unsigned
        self.description = description
        self.dropped_bytes = 0
        self._closers: list[Callable[[], None]] = []

    def close(self) -> None:
        """Close sockets / file descriptors (idempotent)."""
        closers, self._closers = self._closers, []
        for close in reversed(closers):
            with contextlib.suppress(Exception):
                close()


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, router: Router, link: Link, fixed_peer: tuple[str, int] | None) -> None:
        self.router = router
        self.link = link
        self.fixed = fixed_peer
        self.transport: asyncio.DatagramTransport | None = None
        self.by_addr: dict[_Address, Channel] = {}

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)
        if self.fixed is not None:
            self._channel(self.fixed)

    def _channel(self, addr: _Address) -> Channel:
        channel = self.by_addr.get(addr)
        if channel is None:
            transport = self.transport
            assert transport is not None
            if self.fixed is not None:
                write: Callable[[bytes], None] = transport.sendto
            else:

                def write(data: bytes, _addr: _Address = addr) -> None:
                    transport.sendto(data, _addr)

            channel = Channel(
                f"{self.link.description} <-> {addr[0]}:{addr[1]}",
                write,
                is_datagram=True,
                allow_unsigned=self.link.allow_unsigned,
            )
            self.by_addr[addr] = channel
            self.router.add(channel)
        return channel

    def datagram_received(self, data: bytes, addr: _Address) -> None:
        channel = self.by_addr.get(addr) if self.fixed is None else self.by_addr.get(self.fixed)
        if channel is None:
            channel = self._channel(self.fixed or addr)
        self.router.on_data(channel, data)

    def error_received(self, exc: Exception) -> None:
        pass  # ICMP port unreachable while the peer is not up yet


class _TcpProtocol(asyncio.Protocol):
    def __init__(self, router: Router, link: Link, on_lost: Callable[[], None] | None = None) -> None:
        self.router = router
        self.link = link
        self.channel: Channel | None = None
        self.on_lost = on_lost

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        stream = cast(asyncio.Transport, transport)
        peer = stream.get_extra_info("peername")
        self.channel = Channel(
            f"{self.link.description} <-> {peer}", stream.write, allow_unsigned=self.link.allow_unsigned
        )
        self.router.add(self.channel)
        self.link._closers.append(stream.close)

    def data_received(self, data: bytes) -> None:
        if self.channel is not None:
            self.router.on_data(self.channel, data)

    def connection_lost(self, exc: Exception | None) -> None:
        if self.channel is not None:
            self.router.remove(self.channel)
            self.channel = None
        if self.on_lost is not None:
            self.on_lost()


async def open_link(spec: EndpointSpec, router: Router, allow_unsigned: bool = False) -> Link:
    """Open one endpoint and attach it to ``router``; :class:`EndpointError` if it cannot be opened.

    ``allow_unsigned``: the endpoint's channels accept unsigned frames while signing is on.
    """
    loop = asyncio.get_running_loop()
    try:
        if spec.kind == "udpin":
            link = Link(spec, str(spec), allow_unsigned)
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _UdpProtocol(router, link, None), local_addr=(spec.host, spec.port)
            )
            host, port = transport.get_extra_info("sockname")[:2]
            link.description = f"udpin:{host}:{port}"
            link._closers.append(transport.close)
            return link
        if spec.kind == "udpout":
            link = Link(spec, str(spec), allow_unsigned)
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _UdpProtocol(router, link, (spec.host, spec.port)), remote_addr=(spec.host, spec.port)
            )
            link._closers.append(transport.close)
            return link
        if spec.kind == "tcpin":
            link = Link(spec, str(spec), allow_unsigned)
            server = await loop.create_server(lambda: _TcpProtocol(router, link), spec.host, spec.port)
            host, port = server.sockets[0].getsockname()[:2]
            link.description = f"tcpin:{host}:{port}"
            link._closers.append(server.close)
            return link
        if spec.kind == "tcp":
            return _start_tcp_client(spec, router, allow_unsigned)
        if spec.kind == "serial":
            return _open_serial(spec, router, allow_unsigned)
    except OSError as exc:
        msg = f"{spec}: cannot open: {exc.strerror or exc}"
        raise EndpointError(msg) from None
    msg = f"{spec}: unknown endpoint kind {spec.kind!r}"
    raise EndpointError(msg)


def _start_tcp_client(spec: EndpointSpec, router: Router, allow_unsigned: bool) -> Link:
    link = Link(spec, str(spec), allow_unsigned)
    loop = asyncio.get_running_loop()
    lost = asyncio.Event()

    async def keep_connected() -> None:
        while True:
            lost.clear()
            try:
                await loop.create_connection(lambda: _TcpProtocol(router, link, lost.set), spec.host, spec.port)
            except OSError:
                await asyncio.sleep(1.0)
                continue
            await lost.wait()
            await asyncio.sleep(0.2)

    task = loop.create_task(keep_connected())
    link._closers.append(lambda: _ignore(task.cancel()))
    return link


def _open_serial(spec: EndpointSpec, router: Router, allow_unsigned: bool) -> Link:
    fd = os.open(spec.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        attrs = termios.tcgetattr(fd)
        attrs[0] = 0  # iflag: raw
        attrs[1] = 0  # oflag
        attrs[2] = termios.CS8 | termios.CREAD | termios.CLOCAL  # cflag
        attrs[3] = 0  # lflag
        attrs[4] = attrs[5] = _BAUDS[spec.baud]
        attrs[6][termios.VMIN] = 0
        attrs[6][termios.VTIME] = 0
        termios.tcsetattr(fd, termios.TCSANOW, attrs)
    except (termios.error, OSError) as exc:
        os.close(fd)
        msg = f"{spec}: not a usable serial device: {exc}"
        raise EndpointError(msg) from None
    link = Link(spec, str(spec), allow_unsigned)

    def write(data: bytes) -> None:
        try:
            written = os.write(fd, data)
        except BlockingIOError:
            written = 0
        link.dropped_bytes += len(data) - written

    channel = Channel(str(spec), write, allow_unsigned=link.allow_unsigned)
    router.add(channel)
    loop = asyncio.get_running_loop()

    def readable() -> None:
        try:
            data = os.read(fd, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            loop.remove_reader(fd)
            return
        if data:
            router.on_data(channel, data)

    loop.add_reader(fd, readable)
    link._closers.append(lambda: os.close(fd))
    link._closers.append(lambda: _ignore(loop.remove_reader(fd)))
    link._closers.append(lambda: router.remove(channel))
    return link


def _ignore(_result: object) -> None:
    """Drop a return value (closers return None)."""
