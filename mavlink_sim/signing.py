"""MAVLink 2 signing as the simulated ArduPilot does it (sans-I/O; the simulator's own, not the companion's).

What ArduPilot does (ArduPilot/ardupilot: libraries/GCS_MAVLink/GCS_Signing.cpp, and the checks of the
MAVLink C library it links, ``mavlink_signature_check``), and so what this module does:

* ``SETUP_SIGNING`` (secret key, initial timestamp) switches signing on for every link at once
  (``handle_setup_signing`` -> ``load_signing_key``); an all-zero key with timestamp 0 switches it off.
  ``nsb-sim --signing-key FILE`` does the same at start with the SHA-256 of the passphrase in FILE
  (MAVProxy's ``signing setup`` convention) and the wall clock as the first timestamp.
* With signing on, every frame of ours is signed (``MAVLINK_SIGNING_FLAG_SIGN_OUTGOING``): incompat flag
  0x01, the CRC over the new header, then link id, a 6-byte timestamp (10 us units since 2015-01-01) and
  the first 6 bytes of SHA-256(key + frame + link id + timestamp). The timestamp grows by one per signed
  frame, jumps to the newest correctly signed frame received, and follows the wall clock as the GPS time
  does on the vehicle (``update_signing_timestamp``).
* A received frame is accepted when signed with the key and newer than the last of its stream (link id,
  system, component); a stream not seen before must not be more than one minute (6 000 000 units) behind
  our timestamp, and at most 16 streams are tracked (``MAVLINK_MAX_SIGNING_STREAMS``). Unsigned or badly
  signed frames are accepted only for RADIO_STATUS and RADIO (``accept_unsigned_callback``), or on a link
  marked to accept unsigned traffic (ArduPilot's channel 0, its USB port; here ``--allow-unsigned EP``, for
  MAVSDK, which cannot sign). Everything else is dropped before it is acted on or routed.
* Persisted: nothing. ArduPilot keeps the key and the timestamp in its storage; the simulator forgets both
  when it exits (a new run is set up again with SETUP_SIGNING or ``--signing-key``).
"""

from __future__ import annotations

import enum
import hashlib
import struct
from pathlib import Path

from fastcrc import crc16

__all__ = ["EPOCH_UNIX_S", "UNITS_PER_S", "SimSigning", "Verdict", "key_from_file"]

EPOCH_UNIX_S = 1_420_070_400  # 2015-01-01 00:00 UTC
UNITS_PER_S = 100_000  # 10 us
_FLAG_SIGNED = 0x01
_TAIL = 13  # link id (1) + timestamp (6) + signature (6)
_NEW_STREAM_GRACE = 6_000_000  # one minute, in timestamp units
_MAX_STREAMS = 16
_UNSIGNED_OK = frozenset({109, 166})  # RADIO_STATUS, RADIO
_TIMESTAMP = struct.Struct("<Q")


class Verdict(enum.Enum):
    """What :meth:`SimSigning.check` decided about one received frame."""

    OFF = "signing off"
    SIGNED = "signed"
    ALLOWED = "unsigned, allowed"
    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad signature"
    REPLAYED = "replayed or too old"
    TOO_MANY_STREAMS = "too many streams"

    @property
    def accepted(self) -> bool:
        """Whether the frame may be acted on and routed."""
        return self in (Verdict.OFF, Verdict.SIGNED, Verdict.ALLOWED)


def key_from_file(path: str | Path) -> bytes:
    """SHA-256 of the passphrase in ``path`` (surrounding whitespace ignored); ``ValueError`` if empty."""
    passphrase = Path(path).read_text(encoding="utf-8").strip()
    if not passphrase:
        msg = f"{path}: signing key: the file holds no passphrase"
        raise ValueError(msg)
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def timestamp_of(unix_s: float) -> int:
    """A signing timestamp (10 us since 2015) of a Unix time."""
    return max(0, int((unix_s - EPOCH_UNIX_S) * UNITS_PER_S))


class SimSigning:
    """The signing state of one simulated autopilot: key, our timestamp, the streams seen.

    Parameters
    ----------
    link_id
        The link id written into our signatures.
    """

    def __init__(self, link_id: int = 0) -> None:
        self._key: bytes | None = None
        self.timestamp = 0
        self.link_id = link_id & 0xFF
        self._streams: dict[tuple[int, int, int], int] = {}
        self.refused: dict[Verdict, int] = {}
        """Refused frames by reason."""

    @property
    def active(self) -> bool:
        """Whether signing is on."""
        return self._key is not None

    def setup(self, secret_key: bytes, initial_timestamp: int) -> bool:
        """SETUP_SIGNING: a key and a first timestamp; all zero switches signing off. Returns whether on."""
        if initial_timestamp == 0 and not any(secret_key):
            self._key = None
            self._streams.clear()
            return False
        self._key = bytes(secret_key[:32]).ljust(32, b"\0")
        self.timestamp = max(0, int(initial_timestamp))
        self._streams.clear()
        return True

    def follow_clock(self, unix_s: float) -> None:
        """Let the timestamp follow the wall clock (``update_signing_timestamp``): it never goes back."""
        stamp = timestamp_of(unix_s)
        self.timestamp = max(self.timestamp, stamp)

    def sign(self, frame: bytes, crc_extra: int) -> bytes:
        """``frame`` (an unsigned MAVLink 2 frame of ours) signed; unchanged if signing is off or it is v1."""
        key = self._key
        if key is None or frame[0] != 0xFD:
            return frame
        body = bytearray(frame[:-2])
        body[2] |= _FLAG_SIGNED
        crc = crc16.mcrf4xx(bytes((crc_extra,)), crc16.mcrf4xx(bytes(body[1:]), 0xFFFF))
        signed = bytes(body) + struct.pack("<H", crc) + bytes((self.link_id,)) + _TIMESTAMP.pack(self.timestamp)[:6]
        self.timestamp += 1
        return signed + hashlib.sha256(key + signed).digest()[:6]

    def check(self, frame: bytes, msg_id: int, allow_unsigned: bool = False) -> Verdict:
        """Judge one received frame (whole, signature included) from its (system, component)."""
        key = self._key
        if key is None:
            return Verdict.OFF
        if frame[0] != 0xFD or not frame[2] & _FLAG_SIGNED or len(frame) < 12 + _TAIL:
            verdict = Verdict.UNSIGNED
        elif hashlib.sha256(key + frame[:-6]).digest()[:6] != frame[-6:]:
            verdict = Verdict.BAD_SIGNATURE
        else:
            verdict = self._check_stream(frame)
            if verdict is Verdict.SIGNED:
                return verdict
        if allow_unsigned or msg_id in _UNSIGNED_OK:
            return Verdict.ALLOWED
        self.refused[verdict] = self.refused.get(verdict, 0) + 1
        return verdict

    def _check_stream(self, frame: bytes) -> Verdict:
        link_id = frame[-_TAIL]
        stamp = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, frame[5], frame[6])
        last = self._streams.get(stream)
        if last is None:
            if len(self._streams) >= _MAX_STREAMS:
                return Verdict.TOO_MANY_STREAMS
            if stamp + _NEW_STREAM_GRACE < self.timestamp:
                return Verdict.REPLAYED
        elif stamp <= last:
            return Verdict.REPLAYED
        self._streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        return Verdict.SIGNED
