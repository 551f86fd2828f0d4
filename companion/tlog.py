"""Telemetry log writer in the standard ``.tlog`` format that MAVProxy, QGroundControl and pymavlink use.

A ``.tlog`` is a plain concatenation of records, each being

- an 8-byte **big-endian** unsigned integer: the time the frame was seen, in microseconds since
  the Unix epoch (UTC), then
- the raw MAVLink frame bytes exactly as they travelled on the wire (MAVLink 1 or 2, signed or not).

There is no file header and no record length: readers (``pymavlink.mavutil.mavlink_connection`` on
a ``*.tlog`` path, ``mavlogdump.py``) read the timestamp and then let the MAVLink parser find the
frame's end. A frame must therefore be one complete MAVLink packet.

The writer sits on the control loop, so it

- buffers records in memory and writes them with one system call when the buffer reaches
  ``buffer_bytes`` or ``flush_interval_s`` has passed since the last write (monotonic clock), and on
  :meth:`TlogWriter.flush` / :meth:`TlogWriter.close`;
- **never raises into the caller on a disk error**: a failed write drops the buffered records,
  counts them (:attr:`TlogWriter.records_dropped`, :attr:`TlogWriter.write_errors`), cuts the file
  back to its last complete record so it stays readable, and logs a WARNING once (later failures
  are only counted; :meth:`TlogWriter.close` logs the totals). Writing resumes when the disk does.

Only opening the file (at start-up, a configuration error) raises :class:`OSError`, whose text
names the path. Programming errors (a frame that is not bytes, an empty frame, a time outside
0 .. 2**64-1 microseconds) raise :class:`TypeError` / :class:`ValueError` as usual.

This module does not import pymavlink; the tests read its output back with pymavlink.
"""

from __future__ import annotations

import logging
import os
import struct
import time
from pathlib import Path
from types import TracebackType
from typing import Self

__all__ = ["TlogWriter"]

_LOG = logging.getLogger(__name__)

_STAMP = struct.Struct(">Q")
_MAX_US = (1 << 64) - 1


