"""pytest plugin (entry point ``nsb_sim``): fixtures that start the simulator in a subprocess.

``nsb_sim_factory`` is a function that starts ``nsb-sim`` and returns a :class:`SimHandle`; every
simulator it started is stopped (SIGTERM, then SIGKILL) when the test ends::

    def test_my_companion(nsb_sim_factory):
        sim = nsb_sim_factory(lockstep=True, plan="mission.plan")
        connect(sim.client_endpoint)          # e.g. "udpout:127.0.0.1:40123"

``nsb_sim`` is one simulator with the installed Echo Park world, real time, listening on a free
loopback UDP port (``udpin:127.0.0.1:0``; the bound port is read from the ``nsb-sim: ready`` line).

Keyword arguments of the factory: ``world`` (path, default Echo Park), ``plan``, ``lockstep``,
``speedup``, ``autopilot`` (``"ardupilot"`` / ``"px4"``), ``listen`` (endpoint strings; default one free
``udpin`` port; a ``udpout:`` endpoint makes the simulator talk first, for clients like MAVSDK that
listen), ``params`` (name -> value), ``track`` (CSV path), ``seed``, ``extra_args``, ``ready_timeout_s``.
"""

from __future__ import annotations

import os
import selectors
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import pytest

__all__ = ["SimHandle", "SimStartError", "nsb_sim", "nsb_sim_factory", "start_simulator"]


class SimStartError(RuntimeError):
    """The simulator did not print its ready line; the message carries its stderr."""


@dataclass
class SimHandle:
    """A running simulator subprocess.

    Attributes
    ----------
    endpoints
        The endpoints it opened, as printed on its ready line (actual ports).
    endpoint
        The first of them (e.g. ``"udpin:127.0.0.1:40123"``).
    client_endpoint
        What a client should connect to for :attr:`endpoint` (``udpin`` -> ``udpout``, ``tcpin`` -> ``tcp``).
    port
        The port of :attr:`endpoint`.
    """

    process: subprocess.Popen[str]
    endpoints: tuple[str, ...]
    stderr_path: str
    track: str | None = None
    _stopped: bool = field(default=False, repr=False)

    @property
    def endpoint(self) -> str:
        """The first endpoint."""
        return self.endpoints[0]

    @property
    def client_endpoint(self) -> str:
        """The peer side of :attr:`endpoint`."""
        kind, _, rest = self.endpoint.partition(":")
        peer = {"udpin": "udpout", "udpout": "udpin", "tcpin": "tcp"}.get(kind, kind)
        return f"{peer}:{rest}"

    @property
    def port(self) -> int:
        """Port of :attr:`endpoint`."""
        return int(self.endpoint.rsplit(":", 1)[1])

    def stderr(self) -> str:
        """What the simulator wrote on stderr so far."""
        return Path(self.stderr_path).read_text(encoding="utf-8", errors="replace")

    def stop(self, timeout_s: float = 5.0) -> int:
        """SIGTERM (then SIGKILL after ``timeout_s``); returns the exit status."""
        if not self._stopped:
            self._stopped = True
            if self.process.poll() is None:
                self.process.terminate()
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout_s)
            if self.process.stdout is not None:
                self.process.stdout.close()
            with _suppress_os_error():
                os.unlink(self.stderr_path)
        return int(self.process.returncode)


class _suppress_os_error:  # noqa: N801 - used like contextlib.suppress
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> bool:
        return exc[0] is not None and issubclass(exc[0], OSError)  # type: ignore[arg-type]


def start_simulator(  # noqa: PLR0912 - one branch per option
    *,
    world: str | os.PathLike[str] | None = None,
    plan: str | os.PathLike[str] | None = None,
    lockstep: bool = False,
    speedup: float | None = None,
    autopilot: str = "ardupilot",
    listen: Sequence[str] = ("udpin:127.0.0.1:0",),
    params: Mapping[str, float] | None = None,
    track: str | os.PathLike[str] | None = None,
    seed: int | None = None,
    extra_args: Sequence[str] = (),
    ready_timeout_s: float = 20.0,
) -> SimHandle:
    """Start ``python -m mavlink_sim`` and wait for its ready line; :class:`SimStartError` if it fails."""
    args = [sys.executable, "-m", "mavlink_sim", "--autopilot", autopilot]
    if world is not None:
        args += ["--world", os.fspath(world)]
    if plan is not None:
        args += ["--plan", os.fspath(plan)]
    if lockstep:
        args.append("--lockstep")
    elif speedup is not None:
        args += ["--speedup", repr(float(speedup))]
    for endpoint in listen:
        args += ["--listen", endpoint]
    for name, value in (params or {}).items():
        args += ["--param", f"{name}={value}"]
    if track is not None:
        args += ["--track", os.fspath(track)]
    if seed is not None:
        args += ["--seed", str(seed)]
    args += list(extra_args)
    fd, stderr_path = tempfile.mkstemp(prefix="nsb-sim-", suffix=".stderr")
    with os.fdopen(fd, "w") as stderr_file:
        process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=stderr_file, text=True, bufsize=1)
    assert process.stdout is not None
    deadline = time.monotonic() + ready_timeout_s
    line = ""
    with selectors.DefaultSelector() as selector:
        selector.register(process.stdout, selectors.EVENT_READ)
        while time.monotonic() < deadline:
            if selector.select(timeout=0.1):
                line = process.stdout.readline()
                if line.startswith("nsb-sim: ready") or not line:
                    break
            if process.poll() is not None:
                break
    handle = SimHandle(process, tuple(line.split()[2:]), stderr_path, os.fspath(track) if track else None)
    if not line.startswith("nsb-sim: ready"):
        handle.stop()
        detail = Path(stderr_path).read_text(encoding="utf-8", errors="replace") if Path(stderr_path).exists() else ""
        msg = f"nsb-sim did not become ready (exit {process.returncode}): {detail.strip()}"
        raise SimStartError(msg)
    return handle


@pytest.fixture
def nsb_sim_factory() -> Iterator[Callable[..., SimHandle]]:
    """A function that starts simulators (see :func:`start_simulator`); all are stopped afterwards."""
    started: list[SimHandle] = []

    def factory(**kwargs: object) -> SimHandle:
        handle = start_simulator(**kwargs)  # type: ignore[arg-type]
        started.append(handle)
        return handle

    yield factory
    for handle in started:
        handle.stop()


@pytest.fixture
def nsb_sim(nsb_sim_factory: Callable[..., SimHandle]) -> SimHandle:
    """One simulator: Echo Park world, real time, on a free loopback UDP port."""
    return nsb_sim_factory()
