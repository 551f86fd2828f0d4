"""Endpoints: the only module of the service that touches sockets and serial ports.

An endpoint is written as a pymavlink connection string:

* ``udpin:HOST:PORT`` -- bind and answer whoever sends (every peer heard recently, most recent first);
* ``udpout:HOST:PORT`` -- send to a fixed peer (the peer learns our address from what we send);
* ``tcp:HOST:PORT`` -- TCP client, reconnecting every second while the peer is away;
* ``tcpin:HOST:PORT`` -- TCP server, every connected client is a peer;
* ``/dev/ttyX:BAUD`` (or ``serial:/dev/ttyX:BAUD``) -- a serial port. pyserial is not installed, so
  the port is opened with ``os.open`` and configured raw 8N1 with :mod:`termios`; the event loop
  watches the descriptor (``add_reader``/``add_writer``). POSIX only; no flow control.

Every :class:`Link` is an async context manager that can be reused but not re-entered. It opens the
endpoint and starts receiving in ``__aenter__`` and closes it in ``__aexit__``. :meth:`Link.send` never
blocks (bytes a stream cannot take yet are buffered by the transport); :meth:`Link.receive` returns the
next chunk of bytes received, in order, none dropped: for a UDP link (:attr:`Link.datagrams`) each chunk
is one whole datagram, and a MAVLink frame never spans two, so its decoder takes each chunk as a unit
(``codec.Decoder(datagrams=link.datagrams)``); for a stream (TCP, serial) a chunk is any piece.

Sending is batched: :meth:`Link.send` queues whole frames and :meth:`Link.flush` writes them as one
datagram (at most ``_BATCH_BYTES``; a UDP datagram may carry several MAVLink frames, as every MAVLink
parser expects) or one stream write. The service flushes after each chunk it has handled; anything not
flushed explicitly leaves on the next turn of the event loop. One system call (and one wake-up of the
peer) per batch instead of one per frame is most of what a lockstep frame costs.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import socket
import termios
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Self

from companion.errors import LinkError

__all__ = ["EndpointSpec", "Link", "open_link", "parse_endpoint"]

_log = logging.getLogger(__name__)

_KINDS = ("udpin", "udpout", "tcp", "tcpin", "serial")
_DATAGRAM_KINDS = frozenset({"udpin", "udpout"})
_MAX_UDP_PEERS = 8
_RECONNECT_S = 1.0
_UDP_BUFFER_BYTES = 1 << 20
_BATCH_BYTES = 1400  # below a typical path MTU, so a batch is never fragmented


@dataclass(frozen=True, slots=True)
class EndpointSpec:
    """A parsed connection string: ``kind`` and either host/port or device/baud."""

    text: str
    kind: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0


def parse_endpoint(text: str) -> EndpointSpec:
    """Parse a pymavlink-style connection string.

    Raises
    ------
    LinkError
        Naming the string and what is wrong with it.
    """
    raw = text.strip()
    if raw.startswith("serial:"):
        raw = raw[len("serial:") :]
    if raw.startswith("/"):
        device, sep, baud_text = raw.rpartition(":")
        if not sep:
            device, baud_text = raw, "57600"
        if not baud_text.isdigit():
            msg = f"endpoint {text!r}: serial baud rate {baud_text!r} is not a number"
            raise LinkError(msg)
        baud = int(baud_text)
        if not hasattr(termios, f"B{baud}"):
            msg = f"endpoint {text!r}: baud rate {baud} is not supported by this system"
            raise LinkError(msg)
        return EndpointSpec(text, "serial", device=device, baud=baud)
    kind, sep, rest = raw.partition(":")
    if not sep or kind not in _KINDS:
        msg = f"endpoint {text!r}: expected udpin:, udpout:, tcp:, tcpin:HOST:PORT or /dev/DEVICE:BAUD"
        raise LinkError(msg)
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host:
        msg = f"endpoint {text!r}: expected {kind}:HOST:PORT"
        raise LinkError(msg)
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        msg = f"endpoint {text!r}: port {port_text!r} is not a number in 0..65535"
        raise LinkError(msg)
    return EndpointSpec(text, kind, host=host, port=int(port_text))


class Link:
    """One open endpoint (see the module docstring). Build it with :func:`open_link`."""

    def __init__(self, spec: EndpointSpec, name: str) -> None:
        self.spec = spec
        self.name = name
        self._queue: asyncio.Queue[bytes] = asyncio.Queue()
        self._entered = False
        self.sent_bytes = 0
        self.received_bytes = 0
        self.dropped_sends = 0
        self._out: list[bytes] = []
        self._out_size = 0
        self._flush_scheduled = False
        self._receiver: Callable[[bytes], None] | None = None

    async def __aenter__(self) -> Self:
        if self._entered:
            msg = f"{self.name} ({self.spec.text}): link is already open"
            raise LinkError(msg)
        self._entered = True
        try:
            await self._open()
        except OSError as exc:
            self._entered = False
            msg = f"{self.name} ({self.spec.text}): cannot open: {exc.strerror or exc}"
            raise LinkError(msg) from exc
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            self.flush()  # what was queued last (neutral outputs at shutdown) still leaves
            await self._close()
        finally:
            self._entered = False

    async def _open(self) -> None:
        raise NotImplementedError

    async def _close(self) -> None:
        raise NotImplementedError

    @property
    def datagrams(self) -> bool:
        """Whether the link carries datagrams (UDP): each received chunk is one whole datagram.

        ``False`` for byte streams (TCP, serial), whose chunks split frames anywhere.
        """
        return self.spec.kind in _DATAGRAM_KINDS

    @property
    def is_connected(self) -> bool:
        """Whether there is a peer to send to."""
        return True

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The bound address of a socket endpoint (useful with port 0), else ``None``."""
        return None

    def send(self, data: bytes) -> None:
        """Queue one frame for the peer(s); it leaves at the next :meth:`flush` or event-loop turn."""
        if self._out_size + len(data) > _BATCH_BYTES and self._out:
            self.flush()
        self._out.append(data)
        self._out_size += len(data)
        if not self._flush_scheduled:
            self._flush_scheduled = True
            asyncio.get_running_loop().call_soon(self._scheduled_flush)

    def _scheduled_flush(self) -> None:
        self._flush_scheduled = False
        self.flush()

    def flush(self) -> None:
        """Write the queued frames now (one datagram / write); never blocks."""
        out = self._out
        if not out:
            return
        data = out[0] if len(out) == 1 else b"".join(out)
        out.clear()
        self._out_size = 0
        self._write(data)

    def _write(self, data: bytes) -> None:
        """Write ``data`` to the peer(s); bytes with no peer are counted as dropped."""
        raise NotImplementedError

    async def receive(self) -> bytes:
        """The next chunk of received bytes."""
        return await self._queue.get()

    def receive_nowait(self) -> bytes | None:
        """The next received chunk if one is waiting, else ``None``."""
        try:
            return self._queue.get_nowait()
        except asyncio.QueueEmpty:
            return None

    def set_receiver(self, receiver: Callable[[bytes], None] | None) -> None:
        """Hand every received chunk to ``receiver`` at once (``None``: queue it for :meth:`receive`).

        ``receiver`` runs in the transport's callback instead of a task reading :meth:`receive`;
        chunks already queued go to it first.

        It saves a task switch per datagram on the hot path; ``receiver`` must not raise (the caller
        catches and re-raises in its own task).
        """
        self._receiver = receiver
        if receiver is not None:
            while not self._queue.empty():
                receiver(self._queue.get_nowait())

    def _deliver(self, data: bytes) -> None:
        self.received_bytes += len(data)
        receiver = self._receiver
        if receiver is not None:
            receiver(data)
        else:
            self._queue.put_nowait(data)


