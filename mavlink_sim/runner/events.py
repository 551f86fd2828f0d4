"""What the ground station hears during a run, as typed events (pure parsing, no I/O).

The companion's progress STATUSTEXTs (INTERFACES D)::

    Target 5/22 reached (seq 7)
    Target seq 7 skipped: <reason>
    All targets done, restoring
    Restore reached

and the simulator's CRITICAL ``Contact: <name>``. ``MISSION_ITEM_REACHED`` from the companion (compid 191)
is a second source for reached targets.

A text longer than one STATUSTEXT (50 bytes) arrives in chunks that share an ``id`` (``chunk_seq`` 0, 1, ...;
the last one is shorter than 50 bytes, NUL-terminated): :class:`StatusTextAssembler` puts them back together
before they are classified, as QGroundControl does, so ``Target seq 7 skipped: no route to (40.0, 0.0)
through the zones`` keeps the target it names.
"""

from __future__ import annotations

import enum
import re
from collections.abc import Iterable
from dataclasses import dataclass, replace

__all__ = [
    "EventKind",
    "RunEvent",
    "StatusTextAssembler",
    "parse_statustext",
    "reached_order",
    "skipped_seqs",
    "with_time",
]

_REACHED = re.compile(r"^Target (\d+)/(\d+) reached \(seq (\d+)\)")
_SKIPPED = re.compile(r"^Target seq (\d+) skipped(?::\s*(.*))?")
_CONTACT = re.compile(r"^Contact: (.+)$")
_TEXT_BYTES = 50  # STATUSTEXT.text
_MAX_GROUPS = 32  # chunk groups waiting for their last chunk (a sender that never finishes one is forgotten)


class EventKind(enum.Enum):
    """What happened."""

    REACHED = "reached"
    ITEM_REACHED = "item_reached"
    SKIPPED = "skipped"
    ALL_DONE = "all_done"
    RESTORE = "restore_reached"
    CONTACT = "contact"
    TEXT = "text"


@dataclass(frozen=True, slots=True)
class RunEvent:
    """One event.

    Attributes
    ----------
    kind
        What happened.
    text
        The STATUSTEXT, the skip reason, or the contact's name.
    seq
        Mission sequence number, where the event has one.
    sim_time_s
        Flight-controller (simulated) time when it happened, if known.
    """

    kind: EventKind
    text: str
    seq: int | None = None
    sim_time_s: float | None = None


def parse_statustext(text: str, sim_time_s: float | None = None) -> RunEvent:
    """Classify one STATUSTEXT (trailing NULs and blanks are ignored).

    Examples
    --------
    >>> parse_statustext("Target 5/22 reached (seq 7)").seq
    7
    >>> parse_statustext("Contact: fountain").text
    'fountain'
    """
    text = text.rstrip("\x00").strip()
    if match := _REACHED.match(text):
        return RunEvent(EventKind.REACHED, text, int(match.group(3)), sim_time_s)
    if match := _SKIPPED.match(text):
        return RunEvent(EventKind.SKIPPED, match.group(2) or "", int(match.group(1)), sim_time_s)
    if match := _CONTACT.match(text):
        return RunEvent(EventKind.CONTACT, match.group(1).strip(), None, sim_time_s)
    if text.startswith("Restore reached"):
        return RunEvent(EventKind.RESTORE, text, None, sim_time_s)
    if text.startswith("All targets done"):
        return RunEvent(EventKind.ALL_DONE, text, None, sim_time_s)
    return RunEvent(EventKind.TEXT, text, None, sim_time_s)


def reached_order(events: Iterable[RunEvent]) -> list[RunEvent]:
    """The first reached event of each target, in arrival order.

    STATUSTEXT ``Target k/N reached`` and ``MISSION_ITEM_REACHED`` both count; a target reported by both
    (or twice) appears once, at its first report.
    """
    seen: set[int] = set()
    order: list[RunEvent] = []
    for event in events:
        if event.kind in (EventKind.REACHED, EventKind.ITEM_REACHED) and event.seq is not None:
            if event.seq not in seen:
                seen.add(event.seq)
                order.append(event)
            elif event.kind is EventKind.REACHED and event.sim_time_s is not None:
                # prefer the STATUSTEXT's time when MISSION_ITEM_REACHED came first without one
                index = next(i for i, e in enumerate(order) if e.seq == event.seq)
                if order[index].sim_time_s is None:
                    order[index] = replace(order[index], sim_time_s=event.sim_time_s)
    return order


def skipped_seqs(events: Iterable[RunEvent]) -> list[int]:
    """Sequence numbers of skipped targets, in order, each once."""
    seqs: list[int] = []
    for event in events:
        if event.kind is EventKind.SKIPPED and event.seq is not None and event.seq not in seqs:
            seqs.append(event.seq)
    return seqs


def with_time(event: RunEvent, sim_time_s: float | None) -> RunEvent:
    """The same event stamped with a simulated time."""
    return replace(event, sim_time_s=sim_time_s)


class StatusTextAssembler:
    """Joins chunked STATUSTEXT messages (MAVLink 2 ``id`` and ``chunk_seq``) back into one text.

    Chunks are grouped by sender and ``id``; ``id`` 0 is a text of its own. A group is complete at its
    first chunk shorter than 50 bytes (the NUL-terminated last one); a missing chunk in between shows as
    ``...``. At most a few groups wait at once: the oldest incomplete one is dropped beyond that.
    """

    def __init__(self) -> None:
        self._groups: dict[tuple[int, int, int], dict[int, str]] = {}

    def feed(self, sender: tuple[int, int], text: str, chunk_id: int = 0, chunk_seq: int = 0) -> str | None:
        """One STATUSTEXT; returns the whole text once it is complete, else ``None``.

        Parameters
        ----------
        sender
            ``(system id, component id)`` of the message.
        text
            Its ``text`` field (a NUL and anything after it is dropped).
        chunk_id, chunk_seq
            Its ``id`` and ``chunk_seq`` fields (0 and 0 for a text that fits one message).
        """
        text = text.split("\x00", 1)[0]
        if chunk_id == 0:
            return text
        key = (sender[0], sender[1], chunk_id)
        group = self._groups.pop(key, None)
        if group is None or chunk_seq == 0:
            group = {}  # a new group (a chunk 0 again starts over: the id was reused)
        group[chunk_seq] = text
        if len(text.encode("utf-8")) >= _TEXT_BYTES:
            self._groups[key] = group  # more to come (moved to the newest end)
            while len(self._groups) > _MAX_GROUPS:
                del self._groups[next(iter(self._groups))]
            return None
        return "".join(group.get(seq, "...") for seq in range(max(group) + 1))
