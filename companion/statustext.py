"""STATUSTEXT for the operator: at most 50 bytes a message, longer texts chunked, rate-limited.

Sans-I/O: :class:`StatusTextQueue` takes texts with :meth:`~StatusTextQueue.push` and hands back, on
:meth:`~StatusTextQueue.take`, the chunks that the token bucket allows now (a few per second, with a
small burst), oldest first. When the backlog is full the oldest texts are dropped and counted, so a
fault that repeats every period cannot flood the link or delay fresh news forever.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

__all__ = ["StatusChunk", "StatusTextQueue", "chunk_text"]

TEXT_BYTES = 50


@dataclass(frozen=True, slots=True)
class StatusChunk:
    """One STATUSTEXT to send: ``chunk_id`` 0 for a single message, else the group id."""

    severity: int
    text: str
    chunk_id: int = 0
    chunk_seq: int = 0


def _split(text: str) -> list[str]:
    """Split on character boundaries into pieces of at most 50 UTF-8 bytes."""
    pieces: list[str] = []
    current = ""
    for char in text:
        if len((current + char).encode("utf-8")) > TEXT_BYTES:
            pieces.append(current)
            current = char
        else:
            current += char
    pieces.append(current)
    return pieces


def chunk_text(severity: int, text: str, chunk_id: int) -> list[StatusChunk]:
    """The STATUSTEXT messages for ``text``: one if it fits, else a chunk group with ``chunk_id``.

    The receiver knows the last chunk by a NUL in its text; a last chunk of exactly 50 bytes has no
    room for one, so an empty chunk follows it.
    """
    if len(text.encode("utf-8")) <= TEXT_BYTES:
        return [StatusChunk(severity, text)]
    pieces = _split(text)
    if len(pieces[-1].encode("utf-8")) == TEXT_BYTES:
        pieces.append("")
    return [StatusChunk(severity, piece, chunk_id, seq) for seq, piece in enumerate(pieces)]


class StatusTextQueue:
    """Rate-limited backlog of operator texts.

    Parameters
    ----------
    rate_per_s
        Sustained messages per second.
    burst
        Messages that may go out at once after a quiet spell.
    backlog
        Most chunks kept waiting; beyond it the oldest are dropped (counted in :attr:`dropped`).
    """

    def __init__(self, rate_per_s: float = 4.0, burst: int = 8, backlog: int = 64) -> None:
        self._rate = rate_per_s
        self._burst = float(burst)
        self._tokens = float(burst)
        self._last_s: float | None = None
        self._queue: deque[StatusChunk] = deque()
        self._backlog = backlog
        self._next_id = 1
        self.dropped = 0

    def push(self, severity: int, text: str) -> None:
        """Queue ``text`` (chunked if longer than 50 bytes)."""
        chunks = chunk_text(severity, text, self._next_id)
        if len(chunks) > 1:
            self._next_id = self._next_id % 255 + 1
        for chunk in chunks:
            if len(self._queue) >= self._backlog:
                self._queue.popleft()
                self.dropped += 1
            self._queue.append(chunk)

    def rebase(self, now_s: float) -> None:
        """The clock changed: refill from ``now_s`` on (the tokens held so far are kept)."""
        self._last_s = now_s

    def take(self, now_s: float) -> list[StatusChunk]:
        """The chunks that may be sent at monotonic time ``now_s``."""
        if self._last_s is not None and now_s > self._last_s:  # a clock that went back refills nothing
            self._tokens = min(self._burst, self._tokens + (now_s - self._last_s) * self._rate)
        self._last_s = now_s
        out: list[StatusChunk] = []
        while self._queue and self._tokens >= 1.0:
            out.append(self._queue.popleft())
            self._tokens -= 1.0
        return out

    def __len__(self) -> int:
        return len(self._queue)
