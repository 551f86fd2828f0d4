"""The FC's previous list put back after a station's upload of it failed (sans-I/O).

ArduPilot does not store an upload of its mission or rally points atomically: at MISSION_COUNT it cuts the
stored list to the new count, and writes each item as it arrives
(libraries/GCS_MAVLink/MissionItemProtocol.cpp ``handle_mission_count`` -> ``truncate``,
``handle_mission_item`` -> ``replace_item`` / ``append_item``; MissionItemProtocol_Waypoints.cpp and
MissionItemProtocol_Rally.cpp implement them with ``mission.truncate`` / ``replace_cmd`` and
``rally.truncate`` / ``set_rally_point_with_index``). An upload that stops half-way (the radio, the station
cancelling, the FC's 8 s ``upload_timeout_ms``) leaves the new items received so far over the old list.
The fence is staged and written on completion (MissionItemProtocol_Fence), and PX4 writes every upload
into the inactive dataman slot and switches to it only on the last item (src/modules/mavlink/
mavlink_mission.cpp ``handle_mission_count``: ``_transfer_dataman_id``, "use inactive storage for
transmission"; ``handle_mission_item_both`` -> ``update_active_mission``): nothing to restore there.

:class:`PlanRestore` keeps the companion's copy of each list as last downloaded from the FC (every field,
:class:`companion.messages.MissionItem`), valid only while no upload of that type was accepted since the
download started (:meth:`PlanRestore.changed` after every change notice, :meth:`PlanRestore.download_started`,
:meth:`PlanRestore.synced`). When the relay reports that a station's upload of a non-atomic list ended
without success (:attr:`companion.mission_relay.MissionRelay.failed`), it uploads that copy back with its
own :class:`companion.mission_sync.MissionUpload` (the FC link's round-trip time-outs), then the owner
re-syncs; the operator is told once, by a WARNING. Until then, and for good if there is nothing to restore
or the restore fails, the type is marked :attr:`PlanRestore.partial`: the FC holds a partial list and the
owner must not adopt a download of it (the companion keeps driving its previous plan).

The copy is checked against the FC before it goes back: the companion first downloads the FC's list of that
type and restores only if it is what ArduPilot leaves of the copy after that upload (:func:`left_over`:
the new items stored, then the copy's, cut to the new count). Anything else means the list changed where
the companion could not see it (a ground station on another FC port): it is not overwritten, and the
operator is told.

A station's new upload of the list being restored takes priority: the restore is dropped, and because
ArduPilot lets nobody else start an upload of that type while it receives from us (``handle_mission_count``:
DENIED for another sysid/compid; the uploader's MISSION_ACK does not end it, there is no handler) and
only the same peer may restart, the companion first ends its own upload with a MISSION_COUNT of 0 (ArduPilot
restarts the transfer for the same peer, truncates to 0 and completes at once), sent just before the
station's count on the same link.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from companion import codec
from companion.messages import MissionAck, MissionCount, MissionItem, MissionRequest
from companion.mission_relay import FailedUpload, RoundTrip
from companion.mission_sync import MISSION_TYPE_NAMES, MissionDownload, MissionUpload

__all__ = ["ARDUPILOT_NON_ATOMIC", "PlanRestore", "RestoreCounts", "left_over"]

#: The lists ArduPilot writes item by item as they arrive (mission, rally).
ARDUPILOT_NON_ATOMIC = frozenset({codec.MAV_MISSION_TYPE_MISSION, codec.MAV_MISSION_TYPE_RALLY})
_TYPES = (codec.MAV_MISSION_TYPE_MISSION, codec.MAV_MISSION_TYPE_FENCE, codec.MAV_MISSION_TYPE_RALLY)
_ALL_TYPES = 255


@dataclass(slots=True)
class RestoreCounts:
    """What the restorer did."""

    restored: int = 0  # a previous list put back
    failed: int = 0  # the restore upload itself failed
    dropped: int = 0  # a station's new upload took priority
    unknown: int = 0  # nothing to restore (never synced, changed since, or changed elsewhere)
    off: int = 0  # a failed upload not restored because COMP_MIS_RST is 0


def _key(item: MissionItem) -> tuple[object, ...]:
    """What identifies a stored item (``current`` is the FC's progress, not the plan; NaN by its repr)."""
    return (
        item.frame, item.command, repr(item.param1), repr(item.param2), repr(item.param3), repr(item.param4),
        item.x, item.y, repr(item.z), item.autocontinue,
    )  # fmt: skip


def left_over(on_fc: Sequence[MissionItem], copy: Sequence[MissionItem], count: int, stored: int) -> bool:
    """Whether ``on_fc`` is what ArduPilot leaves of ``copy`` after an upload of ``count`` items that stored ``stored``.

    MISSION_COUNT cut the list to ``count`` (AP_Mission / AP_Rally ``truncate``: only ever shorter), then
    items 0 .. stored-1 were written over it or appended: the list is ``max(stored, min(count, len(copy)))``
    long and from ``stored`` on still the copy's.
    """
    length = max(stored, min(count, len(copy)))
    if len(on_fc) != length:
        return False
    return all(_key(on_fc[seq]) == _key(copy[seq]) for seq in range(stored, length))


class PlanRestore:
    """Restores the FC's previous mission or rally list after a failed upload (sans-I/O).

    Parameters
    ----------
    encoder
        Packs the companion's frames.
    round_trip
        The FC link's round-trip estimate (shared with the downloads).
    """

    def __init__(self, encoder: codec.Encoder, round_trip: RoundTrip) -> None:
        self._encoder = encoder
        self._round_trip = round_trip
        self.enabled = True
        self.counts = RestoreCounts()
        #: Operator texts (severity, text), for the owner to drain.
        self.texts: list[tuple[int, str]] = []
        #: The restore under way, and the download that checks the FC's list first.
        self.upload: MissionUpload | None = None
        self.check: MissionDownload | None = None
        self._checking: FailedUpload | None = None
        #: Types restored since the owner last looked (it re-syncs).
        self.restored: list[int] = []
        #: Types the FC holds partly written by a failed upload (not restored, or not yet).
        self.partial: set[int] = set()
        self._pending: list[FailedUpload] = []
        self._known: dict[int, tuple[tuple[MissionItem, ...], int]] = {}
        self._generation = dict.fromkeys(_TYPES, 0)
        self._download_generation: dict[int, int] = {}

    # --- the FC's lists -----------------------------------------------------------------------------

    def changed(self, mission_type: int) -> None:
        """The FC accepted a station's upload or clear of ``mission_type`` (255: all): our copy is stale."""
        for kind in _TYPES if mission_type == _ALL_TYPES else (mission_type,):
            if kind in self._generation:
                self._generation[kind] += 1
                self.partial.discard(kind)
                self._pending = [f for f in self._pending if f.mission_type != kind]  # a new list: nothing to undo

    def download_started(self) -> None:
        """A download of the three lists starts now."""
        self._download_generation = dict(self._generation)

    def synced(self, lists: Sequence[Sequence[MissionItem]]) -> None:
        """The download that started last succeeded: the FC's lists (those unchanged since it started)."""
        for kind, items in zip(_TYPES, lists, strict=False):
            if self._download_generation.get(kind) == self._generation[kind] and kind not in self.partial:
                self._known[kind] = (tuple(items), self._generation[kind])

    def previous(self, mission_type: int) -> tuple[MissionItem, ...] | None:
        """Our copy of the FC's list of ``mission_type``, if it is still the FC's last complete one."""
        known = self._known.get(mission_type)
        if known is None or known[1] != self._generation[mission_type]:
            return None
        return known[0]

    @property
    def holds_sync(self) -> bool:
        """Whether a download now would read a list being restored (the owner waits)."""
        return bool(self._pending) or self.upload is not None or self.check is not None

    def active(self, mission_type: int) -> bool:
        """Whether the FC's mission messages of ``mission_type`` to the companion are ours (check or restore)."""
        running = self.upload if self.upload is not None else self.check
        return running is not None and running.mission_type == mission_type

    def _queued(self, mission_type: int) -> bool:
        return any(f.mission_type == mission_type for f in self._pending) or self.active(mission_type)

    # --- events -------------------------------------------------------------------------------------

    def upload_failed(self, failed: FailedUpload, *, ardupilot: bool) -> None:
        """A station's upload ended without success (:attr:`companion.mission_relay.MissionRelay.failed`)."""
        mission_type, why = failed.mission_type, failed.why
        if not ardupilot or mission_type not in ARDUPILOT_NON_ATOMIC:
            return  # atomic: the FC kept its previous list
        self._download_generation[mission_type] = -1  # a download under way may have read the partial list
        self.partial.add(mission_type)
        name = MISSION_TYPE_NAMES[mission_type]
        if not self.enabled:
            self.counts.off += 1
            self._say(f"{name.capitalize()} upload failed ({why}): FC holds a partial {name}, not restored")
            return
        if not self._queued(mission_type):
            self._pending.append(failed)

    def station_upload(self, mission_type: int) -> list[bytes]:
        """A station's MISSION_COUNT of ``mission_type`` goes to the FC: it takes priority over a restore.

        Returns what to send to the FC before the station's count (our own upload ended with a count of 0).
        """
        out: list[bytes] = []
        upload = self.upload
        if upload is not None and upload.mission_type == mission_type:
            self.upload = None
            system, component = upload.target
            out.append(self._encoder.mission_count(system, component, 0, mission_type))
        elif self.check is not None and self.check.mission_type == mission_type:
            self.check = self._checking = None  # a download holds nothing on the FC
        elif any(f.mission_type == mission_type for f in self._pending):
            self._pending = [f for f in self._pending if f.mission_type != mission_type]
        else:
            return out
        self.counts.dropped += 1
        self._say(f"{MISSION_TYPE_NAMES[mission_type].capitalize()} restore dropped: a ground station is uploading")
        return out

    def feed(self, message: MissionRequest | MissionAck | MissionCount | MissionItem, now_s: float) -> list[bytes]:
        """A mission message from the FC addressed to the companion (see :meth:`active`)."""
        if self.upload is not None:
            if isinstance(message, MissionRequest | MissionAck):
                out = self.upload.feed(message, now_s)
                self._finish()
                return out
            return []
        if self.check is not None and not isinstance(message, MissionRequest):
            out = self.check.feed(message, now_s)
            return out + self._checked(now_s)
        return []

    def tick(self, now_s: float, target: tuple[int, int], *, may_start: bool, busy: Sequence[int] = ()) -> list[bytes]:
        """Time: the restore's re-sends, or the next one started (``may_start``, its type not ``busy``)."""
        upload = self.upload
        if upload is not None:
            out = upload.tick(now_s)
            self._finish()
            return out
        if self.check is not None:
            return self.check.tick(now_s) + self._checked(now_s)
        if not may_start:
            return []
        for failed in list(self._pending):
            kind = failed.mission_type
            if kind in busy:
                continue  # a station is uploading it again: the FC would deny ours
            self._pending.remove(failed)
            if self.previous(kind) is None:
                self.counts.unknown += 1
                name = MISSION_TYPE_NAMES[kind]
                self._say(f"{name.capitalize()} upload failed: no previous {name} to restore")
                continue
            self.check, self._checking = MissionDownload(self._encoder, target, self._round_trip, types=(kind,)), failed
            return self.check.start(now_s)
        return []

    def _checked(self, now_s: float) -> list[bytes]:
        """The check download is over: restore if the FC holds what the failed upload left of our copy."""
        check, failed = self.check, self._checking
        if check is None or failed is None or not check.done:
            return []
        self.check = self._checking = None
        kind = failed.mission_type
        name = MISSION_TYPE_NAMES[kind]
        items = self.previous(kind)
        if check.error is not None or items is None:
            self.counts.failed += 1
            self._say(f"{name.capitalize()} restore failed ({check.error}): FC holds a partial {name}")
            return []
        if not left_over(check.lists[0], items, failed.count, failed.stored):
            self.counts.unknown += 1
            self._say(f"{name.capitalize()} upload failed: FC's {name} changed elsewhere, not restored")
            return []
        self.upload = MissionUpload(self._encoder, check.target, kind, items, self._round_trip)
        return self.upload.start(now_s)

    def _finish(self) -> None:
        upload = self.upload
        if upload is None or not upload.done:
            return
        self.upload = None
        name = MISSION_TYPE_NAMES[upload.mission_type]
        if upload.accepted:
            self.counts.restored += 1
            self.partial.discard(upload.mission_type)
            self.restored.append(upload.mission_type)
            self._say(f"{name.capitalize()} upload failed: previous {name} restored ({len(upload.items)} items)")
        else:
            self.counts.failed += 1
            self._say(f"{name.capitalize()} restore failed ({upload.error}): FC holds a partial {name}")

    def _say(self, text: str) -> None:
        self.texts.append((codec.MAV_SEVERITY_WARNING, text))
