"""MAVLink 2 message signing: the key, our signatures, the check of everyone else's (sans-I/O).

The mechanics are the MAVLink specification's (message signing): a signed frame has incompat flag
0x01 and 13 more bytes after its CRC, a link id (1 byte), a timestamp (6 bytes, little-endian, units
of 10 us since 2015-01-01 00:00 UTC) and the first 6 bytes of SHA-256 over the secret key, the header,
the payload, the CRC, the link id and the timestamp.

* The key is the SHA-256 of a passphrase (MAVProxy's ``signing setup`` convention), read from a file
  by :func:`read_key_file`, so a MAVProxy or pymavlink station set up with the same passphrase talks to
  the companion.
* :meth:`Signing.sign` signs one of our frames; the outgoing timestamp never goes back: it follows the
  wall clock, every signed frame adds one, it jumps to the newest correctly signed frame received, and
  the caller persists :meth:`Signing.persist_value` so that a restart never reuses one.
* :meth:`Signing.check` judges a received frame: signed with our key, and newer than the last frame
  of its stream (link id, system, component); a stream not seen before must not be more than
  ``grace_s`` behind our own timestamp. Unsigned frames are accepted only for the messages a radio
  sends on its own (RADIO_STATUS, RADIO), as ArduPilot's ``accept_unsigned_callback`` does.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import math
from pathlib import Path

from fastcrc import crc16

__all__ = [
    "EPOCH_UNIX_S",
    "UNITS_PER_S",
    "Signing",
    "SigningError",
    "Verdict",
    "key_from_passphrase",
    "read_key_file",
]

#: 2015-01-01 00:00:00 UTC, the origin of signing timestamps.
EPOCH_UNIX_S = 1_420_070_400
#: Timestamp units per second (10 us each).
UNITS_PER_S = 100_000
_SIGNATURE_BYTES = 13
_FLAG_SIGNED = 0x01
#: Unsigned messages accepted on a signed link: what a telemetry radio inserts (ArduPilot's list).
_UNSIGNED_OK = frozenset({109, 166})  # RADIO_STATUS, RADIO
#: Margin added to the persisted timestamp: the value on disk is always ahead of every timestamp used.
_PERSIST_MARGIN_S = 60.0


class SigningError(ValueError):
    """A signing key file that cannot be used (names the file and the reason)."""


class Verdict(enum.Enum):
    """What :meth:`Signing.check` found."""

    SIGNED = "signed"  # our key, a fresh timestamp
    UNSIGNED_ALLOWED = "unsigned allowed"  # unsigned, but a radio's own message
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad signature"
    REPLAYED = "replayed"  # a timestamp not newer than its stream's last, or a new stream too old

    @property
    def accepted(self) -> bool:
        """Whether the frame may be acted on and forwarded."""
        return self in (Verdict.SIGNED, Verdict.UNSIGNED_ALLOWED)


def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte secret key of a passphrase: its SHA-256 (as MAVProxy derives it)."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def read_key_file(path: Path) -> bytes:
    """The key of the passphrase in ``path`` (surrounding whitespace and the final newline ignored).

    Raises
    ------
    SigningError
        Naming the file: unreadable, not UTF-8, or empty.
    """
    try:
        text = path.read_text(encoding="utf-8").strip()
    except OSError as exc:
        msg = f"{path}: cannot read the signing key: {exc.strerror or exc}"
        raise SigningError(msg) from exc
    except UnicodeDecodeError as exc:
        msg = f"{path}: the signing passphrase is not UTF-8 text"
        raise SigningError(msg) from exc
    if not text:
        msg = f"{path}: the signing passphrase is empty"
        raise SigningError(msg)
    return key_from_passphrase(text)


def _timestamp_of(unix_s: float) -> int:
    return max(0, int((unix_s - EPOCH_UNIX_S) * UNITS_PER_S))


class Signing:
    """One signing identity: the key, our link id and timestamp, and the streams we have heard.

    Parameters
    ----------
    key
        The 32-byte secret key.
    link_id
        The link id our signatures carry (0-255).
    unix_s
        The wall clock now (the outgoing timestamp starts there, or at ``stored`` if that is later).
    stored
        The persisted timestamp of an earlier run (:meth:`persist_value`), if any.
    grace_s
        How far behind our timestamp a new stream may start (the specification's one minute).
    """

    def __init__(
        self, key: bytes, *, link_id: int = 0, unix_s: float = 0.0, stored: int | None = None, grace_s: float = 60.0
    ) -> None:
        if len(key) != 32:
            msg = f"a signing key is 32 bytes, not {len(key)}"
            raise SigningError(msg)
        if not 0 <= link_id <= 255:
            msg = f"link id {link_id} is not 0-255"
            raise SigningError(msg)
        if not (math.isfinite(grace_s) and grace_s >= 0.0):
            msg = f"grace {grace_s} s is not a duration"
            raise SigningError(msg)
        self._key = key
        self.link_id = link_id
        self.timestamp = max(_timestamp_of(unix_s), stored or 0)
        self._grace = int(grace_s * UNITS_PER_S)
        self._streams: dict[tuple[int, int, int], int] = {}
        #: How many received frames got each verdict.
        self.counts: dict[Verdict, int] = dict.fromkeys(Verdict, 0)

    def clock(self, unix_s: float) -> None:
        """Let the outgoing timestamp follow the wall clock (it never goes back)."""
        now = _timestamp_of(unix_s)
        self.timestamp = max(self.timestamp, now)

    def persist_value(self) -> int:
        """The timestamp to persist now: ahead of everything this run will have used by the next save."""
        return self.timestamp + int(_PERSIST_MARGIN_S * UNITS_PER_S)

    def sign(self, frame: bytes, crc_extra: int) -> bytes:
        """``frame`` (an unsigned MAVLink 2 frame of ours) signed: flag set, CRC redone, signature appended."""
        if frame[0] != 0xFD or frame[2] & _FLAG_SIGNED:
            return frame  # MAVLink 1 cannot be signed; an already signed frame is left alone
        header = bytes((0xFD, frame[1], frame[2] | _FLAG_SIGNED)) + frame[3:10]
        body = header[1:] + frame[10:-2]
        crc = crc16.mcrf4xx(bytes((crc_extra,)), crc16.mcrf4xx(body, 0xFFFF))
        self.timestamp += 1
        tail = bytes((self.link_id,)) + self.timestamp.to_bytes(6, "little")
        signed = header + frame[10:-2] + crc.to_bytes(2, "little") + tail
        return signed + hashlib.sha256(self._key + signed).digest()[:6]

    def check(self, raw: bytes, msg_id: int, src_system: int, src_component: int) -> Verdict:
        """Judge one received frame (and count the verdict)."""
        verdict = self._judge(raw, msg_id, src_system, src_component)
        self.counts[verdict] += 1
        return verdict

    def _judge(self, raw: bytes, msg_id: int, src_system: int, src_component: int) -> Verdict:
        signed = len(raw) > 12 + _SIGNATURE_BYTES and raw[0] == 0xFD and raw[2] & _FLAG_SIGNED
        if not signed:
            return Verdict.UNSIGNED_ALLOWED if msg_id in _UNSIGNED_OK else Verdict.UNSIGNED
        expected = hashlib.sha256(self._key + raw[:-6]).digest()[:6]
        if not hmac.compare_digest(expected, raw[-6:]):
            return Verdict.BAD_SIGNATURE
        timestamp = int.from_bytes(raw[-12:-6], "little")
        stream = (raw[-13], src_system, src_component)
        last = self._streams.get(stream)
        if (last is not None and timestamp <= last) or (last is None and timestamp + self._grace < self.timestamp):
            return Verdict.REPLAYED
        self._streams[stream] = timestamp
        self.timestamp = max(self.timestamp, timestamp)
        return Verdict.SIGNED
