"""Child processes of a run (simulator, companion): start, wait for the ready line, log, stop cleanly.

Each child's stdout and stderr go through one pipe that a drain task copies to a log file, so a chatty
child never blocks on a full pipe, and the first line starting with the ready prefix (``nsb-sim: ready``,
``nsb-companion: ready``) is noticed. Stopping is SIGTERM, a grace period, then SIGKILL.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["ChildProcess", "ProcessFailedError"]


class ProcessFailedError(RuntimeError):
    """A child exited or stayed silent before it was ready."""


class ChildProcess:
    """One child process.

    Parameters
    ----------
    name
        Short name for messages (``nsb-sim``).
    argv
        Command line.
    log_path
        File that receives the child's stdout and stderr.
    """

    def __init__(self, name: str, argv: Sequence[str], log_path: str | Path) -> None:
        self.name = name
        self.argv = tuple(argv)
        self.log_path = Path(log_path)
        self._process: asyncio.subprocess.Process | None = None
        self._drain: asyncio.Task[None] | None = None
        self._ready: asyncio.Future[str] | None = None
        self._tail: deque[str] = deque(maxlen=20)
        self._ready_prefix = ""

    @property
    def pid(self) -> int | None:
        """Process id once started."""
        return None if self._process is None else self._process.pid

    @property
    def returncode(self) -> int | None:
        """Exit status once it has exited, else None."""
        return None if self._process is None else self._process.returncode

    def tail(self) -> str:
        """The last lines the child printed (for error messages)."""
        return "\n".join(self._tail)

    async def start(self, ready_prefix: str, timeout_s: float) -> str:
        """Start the child and wait for its ready line; returns that line (:meth:`spawn`, :meth:`wait_ready`).

        Raises
        ------
        ProcessFailedError
            The child exited, or printed no ready line within ``timeout_s``.
        """
        await self.spawn(ready_prefix)
        return await self.wait_ready(timeout_s)

    async def spawn(self, ready_prefix: str) -> None:
        """Start the child (its output copied to the log, its ready line watched for); does not wait for it."""
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._ready_prefix = ready_prefix
        self._process = await asyncio.create_subprocess_exec(
            *self.argv,
            stdin=asyncio.subprocess.DEVNULL,
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.STDOUT,
            env=env,
        )
        self._ready = asyncio.get_running_loop().create_future()
        self._drain = asyncio.create_task(self._copy_output(ready_prefix), name=f"runner.drain.{self.name}")

    async def wait_ready(self, timeout_s: float) -> str:
        """Wait for the ready line of a child started with :meth:`spawn`; returns that line.

        Raises
        ------
        ProcessFailedError
            The child exited, or printed no ready line within ``timeout_s``.
        """
        assert self._process is not None
        assert self._ready is not None
        assert self._drain is not None
        ready = self._ready
        waiter: asyncio.Future[int] = asyncio.ensure_future(self._process.wait())
        futures: list[asyncio.Future[Any]] = [ready, waiter]
        try:
            done, _ = await asyncio.wait(futures, timeout=timeout_s, return_when=asyncio.FIRST_COMPLETED)
        finally:
            waiter.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await waiter
        if ready in done:
            return ready.result()
        if self._process.returncode is not None:
            await asyncio.wait({self._drain}, timeout=1.0)
            raise ProcessFailedError(
                f"{self.name} exited with status {self._process.returncode} before it was ready "
                f"(log {self.log_path}):\n{self.tail()}"
            )
        raise ProcessFailedError(
            f"{self.name} printed no {self._ready_prefix!r} line within {timeout_s:.0f} s (log {self.log_path}):\n"
            f"{self.tail()}"
        )

    async def _copy_output(self, ready_prefix: str) -> None:
        assert self._process is not None
        assert self._process.stdout is not None
        with self.log_path.open("wb") as log:
            while True:
                line = await self._process.stdout.readline()
                if not line:
                    break
                log.write(line)
                log.flush()
                text = line.decode("utf-8", "replace").rstrip()
                self._tail.append(text)
                if self._ready is not None and not self._ready.done() and text.startswith(ready_prefix):
                    self._ready.set_result(text)

    async def wait_exit(self) -> int:
        """Wait until the child exits (for watching it during a run)."""
        assert self._process is not None
        return await self._process.wait()

    async def stop(self, grace_s: float = 5.0) -> int | None:
        """SIGTERM, wait up to ``grace_s``, then SIGKILL; returns the exit status (None if never started)."""
        process = self._process
        if process is None:
            return None
        if process.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                process.send_signal(signal.SIGTERM)
            try:
                await asyncio.wait_for(process.wait(), grace_s)
            except TimeoutError:
                with contextlib.suppress(ProcessLookupError):
                    process.kill()
                await process.wait()
        if self._drain is not None:
            try:
                await asyncio.wait_for(self._drain, 2.0)
            except TimeoutError:
                self._drain.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await self._drain
        return process.returncode
