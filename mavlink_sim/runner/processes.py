"""Child processes of a run (simulator, companion): start, wait for the ready line, log, stop cleanly.

Each child's stdout and stderr go through one pipe that a drain task copies to a log file, so a chatty
child never blocks on a full pipe, and the first line starting with the ready prefix (``nsb-sim: ready``,
``nsb-companion: ready``) is noticed. Stopping is SIGTERM, a grace period, then SIGKILL.

Starting is plain :class:`subprocess.Popen`, with no event loop needed: nsb-run starts its children first
thing, before it has even imported what it needs to check the scenario, so they load their modules while
the runner loads its own. The event loop takes the pipe over when it first waits on the child (the pipe
holds what the child printed meanwhile); the child has exited when the pipe reaches its end (it is then
reaped in a worker thread, the only blocking call). asyncio itself is imported only there, where something
waits on a child: the children start before the runner has spent the ~0.05 s it takes to import.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time
from collections import deque
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import asyncio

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
        self._process: subprocess.Popen[bytes] | None = None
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
        """Exit status once it has exited (and the drain has seen it), else None."""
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
        self.spawn(ready_prefix)
        return await self.wait_ready(timeout_s)

    def spawn(self, ready_prefix: str) -> None:
        """Start the child (no event loop needed); its output is read once something waits on it.

        Raises
        ------
        ProcessFailedError
            The command cannot be started.
        """
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._ready_prefix = ready_prefix
        try:
            self._process = subprocess.Popen(
                self.argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env
            )
        except OSError as exc:
            raise ProcessFailedError(f"{self.name}: cannot start {self.argv[0]}: {exc}") from exc

    async def _drained(self) -> asyncio.Task[None]:
        """The task copying the child's output (started on the running loop at the first call)."""
        import asyncio  # noqa: PLC0415 - see the module's docstring

        assert self._process is not None
        assert self._process.stdout is not None
        if self._drain is None:
            loop = asyncio.get_running_loop()
            reader = asyncio.StreamReader()
            await loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(reader), self._process.stdout)
            self._ready = loop.create_future()
            self._drain = asyncio.create_task(self._copy_output(reader), name=f"runner.drain.{self.name}")
        return self._drain

    async def wait_ready(self, timeout_s: float) -> str:
        """Wait for the ready line of a started child; returns that line.

        Raises
        ------
        ProcessFailedError
            The child exited, or printed no ready line within ``timeout_s``.
        """
        import asyncio  # noqa: PLC0415 - see the module's docstring

        drain = await self._drained()
        assert self._ready is not None
        assert self._process is not None
        ready = self._ready
        futures: list[asyncio.Future[Any]] = [ready, drain]
        done, _ = await asyncio.wait(futures, timeout=timeout_s, return_when=asyncio.FIRST_COMPLETED)
        if ready in done:
            return ready.result()
        if drain in done:
            raise ProcessFailedError(
                f"{self.name} exited with status {self._process.returncode} before it was ready "
                f"(log {self.log_path}):\n{self.tail()}"
            )
        raise ProcessFailedError(
            f"{self.name} printed no {self._ready_prefix!r} line within {timeout_s:.0f} s (log {self.log_path}):\n"
            f"{self.tail()}"
        )

    async def _copy_output(self, reader: asyncio.StreamReader) -> None:
        import asyncio  # noqa: PLC0415 - see the module's docstring

        assert self._process is not None
        with self.log_path.open("wb") as log:
            while True:
                line = await reader.readline()
                if not line:
                    break
                log.write(line)
                log.flush()
                text = line.decode("utf-8", "replace").rstrip()
                self._tail.append(text)
                if self._ready is not None and not self._ready.done() and text.startswith(self._ready_prefix):
                    self._ready.set_result(text)
        # end of the pipe: the child has exited (or is about to: it closed its output), reap it
        if self._process.poll() is None:
            await asyncio.to_thread(self._process.wait)

    async def wait_exit(self) -> int:
        """Wait until the child exits (for watching it during a run)."""
        import asyncio  # noqa: PLC0415 - see the module's docstring

        await asyncio.shield(await self._drained())
        assert self._process is not None
        code = self._process.returncode
        assert code is not None
        return code

    async def stop(self, grace_s: float = 5.0) -> int | None:
        """SIGTERM, wait up to ``grace_s``, then SIGKILL; returns the exit status (None if never started)."""
        import asyncio  # noqa: PLC0415 - see the module's docstring

        process = self._process
        if process is None:
            return None
        if process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                process.send_signal(signal.SIGTERM)
        try:
            await asyncio.wait_for(self.wait_exit(), grace_s)
        except TimeoutError:
            with contextlib.suppress(ProcessLookupError):
                process.kill()
            try:
                await asyncio.wait_for(self.wait_exit(), 2.0)
            except TimeoutError:  # the pipe is held open by something else: reap the child directly
                _reap(process)
        return process.returncode

    def kill_now(self) -> None:
        """SIGKILL and reap at once, without an event loop (a run abandoned before it started)."""
        process = self._process
        if process is None:
            return
        if process.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                process.kill()
        _reap(process)


def _reap(process: subprocess.Popen[bytes], timeout_s: float = 2.0) -> None:
    deadline = time.monotonic() + timeout_s
    while process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    if process.stdout is not None:
        process.stdout.close()
