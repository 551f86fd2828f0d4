"""A one-line live progress bar on stderr: targets reached / total, simulated time, speed-up factor."""

from __future__ import annotations

import time
from typing import TextIO

__all__ = ["ProgressBar", "render_progress"]


def render_progress(
    done: int,
    total: int,
    sim_time_s: float | None,
    speedup: float | None,
    *,
    label: str = "targets",
    width: int = 24,
) -> str:
    """The bar as one line of text (no line ending).

    Examples
    --------
    >>> render_progress(5, 22, 123.4, 187.0)
    '[#####-------------------]  5/22 targets  t=123.4 s  x187'
    """
    fraction = 0.0 if total <= 0 else min(max(done / total, 0.0), 1.0)
    filled = round(fraction * width)
    bar = "#" * filled + "-" * (width - filled)
    digits = len(str(max(total, 0)))
    text = f"[{bar}] {done:>{digits}}/{total} {label}"
    if sim_time_s is not None:
        text += f"  t={sim_time_s:.1f} s"
    if speedup is not None:
        text += f"  x{speedup:.0f}" if speedup >= 10 else f"  x{speedup:.1f}"
    return text


class ProgressBar:
    """Redraws :func:`render_progress` in place (carriage return), at most every ``interval_s``.

    Parameters
    ----------
    stream
        Where to draw (stderr); nothing is written when ``enabled`` is false (``--quiet``). The bar itself is
        only drawn on a terminal (``isatty``); into a file or pipe only the :meth:`message` lines go.
    enabled
        Draw at all.
    interval_s
        Minimum wall time between redraws; a change of ``done`` always redraws.
    force_bar
        Draw the bar even when ``stream`` is not a terminal.
    """

    def __init__(
        self, stream: TextIO, enabled: bool = True, interval_s: float = 0.25, *, force_bar: bool = False
    ) -> None:
        self._stream = stream
        self._enabled = enabled
        self._interval_s = interval_s
        self._last_draw = -float("inf")
        self._last_done = -1
        self._width = 0
        isatty = getattr(stream, "isatty", None)
        self._bar = enabled and (force_bar or (callable(isatty) and bool(isatty())))

    def update(
        self, done: int, total: int, sim_time_s: float | None, speedup: float | None, *, label: str = "targets"
    ) -> None:
        """Redraw if due."""
        if not self._bar:
            return
        now = time.monotonic()
        if done == self._last_done and now - self._last_draw < self._interval_s:
            return
        self._last_draw, self._last_done = now, done
        text = render_progress(done, total, sim_time_s, speedup, label=label)
        pad = max(self._width - len(text), 0)
        self._width = len(text)
        self._stream.write("\r" + text + " " * pad)
        self._stream.flush()

    def message(self, text: str) -> None:
        """Print a line above the bar (the bar is redrawn on the next update)."""
        if not self._enabled:
            return
        self._stream.write("\r" + " " * self._width + "\r" + text + "\n")
        self._width = 0
        self._last_done = -1
        self._stream.flush()

    def close(self) -> None:
        """End the bar's line."""
        if self._enabled and self._width:
            self._stream.write("\n")
            self._stream.flush()
            self._width = 0
