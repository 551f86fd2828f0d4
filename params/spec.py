"""The declaration of one tunable: :class:`ParamSpec`, and the errors bad values raise.

A parameter's name is its MAVLink ``param_id``: at most 16 characters, upper snake case, with a
group prefix (``NSB_``, ``SUP_``, ``MAN_``, ``OUT_``, ``COMP_``, ``SIM_``). The one exception is the
simulated autopilot's own table (:mod:`params._autopilot`), which keeps ArduPilot Rover's names
(``SERVO1_FUNCTION``, ``RC_OVERRIDE_TIME``...) so that a ground station sees what a real boat has.
"""

from __future__ import annotations

import enum
import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = [
    "GROUP_PREFIXES",
    "MAX_NAME_LENGTH",
    "ParamError",
    "ParamRule",
    "ParamSpec",
    "ParamType",
    "UnknownParamError",
]

#: MAVLink's param_id is a char[16]: a name of exactly 16 characters has no NUL terminator.
MAX_NAME_LENGTH = 16

#: Group prefixes of the project's own parameters.
GROUP_PREFIXES = ("NSB_", "SUP_", "MAN_", "OUT_", "COMP_", "SIM_")

_NAME_PATTERN = re.compile(r"^[A-Z][A-Z0-9_]*$")


class ParamError(ValueError):
    """A parameter value or name that cannot be accepted; the message names the parameter."""


class UnknownParamError(ParamError, KeyError):
    """A name that no :class:`ParamSpec` declares."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class ParamType(enum.IntEnum):
    """How a value travels in PARAM_VALUE / PARAM_SET (MAV_PARAM_TYPE numbers).

    Values are sent C-cast (an integer 7 travels as the float 7.0), as ArduPilot does and as QGC and
    MAVSDK expect from an ArduPilot system.
    """

    INT8 = 2
    INT16 = 4
    INT32 = 6
    REAL32 = 9

    @property
    def is_integer(self) -> bool:
        """Whether values of this type are whole numbers."""
        return self is not ParamType.REAL32


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One tunable, declared once.

    Parameters
    ----------
    name
        MAVLink param_id (<= 16 characters).
    default
        Value used when nothing overrides it, in ``units``.
    minimum, maximum
        Inclusive range; a value outside it is refused, never clamped.
    units
        SI unit symbol (``m``, ``m/s``, ``rad``, ``s``, ``N``, ``Hz``...), or ``""`` for a pure number,
        or an enumeration description such as ``enum``.
    description
        One line for the operator (shown in the README table and by ``python -m params``).
    type
        The MAVLink parameter type.
    choices
        For enumerations: value -> meaning. Values outside it are refused.
    """

    name: str
    default: float
    minimum: float
    maximum: float
    units: str
    description: str
    type: ParamType = ParamType.REAL32
    choices: dict[int, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.name or len(self.name) > MAX_NAME_LENGTH or not _NAME_PATTERN.match(self.name):
            msg = (
                f"parameter name {self.name!r}: must be 1 to {MAX_NAME_LENGTH} characters of "
                "A-Z, 0-9 and _, starting with a letter"
            )
            raise ParamError(msg)
        if not self.minimum <= self.maximum:
            msg = f"{self.name}: minimum {self.minimum} is above maximum {self.maximum}"
            raise ParamError(msg)
        self.validate(self.default)

    def validate(self, value: float) -> float:
        """Return ``value`` as stored (a float, whole for integer types) or raise :class:`ParamError`.

        Raises
        ------
        ParamError
            If the value is not a finite number, is fractional for an integer type, lies outside
            ``[minimum, maximum]`` or is not one of ``choices``. The message names the parameter, the
            value and what is allowed.
        """
        if isinstance(value, bool) or not isinstance(value, int | float):
            msg = f"{self.name}: {value!r} is not a number"
            raise ParamError(msg)
        number = float(value)
        if not math.isfinite(number):
            msg = f"{self.name}: {value!r} is not a finite number"
            raise ParamError(msg)
        if self.type.is_integer and not number.is_integer():
            msg = f"{self.name}: {value!r} must be a whole number ({self.type.name})"
            raise ParamError(msg)
        if not self.minimum <= number <= self.maximum:
            msg = (
                f"{self.name}: {value!r} is outside the allowed range "
                f"[{_fmt(self.minimum)}, {_fmt(self.maximum)}] {self.units}".rstrip()
            )
            raise ParamError(msg)
        if self.choices and int(number) not in self.choices:
            allowed = ", ".join(f"{k} ({v})" for k, v in sorted(self.choices.items()))
            msg = f"{self.name}: {value!r} is not one of {allowed}"
            raise ParamError(msg)
        return number


def _fmt(number: float) -> str:
    return f"{number:g}"


@dataclass(frozen=True, slots=True)
class ParamRule:
    """A condition between parameters that no single range can express (e.g. MIN < TRIM < MAX).

    Checked whenever a :class:`params.ParamValues` holding all of ``names`` is built or changed; a set of
    values that breaks it is refused with :class:`ParamError`, so a PARAM_SET that would invert the PWM
    range or put two actuators on one output never takes effect.

    Parameters
    ----------
    names
        The parameters involved, in the order ``holds`` takes them.
    holds
        ``holds(*values) -> bool``.
    description
        What must be true, for the error message.
    """

    names: tuple[str, ...]
    holds: Callable[..., bool]
    description: str

    def check(self, values: dict[str, float]) -> None:
        """Raise :class:`ParamError` naming the parameters and their values if the rule is broken."""
        if all(name in values for name in self.names) and not self.holds(*(values[n] for n in self.names)):
            got = ", ".join(f"{n}={values[n]:g}" for n in self.names)
            msg = f"{self.description} (got {got})"
            raise ParamError(msg)
