"""Validated parameter values, and typed per-group views built from them.

:class:`ParamValues` is an immutable name -> value mapping over a table of :class:`ParamSpec`:
every name is declared, every value in range. Code does not read it at call time: each owner builds
its frozen group dataclass once (``values.build(NsbParams)``) and passes that into constructors and
pure functions; a PARAM_SET yields a new :class:`ParamValues` and a new group value that the owning
task swaps in.

A group dataclass declares which parameter each field comes from with :func:`param`::

    @dataclass(frozen=True, slots=True)
    class NsbParams:
        obstacle_gain: float = param("NSB_LAMBDA1")
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator, Mapping
from typing import Any, TypeVar

from params.spec import ParamError, ParamRule, ParamSpec, UnknownParamError

__all__ = ["ParamValues", "param", "param_names"]

_T = TypeVar("_T")
_METADATA_KEY = "param_id"


def param(name: str) -> Any:  # noqa: ANN401 - a dataclass field, typed by its annotation
    """Declare a dataclass field whose value is the parameter ``name``.

    The field gets no default: :meth:`ParamValues.build` supplies every field.
    """
    return dataclasses.field(metadata={_METADATA_KEY: name})


def param_names(group: type) -> tuple[str, ...]:
    """Names of the parameters that the fields of the dataclass ``group`` read."""
    return tuple(f.metadata[_METADATA_KEY] for f in dataclasses.fields(group) if _METADATA_KEY in f.metadata)


def _rules() -> tuple[ParamRule, ...]:
    # Imported here: the table's group modules import this module for :func:`param`.
    from params.definitions import RULES  # noqa: PLC0415

    return RULES


class ParamValues(Mapping[str, float]):
    """An immutable, validated set of values for a table of parameters.

    Parameters
    ----------
    specs
        The table: every name that may appear.
    overrides
        Values that differ from the defaults; each is validated.

    Raises
    ------
    UnknownParamError
        For a name the table does not declare.
    ParamError
        For a value outside its range or of the wrong type, or values that break a
        :class:`params.ParamRule` (e.g. OUT_PWM_MIN < OUT_PWM_TRIM < OUT_PWM_MAX).
    """

    __slots__ = ("_specs", "_values")

    def __init__(self, specs: Iterable[ParamSpec], overrides: Mapping[str, float] | None = None) -> None:
        self._specs: dict[str, ParamSpec] = {}
        for spec in specs:
            if spec.name in self._specs:
                msg = f"{spec.name}: declared twice"
                raise ParamError(msg)
            self._specs[spec.name] = spec
        self._values = {name: spec.default for name, spec in self._specs.items()}
        for name, value in (overrides or {}).items():
            self._values[name] = self.spec(name).validate(value)
        self._check_rules()

    def _check_rules(self) -> None:
        for rule in _rules():
            rule.check(self._values)

    def spec(self, name: str) -> ParamSpec:
        """The declaration of ``name``; :class:`UnknownParamError` if there is none."""
        try:
            return self._specs[name]
        except KeyError:
            msg = f"{name!r} is not a known parameter"
            raise UnknownParamError(msg) from None

    @property
    def specs(self) -> tuple[ParamSpec, ...]:
        """The table, in declaration order (which is also the PARAM protocol's index order)."""
        return tuple(self._specs.values())

    def replace(self, changes: Mapping[str, float]) -> ParamValues:
        """A new set with ``changes`` applied (validated); this one is unchanged."""
        new = ParamValues.__new__(ParamValues)
        new._specs = self._specs
        new._values = dict(self._values)
        for name, value in changes.items():
            new._values[name] = self.spec(name).validate(value)
        new._check_rules()
        return new

    def build(self, group: type[_T]) -> _T:
        """Build the frozen group dataclass ``group`` from these values."""
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(group):  # type: ignore[arg-type]
            name = f.metadata.get(_METADATA_KEY)
            if name is None:
                continue
            value = self[name]
            kwargs[f.name] = int(value) if self.spec(name).type.is_integer else value
        return group(**kwargs)

    def changed(self) -> dict[str, float]:
        """The values that differ from their defaults."""
        return {n: v for n, v in self._values.items() if v != self._specs[n].default}

    def __getitem__(self, name: str) -> float:
        try:
            return self._values[name]
        except KeyError:
            msg = f"{name!r} is not a known parameter"
            raise UnknownParamError(msg) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __repr__(self) -> str:
        return f"ParamValues({len(self)} parameters, changed={self.changed()!r})"
