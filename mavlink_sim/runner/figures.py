"""The figures of a run, drawn in a process of their own (``python -m mavlink_sim.runner.figures``).

nsb-run starts this worker when the mission starts: it imports matplotlib and draws once (about 0.6 s of
CPU) while the mission flies, then waits for :class:`FigureJob` values. A job is drawn by children the
worker forks for it (a process without threads, so this is safe), and the worker reads the next job
while they draw, so jobs handed over one after the other draw at the same time on every core.
The runner hands it the first 300 s as soon as the tlog and the track are complete past them, as a
*background* job (its children niced, so they take only CPU the mission leaves); after the run, the
whole-mission time series as soon as the tlog is read, then the maps once the track is (with their
marks), while the runner computes the report. Whatever the background job had not finished when the
next job came is ended and drawn with that job. The runner never imports matplotlib, and after the
mission only the whole-mission figures are left to draw.

Jobs and answers cross the pipes as length-prefixed pickles: both ends are this module, in processes of
the same user. A worker that fails to start, dies or does not answer in time costs nothing but the wait:
the runner then draws the missing figures itself (:func:`draw_here`).
"""

from __future__ import annotations

import contextlib
import dataclasses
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
from collections import deque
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


def _subset(job: FigureJob, names: Sequence[str]) -> FigureJob:
    return FigureJob(job.out_dir, job.layers, job.path, job.named, job.t0_s, job.title, tuple(names))


class _Child:
    """Some figures drawn by a forked child; :attr:`answer` once it has answered (or died)."""

    def __init__(self, job: FigureJob, names: Sequence[str], nice: int) -> None:
        self.names = tuple(names)
        self.pid, self.read_end = _fork_drawing(_subset(job, self.names), nice)
        self.answer: tuple[str, object] | None = None

    def collect(self) -> None:
        """Read its answer (the pipe is readable: it answered, or died) and reap it."""
        try:
            answer = _read(self.read_end)
        finally:
            os.close(self.read_end)
            os.waitpid(self.pid, 0)
        ok = isinstance(answer, tuple) and len(answer) == 2 and answer[0] in ("ok", "error")
        self.answer = answer if ok else ("error", f"{', '.join(self.names)}: the drawing process died")  # type: ignore[assignment]

    def kill(self) -> None:
        """End it unanswered (nobody waits for it any more)."""
        with contextlib.suppress(OSError):
            os.kill(self.pid, signal.SIGKILL)
        os.waitpid(self.pid, 0)
        os.close(self.read_end)


class _Entry:
    """A job being drawn by forked children; answered in the order the jobs came.

    A job's figures are drawn by two children (every other figure each: a process draws its second
    figure with its caches warm, so two figures in one child cost less than one in each of two). A
    *background* job has a niced child per figure and stays open until the next job or the end of the
    input closes it: the figures not finished by then are ended, and drawn with the next job.
    """

    NICE = 10

    def __init__(self, job: FigureJob | None) -> None:
        self.background = job is not None and job.background
        self.open = self.background
        self.fixed: tuple[str, object] | None = None
        names = [] if job is None else [name for name in FIGURES if name in job.names]
        if job is None or not names:
            self.children: list[_Child] = []
        elif self.background:
            self.children = [_Child(job, (name,), self.NICE) for name in names]
        else:
            self.children = [_Child(job, part, 0) for part in (names[0::2], names[1::2]) if part]

    @classmethod
    def answered(cls, answer: tuple[str, object]) -> _Entry:
        """A job answered already (drawn here, or refused), queued behind those still drawing."""
        entry = cls(None)
        entry.fixed = answer
        return entry

    def pending(self) -> list[_Child]:
        return [child for child in self.children if child.answer is None]

    def close(self) -> tuple[str, ...]:
        """Close a background job: end its unfinished children; returns the figures it did not draw."""
        self.open = False
        missing: list[str] = []
        for child in self.children:
            if child.answer is None:
                child.kill()
                child.answer = ("missing", child.names)
            if child.answer[0] != "ok":
                missing += child.names
        return tuple(missing)

    def done(self) -> bool:
        return not self.open and not self.pending()

    def answer(self) -> tuple[str, object]:
        if self.fixed is not None:
            return self.fixed
        written: list[Path] = []
        errors: list[str] = []
        for child in self.children:
            assert child.answer is not None
            kind, value = child.answer
            if kind == "ok":
                written += value  # type: ignore[arg-type]
            elif kind == "error":
                errors.append(str(value))
        if errors and not self.background:  # a background job's failures are drawn again with the next job
            return "error", "\n".join(errors)
        return "ok", sorted(written, key=lambda p: FIGURES.index(p.stem))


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

    A job is drawn by children forked for it (:class:`_Entry`), and the next job is read while they draw,
    so jobs handed over one after the other (the time series, then the maps) draw at once on every core. A
    ``background`` job's children are niced; it is answered when the next job comes, and whatever it had
    not finished by then is drawn with that job. Without ``fork`` every job is drawn here, in turn.
    """
    _warm_up()
    stdin, stdout = sys.stdin.fileno(), sys.stdout.buffer
    entries: deque[_Entry] = deque()
    reading = True
    while reading:
        while entries and entries[0].done():
            _write(stdout, entries.popleft().answer())
        waiting = {child.read_end: child for entry in entries for child in entry.pending()}
        readable, _, _ = select.select([stdin, *waiting], [], [])
        for fd in readable:
            if fd in waiting:
                waiting[fd].collect()
        if stdin not in readable:
            continue
        job = _read(stdin)
        if job is None:  # the runner has every answer it wanted: end what is still drawing
            reading = False
            for entry in entries:
                for child in entry.pending():
                    child.kill()
            continue
        try:
            if not isinstance(job, FigureJob):
                raise TypeError(f"not a FigureJob: {type(job).__name__}")
            missing = tuple(name for entry in entries if entry.open for name in entry.close())
            job = dataclasses.replace(job, names=(*job.names, *missing)) if missing else job
            entries.append(_Entry(job) if hasattr(os, "fork") else _Entry.answered(("ok", draw_here(job))))
        except Exception:  # the runner draws what is missing itself
            entries.append(_Entry.answered(("error", traceback.format_exc())))
    return 0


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