class TlogWriter:
    """Append timestamped MAVLink frames to a ``.tlog`` file.

    Parameters
    ----------
    path
        The file to write. Its directory must exist.
    append
        Keep existing content and add to the end (MAVProxy's ``--append-log``); by default the
        file is truncated.
    buffer_bytes
        Write to disk once this many bytes are buffered.
    flush_interval_s
        Also write when this long has passed since the last write (checked on each
        :meth:`write`), so a crash loses at most about this much log.

    Raises
    ------
    OSError
        If the file cannot be opened (the message names the path).
    ValueError
        If ``buffer_bytes`` or ``flush_interval_s`` is not positive.

    Examples
    --------
    >>> with TlogWriter(path) as tlog:  # doctest: +SKIP
    ...     tlog.write(frame_bytes)  # stamped with the current time
    ...     tlog.write(frame_bytes, unix_time_us=1_700_000_000_000_000)
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        append: bool = False,
        buffer_bytes: int = 64 * 1024,
        flush_interval_s: float = 1.0,
    ) -> None:
        if buffer_bytes <= 0:
            msg = f"TlogWriter: buffer_bytes must be positive, got {buffer_bytes}"
            raise ValueError(msg)
        if not flush_interval_s > 0.0:
            msg = f"TlogWriter: flush_interval_s must be positive, got {flush_interval_s}"
            raise ValueError(msg)
        self._path = Path(path)
        # Unbuffered: this class does its own buffering and must know exactly what reached the file.
        self._file = open(self._path, "ab" if append else "wb", buffering=0)  # noqa: SIM115 (closed in close())
        try:
            self._good_size = self._file.seek(0, os.SEEK_END)
        except OSError:  # character devices such as /dev/full cannot seek
            self._good_size = 0
        self._buffer = bytearray()
        self._buffered_records = 0
        self._buffer_bytes = buffer_bytes
        self._flush_interval_s = flush_interval_s
        self._last_flush_s = time.monotonic()
        self._closed = False
        self._records_written = 0
        self._records_dropped = 0
        self._write_errors = 0
        self._reported = False

    # ---------------------------------------------------------------------------------------------
    @property
    def path(self) -> Path:
        """The file being written."""
        return self._path

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has been called."""
        return self._closed

    @property
    def records_written(self) -> int:
        """Records that reached the file (not counting those still buffered)."""
        return self._records_written

    @property
    def records_dropped(self) -> int:
        """Records lost to disk errors or written after :meth:`close`."""
        return self._records_dropped

    @property
    def write_errors(self) -> int:
        """Failed writes to the file."""
        return self._write_errors

    # ---------------------------------------------------------------------------------------------
    def write(self, frame: bytes | bytearray | memoryview, unix_time_us: int | None = None) -> None:
        """Add one MAVLink frame, stamped with ``unix_time_us`` (default: now, wall clock).

        Never raises on a disk error (see the module docstring). A write after :meth:`close` is
        counted as dropped.

        Parameters
        ----------
        frame
            One complete raw MAVLink packet (v1 or v2).
        unix_time_us
            Microseconds since the Unix epoch; the current wall-clock time if omitted.

        Raises
        ------
        TypeError
            If ``frame`` is not bytes-like or ``unix_time_us`` is not an int.
        ValueError
            If ``frame`` is empty or ``unix_time_us`` is outside 0 .. 2**64-1.
        """
        given: object = frame  # checked at run time too: callers are not always type-checked
        if not isinstance(given, bytes | bytearray | memoryview):
            msg = f"TlogWriter.write: frame must be bytes, got {type(given).__name__}"
            raise TypeError(msg)
        if len(frame) == 0:
            msg = "TlogWriter.write: frame is empty"
            raise ValueError(msg)
        if unix_time_us is None:
            unix_time_us = time.time_ns() // 1000
        elif isinstance(unix_time_us, bool) or not isinstance(unix_time_us, int):
            msg = f"TlogWriter.write: unix_time_us must be an int, got {type(unix_time_us).__name__}"
            raise TypeError(msg)
        elif not 0 <= unix_time_us <= _MAX_US:
            msg = f"TlogWriter.write: unix_time_us {unix_time_us} is outside 0 .. 2**64-1"
            raise ValueError(msg)
        if self._closed:
            self._records_dropped += 1
            self._report_once("write after close")
            return
        self._buffer += _STAMP.pack(unix_time_us)
        self._buffer += frame
        self._buffered_records += 1
        if len(self._buffer) >= self._buffer_bytes or time.monotonic() - self._last_flush_s >= self._flush_interval_s:
            self.flush()

    def write_batch(self, frames: list[bytes], unix_time_us: int | None = None) -> None:
        """Add several frames seen at the same time (one stamp, default now), in order.

        The same as :meth:`write` for each frame, for a fraction of the cost per frame (the companion
        logs every frame of a received datagram and everything it sent in answer this way).
        """
        if not frames:
            return
        if unix_time_us is None:
            unix_time_us = time.time_ns() // 1000
        if not all(frames):
            for frame in frames:
                if not frame:
                    self.write(frame, unix_time_us)  # raises the usual error
        stamp = _STAMP.pack(unix_time_us) if 0 <= unix_time_us <= _MAX_US else b""
        try:
            records = stamp.join(frames)  # with the stamp in front of it: a stamp before each frame, in one C loop
        except TypeError:
            for frame in frames:
                self.write(frame, unix_time_us)  # raises the usual error for the first that is not bytes
            raise
        if self._closed:
            self._records_dropped += len(frames)
            self._report_once("write after close")
            return
        if not stamp:
            msg = f"TlogWriter.write_batch: unix_time_us {unix_time_us} is outside 0 .. 2**64-1"
            raise ValueError(msg)
        buffer = self._buffer
        buffer += stamp
        buffer += records
        self._buffered_records += len(frames)
        if len(buffer) >= self._buffer_bytes or time.monotonic() - self._last_flush_s >= self._flush_interval_s:
            self.flush()

    def flush(self) -> None:
        """Write the buffered records to the file (to the OS; no fsync). Never raises on a disk error."""
        self._last_flush_s = time.monotonic()
        if self._closed or not self._buffer:
            return
        data = memoryview(self._buffer)
        try:
            done = 0
            while done < len(data):
                n = self._file.write(data[done:])
                if not n:  # nothing written (a non-blocking file that would block)
                    msg = "short write"
                    raise OSError(msg)
                done += n
        except OSError as exc:
            self._write_errors += 1
            self._records_dropped += self._buffered_records
            self._report_once(str(exc))
            self._restore_good_size()
        else:
            self._records_written += self._buffered_records
            self._good_size += len(data)
        finally:
            data.release()
            self._buffer.clear()
            self._buffered_records = 0

    def close(self) -> None:
        """Flush and close the file. Idempotent; never raises on a disk error."""
        if self._closed:
            return
        self.flush()
        self._closed = True
        try:
            self._file.close()
        except OSError as exc:
            self._write_errors += 1
            self._report_once(str(exc))
        if self._write_errors or self._records_dropped:
            _LOG.warning(
                "tlog %s: closed with %d records written, %d dropped, %d write errors",
                self._path,
                self._records_written,
                self._records_dropped,
                self._write_errors,
            )

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def __del__(self) -> None:
        # Last resort so a forgotten writer does not leak its descriptor; close() is the contract.
        if not getattr(self, "_closed", True):
            self._closed = True
            self._file.close()

    # ---------------------------------------------------------------------------------------------
    def _report_once(self, reason: str) -> None:
        if not self._reported:
            self._reported = True
            _LOG.warning(
                "tlog %s: %s; dropping records (further failures are counted, totals logged at close)",
                self._path,
                reason,
            )

    def _restore_good_size(self) -> None:
        """Cut a partly written record off the end so every record in the file stays complete."""
        try:
            self._file.truncate(self._good_size)
            self._file.seek(self._good_size)
        except OSError:
            pass  # e.g. a character device; nothing more can be done, the loss is already counted
