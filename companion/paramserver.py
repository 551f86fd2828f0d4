"""The companion component's parameters over MAVLink (component 191), persisted to a ``.parm`` file.

Wraps the project's one sans-I/O PARAM server (:class:`params.ParamServer`) over the table of what
the companion runs: guidance (``NSB_``, ``SUP_``, ``MAN_``) and the service itself (``OUT_``,
``COMP_``). Values travel C-cast (every companion parameter is REAL32 or a small integer sent as its
float value), as QGroundControl and MAVSDK expect from an ArduPilot system.

* PARAM_REQUEST_LIST (to 191 or to component 0) -> every PARAM_VALUE, stable count and index;
* PARAM_REQUEST_READ by name or index -> one PARAM_VALUE; unknown -> a STATUSTEXT, no PARAM_VALUE;
* PARAM_SET -> range-checked; accepted -> stored, persisted (the store writes the ``.parm`` file atomically), broadcast;
  refused -> PARAM_VALUE with the unchanged value and a STATUSTEXT naming the reason.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from params import ParamReport, ParamServer, ParamValues
from params.definitions import COMPANION_SPECS, GUIDANCE_SPECS
from params.spec import ParamSpec

__all__ = ["COMPONENT_SPECS", "CompanionParams", "ParamAnswer"]

#: The parameters served by component 191, in index order.
COMPONENT_SPECS: tuple[ParamSpec, ...] = GUIDANCE_SPECS + COMPANION_SPECS


@dataclass(frozen=True, slots=True)
class ParamAnswer:
    """What to send for one PARAM_* request: the PARAM_VALUEs, and an operator text if something was refused."""

    reports: tuple[ParamReport, ...]
    broadcast: bool = False
    changed: bool = False
    error: str | None = None


class CompanionParams:
    """Component 191's parameter table.

    Parameters
    ----------
    values
        The starting values (defaults plus the ``.parm`` file and config overrides).
    save
        Persists the values after an accepted change (:meth:`companion.persistence.Store.save_params`;
        ``None``: not persisted); an :class:`OSError` from it is reported, the change is kept.
    """

    def __init__(self, values: ParamValues, save: Callable[[Mapping[str, float]], None] | None = None) -> None:
        self._server = ParamServer(values)
        self._save = save
        self.persist_errors = 0

    @property
    def values(self) -> ParamValues:
        """The current values."""
        return self._server.values

    def request_list(self) -> ParamAnswer:
        """Answer PARAM_REQUEST_LIST."""
        return ParamAnswer(tuple(self._server.list_all()))

    def request_read(self, name: str, index: int) -> ParamAnswer:
        """Answer PARAM_REQUEST_READ."""
        report = self._server.read(name, index)
        if report is None:
            what = f"index {index}" if index >= 0 else repr(name)
            return ParamAnswer((), error=f"Param {what} unknown"[:50])
        return ParamAnswer((report,))

    def set(self, name: str, value: float) -> ParamAnswer:
        """Answer PARAM_SET: store and persist, or refuse with the unchanged value."""
        outcome = self._server.set(name, value)
        if outcome.report is None:
            return ParamAnswer((), error=f"Param {name} unknown"[:50])
        if not outcome.accepted:
            return ParamAnswer((outcome.report,), error=f"Param refused: {outcome.error}")
        if outcome.changed and self._save is not None:
            try:
                self._save(dict(self._server.values))
            except OSError as exc:
                self.persist_errors += 1
                return ParamAnswer(
                    (outcome.report,), broadcast=True, changed=True, error=f"Param not saved: {exc.strerror}"
                )
        return ParamAnswer((outcome.report,), broadcast=outcome.changed, changed=outcome.changed)
