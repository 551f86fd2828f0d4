"""The MAVLink parameter protocol's server side, without I/O.

This is the one implementation of the PARAM protocol in the project: the simulator's autopilot and
the companion's own component (id 191) both wrap it, each behind its own codec. It works on plain
values: the caller decodes PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET, calls the matching
method, and encodes every :class:`ParamReport` it gets back as a PARAM_VALUE.

Behaviour follows the MAVLink parameter service, with the choices clients expect
(see the project's MAVLink notes, section 5):

* a list request streams every parameter with a stable count and 0-based index;
* a read by unknown name or index yields no PARAM_VALUE (the caller may send a STATUSTEXT);
* a set *always* yields a PARAM_VALUE with the stored value: the new one if accepted, the unchanged
  one if refused (ArduPilot stays silent on failure; QGC then retries and fails slowly);
* values are C-cast floats (an integer 7 travels as 7.0).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from params.spec import ParamError, ParamType, UnknownParamError
from params.values import ParamValues

__all__ = ["ParamReport", "ParamServer", "SetOutcome"]


@dataclass(frozen=True, slots=True)
class ParamReport:
    """One PARAM_VALUE to send."""

    name: str
    value: float
    type: ParamType
    count: int
    index: int


@dataclass(frozen=True, slots=True)
class SetOutcome:
    """The result of a PARAM_SET.

    Attributes
    ----------
    report
        The PARAM_VALUE to send back (and broadcast if ``changed``); ``None`` for an unknown name.
    accepted
        Whether the value was stored.
    changed
        Whether the stored value differs from before (persist and swap the typed groups in).
    error
        Why it was refused, naming the parameter and the allowed range; ``None`` if accepted.
    """

    report: ParamReport | None
    accepted: bool
    changed: bool
    error: str | None


def _float32(value: float) -> float:
    """``value`` rounded to the nearest float32 (what a PARAM_VALUE/PARAM_SET carries)."""
    try:
        return float(_F32.unpack(_F32.pack(value))[0])
    except OverflowError:
        return math.copysign(math.inf, value)


_F32 = struct.Struct("<f")


class ParamServer:
    """The parameter table of one MAVLink component.

    Parameters
    ----------
    values
        The starting values; their table fixes the names, order and indices.
    """

    def __init__(self, values: ParamValues) -> None:
        self._values = values
        self._names = tuple(values)
        self._index = {name: i for i, name in enumerate(self._names)}

    @property
    def values(self) -> ParamValues:
        """The current values."""
        return self._values

    def report(self, name: str) -> ParamReport:
        """The PARAM_VALUE for ``name``."""
        spec = self._values.spec(name)
        return ParamReport(name, self._values[name], spec.type, len(self._names), self._index[name])

    def list_all(self) -> list[ParamReport]:
        """Every parameter, in index order (the answer to PARAM_REQUEST_LIST)."""
        return [self.report(name) for name in self._names]

    def read(self, name: str, index: int = -1) -> ParamReport | None:
        """Answer PARAM_REQUEST_READ: by ``index`` if it is >= 0, else by ``name``; ``None`` if unknown."""
        if index >= 0:
            return self.report(self._names[index]) if index < len(self._names) else None
        return self.report(name) if name in self._index else None

    def set(self, name: str, value: float) -> SetOutcome:
        """Answer PARAM_SET: validate and store, or refuse and report the unchanged value."""
        if name not in self._index:
            return SetOutcome(None, accepted=False, changed=False, error=f"{name!r} is not a known parameter")
        spec = self._values.spec(name)
        for bound in (spec.minimum, spec.maximum):
            # PARAM_SET carries a float32: a documented bound (0.01) arrives as its nearest float32
            # (0.009999999776); taken as the bound itself, not refused as just outside the range.
            if math.isfinite(value) and value != bound and _float32(value) == _float32(bound):
                value = bound
        try:
            new_values = self._values.replace({name: value})
        except (ParamError, UnknownParamError) as exc:
            return SetOutcome(self.report(name), accepted=False, changed=False, error=str(exc))
        changed = new_values[name] != self._values[name]
        self._values = new_values
        return SetOutcome(self.report(name), accepted=True, changed=changed, error=None)

    def load(self, values: ParamValues) -> None:
        """Swap in a whole new set over the same table (e.g. after reading a ``.parm`` file)."""
        if tuple(values) != self._names:
            msg = "load: the new values are over a different parameter table"
            raise ParamError(msg)
        self._values = values
