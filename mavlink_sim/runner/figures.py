"""The figures of a run, drawn in a process of their own (``python -m mavlink_sim.runner.figures``).

nsb-run starts this worker when the mission starts: it imports matplotlib and draws once (about 0.6 s of
CPU) while the mission flies, then waits for :class:`FigureJob` values. The runner hands it the first
300 s as soon as the tlog and the track are complete past them, as a *background* job: a child forked at
a lower priority draws those while the mission goes on, so they take only CPU the mission leaves. After
the run the rest follows in one job (with the maps' marks from the report); the worker draws it in two
processes (it forks once: a process without threads, so this is safe), together with whatever the
background child had not finished (it is ended), and answers with the files written. The runner never
imports matplotlib, and after the mission only the whole-mission figures are left to draw.

Jobs and answers cross the pipes as length-prefixed pickles: both ends are this module, in processes of
the same user. A worker that fails to start, dies or does not answer in time costs nothing but the wait:
the runner then draws the missing figures itself (:func:`draw_here`).
"""

from __future__ import annotations

import contextlib
import gc
import importlib
import logging
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from mavlink_sim.runner.plots import FIGURES, MapLayers, PathData, draw_figures
from mavlink_sim.runner.tlog_read import Series

__all__ = ["FigureJob", "FigureWorker", "draw_here", "main"]

_log = logging.getLogger(__name__)
_LENGTH = struct.Struct(">I")


@dataclass(frozen=True)
class FigureJob:
    """Some of the figures of one run and what they are drawn from (see :func:`~mavlink_sim.runner.plots.draw_figures`).

    Attributes
    ----------
    names
        Which of :data:`~mavlink_sim.runner.plots.FIGURES` to draw.
    background
        Draw it at a lower priority while the next job is awaited (see :func:`main`).
    """

    out_dir: Path
    layers: MapLayers
    path: PathData | None
    named: dict[str, Series]
    t0_s: float
    title: str
    names: tuple[str, ...]
    background: bool = False


def draw_here(job: FigureJob) -> list[Path]:
    """Draw a job's figures in this process."""
    return draw_figures(
        job.out_dir, job.layers, job.path, job.named, t0_s=job.t0_s, title=job.title, only=set(job.names)
    )


# --- framing ----------------------------------------------------------------------------------------------


def _write(stream: IO[bytes], value: object) -> None:
    data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_LENGTH.pack(len(data)) + data)
    stream.flush()


def _read_exactly(fd: int, count: int, deadline: float | None) -> bytes | None:
    """``count`` bytes from ``fd``; None at end of file or when ``deadline`` (monotonic) passes first."""
    chunks: list[bytes] = []
    while count > 0:
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0.0 or not select.select([fd], [], [], left)[0]:
                return None
        chunk = os.read(fd, count)
        if not chunk:
            return None
        chunks.append(chunk)
        count -= len(chunk)
    return b"".join(chunks)


def _read(fd: int, deadline: float | None = None) -> object | None:
    """One value from ``fd``; None at end of file or past ``deadline``."""
    head = _read_exactly(fd, _LENGTH.size, deadline)
    if head is None:
        return None
    body = _read_exactly(fd, _LENGTH.unpack(head)[0], deadline)
    return None if body is None else pickle.loads(body)  # written by this module, same user


# --- the worker's side ------------------------------------------------------------------------------------


def _fork_drawing(job: FigureJob, nice: int = 0) -> tuple[int, int]:
    """Draw ``job`` in a forked child (at ``nice`` more niceness); returns its pid and the pipe it answers on."""
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: draw, answer through the pipe, leave without any clean-up
        os.close(read_end)
        status = 0
        try:
            if nice:
                os.nice(nice)
            with os.fdopen(write_end, "wb") as out:
                try:
                    _write(out, ("ok", draw_here(job)))
                except Exception:  # reported to the parent, which reports it to the runner
                    _write(out, ("error", traceback.format_exc()))
        except BaseException:  # nothing may escape a forked child
            status = 1
        os._exit(status)
    os.close(write_end)
    return pid, read_end


def _collect(pid: int, read_end: int) -> list[Path]:
    """The files a forked drawing wrote (waits for it); raises if it failed."""
    try:
        answer = _read(read_end)
    finally:
        os.close(read_end)
        os.waitpid(pid, 0)
    if not isinstance(answer, tuple) or answer[0] != "ok":
        raise RuntimeError(answer[1] if isinstance(answer, tuple) else "the drawing process died")
    return list(answer[1])


def _in_two(job: FigureJob) -> list[Path]:
    """Draw a job's figures in two processes (a forked child takes every other one); the files in order."""
    names = [name for name in FIGURES if name in job.names]
    if len(names) < 2 or not hasattr(os, "fork"):
        return draw_here(job)
    mine, theirs = names[0::2], names[1::2]
    pid, read_end = _fork_drawing(_subset(job, theirs))
    try:
        written = draw_here(_subset(job, mine))
    finally:
        theirs_written = _collect(pid, read_end)
    return sorted(written + theirs_written, key=lambda p: FIGURES.index(p.stem))


def _subset(job: FigureJob, names: Sequence[str]) -> FigureJob:
    return FigureJob(job.out_dir, job.layers, job.path, job.named, job.t0_s, job.title, tuple(names))