# --- UDP ------------------------------------------------------------------------------------------
class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: UdpLink) -> None:
        self._link = link

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._link._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable on a udpout socket while the peer is not up yet: count, do not fail.
        self._link.send_errors += 1


class UdpLink(Link):
    """``udpin`` (bind, answer the peers heard) or ``udpout`` (fixed peer)."""

    def __init__(self, spec: EndpointSpec, name: str) -> None:
        super().__init__(spec, name)
        self._transport: asyncio.DatagramTransport | None = None
        self._peers: deque[tuple[str, int]] = deque(maxlen=_MAX_UDP_PEERS)
        self.send_errors = 0

    async def _open(self) -> None:
        loop = asyncio.get_running_loop()
        address = (self.spec.host, self.spec.port)
        if self.spec.kind == "udpin":
            transport, _ = await loop.create_datagram_endpoint(lambda: _UdpProtocol(self), local_addr=address)
        else:
            transport, _ = await loop.create_datagram_endpoint(lambda: _UdpProtocol(self), remote_addr=address)
        sock = transport.get_extra_info("socket")
        if sock is not None:
            # Bursts (a sped-up simulator, a parameter list) must not overflow the kernel's default buffer.
            with contextlib.suppress(OSError):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _UDP_BUFFER_BYTES)
        self._transport = transport

    async def _close(self) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    @property
    def is_connected(self) -> bool:
        """A udpout link always has its peer; a udpin link once someone has sent to it."""
        return self.spec.kind == "udpout" or bool(self._peers)

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The bound (host, port)."""
        if self._transport is None:
            return None
        host, port = self._transport.get_extra_info("sockname")[:2]
        return str(host), int(port)

    def _on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.spec.kind == "udpin" and (not self._peers or self._peers[0] != addr):
            with contextlib.suppress(ValueError):
                self._peers.remove(addr)
            self._peers.appendleft(addr)
        self._deliver(data)

    def _write(self, data: bytes) -> None:
        """Send one datagram to the peer (udpout) or to every peer heard (udpin)."""
        transport = self._transport
        if transport is None:
            self.dropped_sends += 1
            return
        if self.spec.kind == "udpout":
            transport.sendto(data)
        elif not self._peers:
            self.dropped_sends += 1
            return
        else:
            for peer in self._peers:
                transport.sendto(data, peer)
        self.sent_bytes += len(data)


# --- TCP ------------------------------------------------------------------------------------------
class TcpClientLink(Link):
    """``tcp:HOST:PORT``: connect, read, reconnect every second while the peer is away."""

    def __init__(self, spec: EndpointSpec, name: str) -> None:
        super().__init__(spec, name)
        self._writer: asyncio.StreamWriter | None = None
        self._task: asyncio.Task[None] | None = None

    async def _open(self) -> None:
        self._task = asyncio.create_task(self._run(), name=f"companion.link.{self.name}")

    async def _run(self) -> None:
        while True:
            try:
                reader, writer = await asyncio.open_connection(self.spec.host, self.spec.port)
            except OSError as exc:
                _log.debug("%s: connect failed: %s", self.name, exc)
                await asyncio.sleep(_RECONNECT_S)
                continue
            self._writer = writer
            _log.info("%s: connected to %s:%d", self.name, self.spec.host, self.spec.port)
            try:
                while data := await reader.read(65536):
                    self._deliver(data)
            except OSError as exc:
                _log.warning("%s: connection lost: %s", self.name, exc)
            finally:
                self._writer = None
                writer.close()
                with contextlib.suppress(OSError):
                    await writer.wait_closed()
            await asyncio.sleep(_RECONNECT_S)

    async def _close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    @property
    def is_connected(self) -> bool:
        """Whether the TCP connection is up."""
        return self._writer is not None

    def _write(self, data: bytes) -> None:
        """Write to the connection (dropped and counted while disconnected)."""
        if self._writer is None:
            self.dropped_sends += 1
            return
        self._writer.write(data)
        self.sent_bytes += len(data)


class TcpServerLink(Link):
    """``tcpin:HOST:PORT``: accept clients; each one is a peer."""

    def __init__(self, spec: EndpointSpec, name: str) -> None:
        super().__init__(spec, name)
        self._server: asyncio.Server | None = None
        self._writers: set[asyncio.StreamWriter] = set()
        self._tasks: set[asyncio.Task[None]] = set()

    async def _open(self) -> None:
        self._server = await asyncio.start_server(self._client, self.spec.host, self.spec.port)

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self._writers.add(writer)
        task = asyncio.current_task()
        if task is not None:
            self._tasks.add(task)
        try:
            while data := await reader.read(65536):
                self._deliver(data)
        except OSError as exc:
            _log.info("%s: client lost: %s", self.name, exc)
        finally:
            self._writers.discard(writer)
            if task is not None:
                self._tasks.discard(task)
            writer.close()

    async def _close(self) -> None:
        if self._server is not None:
            self._server.close()
            for writer in list(self._writers):
                writer.close()
            for task in list(self._tasks):
                task.cancel()
            await self._server.wait_closed()
            self._server = None

    @property
    def is_connected(self) -> bool:
        """Whether a client is connected."""
        return bool(self._writers)

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The listening (host, port)."""
        if self._server is None or not self._server.sockets:
            return None
        host, port = self._server.sockets[0].getsockname()[:2]
        return str(host), int(port)

    def _write(self, data: bytes) -> None:
        """Write to every connected client."""
        if not self._writers:
            self.dropped_sends += 1
            return
        for writer in self._writers:
            writer.write(data)
        self.sent_bytes += len(data)


