"""A lossy radio: a UDP relay with seeded drop, duplicate, reorder and delay on each direction.

:class:`LossyProxy` is a small asyncio UDP relay run in its own thread. One side listens on
``127.0.0.1:proxy.port`` and answers whoever sent to it last (the "ground station" side); the other
sends to a fixed ``127.0.0.1`` port (``sim_port``: a simulator's, a companion's or a ground station's
``udpin``). Each direction has its own :class:`Impairment` (drop, duplicate and reorder probabilities per
datagram, a fixed delay plus jitter) and its own seeded random generator, so a run is repeatable in what
it drops (not in wall-clock timing). It carries datagrams, not frames: a datagram holding several
MAVLink frames is lost whole, as a radio packet is. Used by the tests (tests/sim/lossy.py), by
``scripts/bench_lossy.py`` and by ``scripts/lossy_echo_park.py``.
"""

from __future__ import annotations

import asyncio
import contextlib
import random
import threading
from dataclasses import dataclass

__all__ = ["Impairment", "LossyProxy"]


@dataclass(frozen=True, slots=True)
class Impairment:
    """What one direction of the radio does to each datagram."""

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0  # held back and sent after the next datagram
    delay_s: float = 0.0
    jitter_s: float = 0.0


class _Relay(asyncio.DatagramProtocol):
    def __init__(self, proxy: LossyProxy, upstream: bool) -> None:
        self.proxy = proxy
        self.upstream = upstream  # True: ground station -> simulator
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.upstream:
            self.proxy.gcs_address = addr
        self.proxy.relay(data, self.upstream)


class LossyProxy:
    """A UDP relay with seeded, per-direction impairments, running in a thread of its own.

    Parameters
    ----------
    sim_port
        The simulator's ``udpin`` port on 127.0.0.1.
    up, down
        Impairments towards the simulator and towards the ground station.
    seed
        Seed of the two generators (``seed`` up, ``seed + 1`` down).
    """

    def __init__(self, sim_port: int, up: Impairment, down: Impairment, seed: int = 0) -> None:
        self.sim_address = ("127.0.0.1", sim_port)
        self.impairments = {True: up, False: down}
        self.rngs = {True: random.Random(seed), False: random.Random(seed + 1)}
        self.held: dict[bool, bytes | None] = {True: None, False: None}
        self.counts = {"up": 0, "down": 0, "dropped": 0, "duplicated": 0, "reordered": 0}
        self.gcs_address: tuple[str, int] | None = None
        self.port = 0
        self._loop = asyncio.new_event_loop()
        self._gcs_side: _Relay | None = None
        self._sim_side: _Relay | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-proxy", daemon=True)

    def __enter__(self) -> LossyProxy:
        self._thread.start()
        if not self._ready.wait(5.0):
            msg = "lossy proxy did not start"
            raise RuntimeError(msg)
        return self

    def __exit__(self, *exc: object) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5.0)

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        loop = self._loop
        gcs_transport, gcs_side = loop.run_until_complete(
            loop.create_datagram_endpoint(lambda: _Relay(self, True), local_addr=("127.0.0.1", 0))
        )
        sim_transport, sim_side = loop.run_until_complete(
            loop.create_datagram_endpoint(lambda: _Relay(self, False), remote_addr=self.sim_address)
        )
        self._gcs_side, self._sim_side = gcs_side, sim_side
        self.port = gcs_transport.get_extra_info("sockname")[1]
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            gcs_transport.close()
            sim_transport.close()
            loop.run_until_complete(asyncio.sleep(0))
            loop.close()

    def relay(self, data: bytes, upstream: bool) -> None:
        """One datagram in: dropped, delayed, duplicated or held back per the direction's impairment."""
        self.counts["up" if upstream else "down"] += 1
        impairment, rng = self.impairments[upstream], self.rngs[upstream]
        if rng.random() < impairment.drop:
            self.counts["dropped"] += 1
            return
        copies = 2 if rng.random() < impairment.duplicate else 1
        self.counts["duplicated"] += copies - 1
        held = self.held[upstream]
        if held is None and rng.random() < impairment.reorder:
            self.held[upstream] = data
            self.counts["reordered"] += 1
            return
        self.held[upstream] = None
        batch = [data] * copies + ([held] if held is not None else [])
        for k, datagram in enumerate(batch):
            delay = impairment.delay_s + rng.uniform(0.0, impairment.jitter_s) + 1e-4 * k
            self._loop.call_later(delay, self._deliver, datagram, upstream)

    def _deliver(self, data: bytes, upstream: bool) -> None:
        if upstream:
            if self._sim_side is not None and self._sim_side.transport is not None:
                self._sim_side.transport.sendto(data)
        elif self._gcs_side is not None and self._gcs_side.transport is not None and self.gcs_address:
            with contextlib.suppress(OSError):
                self._gcs_side.transport.sendto(data, self.gcs_address)