class _Background:
    """A job drawn meanwhile by a niced child (the first 300 s, while the mission flies)."""

    NICE = 10

    def __init__(self, job: FigureJob) -> None:
        self.names = job.names
        self.pid, self.read_end = _fork_drawing(job, self.NICE)

    def finish(self) -> tuple[list[Path], tuple[str, ...]]:
        """The files it wrote, and the figures still to draw: all of them if it had not finished (it is ended)."""
        done, _ = os.waitpid(self.pid, os.WNOHANG)
        if done == 0:  # still drawing at the end of the mission: the next job draws these at full priority
            with contextlib.suppress(OSError):
                os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
            os.close(self.read_end)
            return [], self.names
        try:
            answer = _read(self.read_end)
        finally:
            os.close(self.read_end)
        if isinstance(answer, tuple) and answer[0] == "ok":
            return list(answer[1]), ()
        return [], self.names


def _warm_up() -> None:
    """Import matplotlib and draw once (fonts, mathtext's parser, the PNG writer) while the mission flies."""
    import io  # noqa: PLC0415 - only the worker needs these

    from matplotlib.figure import Figure  # noqa: PLC0415 - matplotlib only in this process

    fig = Figure(figsize=(1.0, 1.0))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot([0.0, 1.0], [0.0, 1.0], label="$\\chi_{NSB}$")
    ax.set_title("$U_{NSB}$")
    ax.legend()
    fig.tight_layout()
    fig.savefig(io.BytesIO(), format="png", dpi=20)
    # what is loaded now is shared with every child it forks: out of the collector's sight, or each child's
    # first collections would touch (and so copy) every page of it
    gc.collect()
    gc.freeze()


def main() -> int:
    """The worker: jobs from stdin, answers (``("ok", files)`` or ``("error", text)``) to stdout, until EOF.

    A ``background`` job is drawn by a niced child while the worker waits for the next job, and answered
    just before that one; whatever it had not finished by then is drawn with the next job.
    """
    _warm_up()
    stdout = sys.stdout.buffer
    background: _Background | None = None
    while True:
        job = _read(sys.stdin.fileno())
        if job is None:
            if background is not None:
                background.finish()  # ends it if it is still drawing: nobody is waiting for it any more
            return 0
        try:
            if not isinstance(job, FigureJob):
                raise TypeError(f"not a FigureJob: {type(job).__name__}")
            if background is not None:
                written, missing = background.finish()
                background = None
                _write(stdout, ("ok", written))
                job = _subset(job, (*job.names, *missing))
            if job.background and hasattr(os, "fork"):
                background = _Background(job)
                continue
            _write(stdout, ("ok", _in_two(job)))
        except Exception:  # the runner draws what is missing itself
            _write(stdout, ("error", traceback.format_exc()))


# --- the runner's side ------------------------------------------------------------------------------------


class FigureWorker:
    """The runner's handle on a worker process; every failure falls back to drawing in the runner."""

    def __init__(self, *, start: bool = True) -> None:
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")  # no threads: it forks
        self._process: subprocess.Popen[bytes] | None = None
        self._pending: list[FigureJob] = []
        if not start:
            return  # every job is drawn in the runner
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "mavlink_sim.runner.figures"],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                env=env,
            )
        except OSError as exc:
            _log.warning("figure process: cannot start (%s); drawing in the runner", exc)

    def submit(self, job: FigureJob) -> None:
        """Hand a job over (it waits while the worker finishes the previous one)."""
        self._pending.append(job)
        process = self._process
        if process is None or process.stdin is None:
            return
        try:
            _write(process.stdin, job)
        except OSError as exc:
            _log.warning("figure process: %s; drawing in the runner", exc)
            self._stop()

    def results(self, timeout_s: float = 60.0) -> list[Path]:
        """The files of every submitted job, in :data:`~mavlink_sim.runner.plots.FIGURES` order; the worker ends."""
        written: list[Path] = []
        deadline = time.monotonic() + timeout_s
        for job in self._pending:
            answer = None
            process = self._process
            if process is not None and process.stdout is not None:
                answer = _read(process.stdout.fileno(), deadline)
                if answer is None:
                    _log.warning("figure process: no answer (status %s); drawing in the runner", process.poll())
                    self._stop()
            if isinstance(answer, tuple) and answer[0] == "ok":
                _log.info("figure process drew %s", ", ".join(p.stem for p in answer[1]) or "nothing (drawn later)")
                written += answer[1]
                continue
            if isinstance(answer, tuple):
                _log.warning("figure process: %s", answer[1])
            try:
                written += draw_here(job)
            except (OSError, ValueError) as exc:
                _log.error("figures: %s", exc)
        self.close()
        unique = {path.stem: path for path in written}  # a figure drawn again (a later job) is one file
        return sorted(unique.values(), key=lambda p: FIGURES.index(p.stem))

    def close(self) -> None:
        """End the worker (idempotent); jobs not collected are dropped."""
        self._pending.clear()
        self._stop()

    def _stop(self) -> None:
        process, self._process = self._process, None
        if process is None:
            return
        if process.stdin is not None:
            with contextlib.suppress(OSError):
                process.stdin.close()
        try:
            process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        if process.stdout is not None:
            process.stdout.close()


if __name__ == "__main__":
    # run the module's own main, not __main__'s copy: the jobs unpickle as the module's classes
    sys.exit(importlib.import_module("mavlink_sim.runner.figures").main())