# --- serial ---------------------------------------------------------------------------------------
class SerialLink(Link):
    """A serial device, raw 8N1 at the given baud rate, driven by the event loop's reader/writer."""

    def __init__(self, spec: EndpointSpec, name: str) -> None:
        super().__init__(spec, name)
        self._fd = -1
        self._pending = bytearray()

    async def _open(self) -> None:
        fd = os.open(self.spec.device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            attrs = termios.tcgetattr(fd)
            speed = getattr(termios, f"B{self.spec.baud}")
            attrs[0] = 0  # iflag: no input processing
            attrs[1] = 0  # oflag: no output processing
            attrs[2] = termios.CS8 | termios.CREAD | termios.CLOCAL  # cflag: 8N1, receiver on, no modem lines
            attrs[3] = 0  # lflag: raw, no echo, no signals
            attrs[4] = speed
            attrs[5] = speed
            attrs[6][termios.VMIN] = 0
            attrs[6][termios.VTIME] = 0
            termios.tcsetattr(fd, termios.TCSANOW, attrs)
        except (OSError, termios.error) as exc:
            os.close(fd)
            msg = f"{self.name} ({self.spec.text}): cannot configure the port: {exc}"
            raise LinkError(msg) from exc
        self._fd = fd
        asyncio.get_running_loop().add_reader(fd, self._on_readable)

    async def _close(self) -> None:
        if self._fd >= 0:
            loop = asyncio.get_running_loop()
            loop.remove_reader(self._fd)
            loop.remove_writer(self._fd)
            os.close(self._fd)
            self._fd = -1

    def _on_readable(self) -> None:
        try:
            data = os.read(self._fd, 4096)
        except BlockingIOError:
            return
        except OSError as exc:
            _log.warning("%s: read failed: %s", self.name, exc)
            return
        if data:
            self._deliver(data)

    def _on_writable(self) -> None:
        try:
            written = os.write(self._fd, self._pending)
        except BlockingIOError:
            return
        del self._pending[:written]
        if not self._pending:
            asyncio.get_running_loop().remove_writer(self._fd)

    def _write(self, data: bytes) -> None:
        """Write to the port; what it cannot take now is written when it becomes writable."""
        if self._fd < 0:
            self.dropped_sends += 1
            return
        self.sent_bytes += len(data)
        if self._pending:
            self._pending += data
            return
        try:
            written = os.write(self._fd, data)
        except BlockingIOError:
            written = 0
        if written < len(data):
            self._pending += data[written:]
            asyncio.get_running_loop().add_writer(self._fd, self._on_writable)


def open_link(endpoint: str | EndpointSpec, name: str) -> Link:
    """A :class:`Link` for the connection string (not yet open: use ``async with``)."""
    spec = endpoint if isinstance(endpoint, EndpointSpec) else parse_endpoint(endpoint)
    if spec.kind in ("udpin", "udpout"):
        return UdpLink(spec, name)
    if spec.kind == "tcp":
        return TcpClientLink(spec, name)
    if spec.kind == "tcpin":
        return TcpServerLink(spec, name)
    return SerialLink(spec, name)
