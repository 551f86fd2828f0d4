"""The service's exception tree.

``CompanionError`` is the root. ``LinkError`` is an endpoint that cannot be opened or used.
``ProtocolError`` splits, as in h11, into ``LocalProtocolError`` (we sent nonsense) and
``RemoteProtocolError`` (the peer did). ``CommandRejectedError`` is a COMMAND_ACK that was not
ACCEPTED, with the MAV_RESULT attached; ``CommandTimeoutError`` a command nobody acknowledged.
"""

from __future__ import annotations

__all__ = [
    "CommandRejectedError",
    "CommandTimeoutError",
    "CompanionError",
    "ConfigError",
    "LinkError",
    "LocalProtocolError",
    "MissionSyncError",
    "ProtocolError",
    "RemoteProtocolError",
]


class CompanionError(Exception):
    """Root of the companion's errors."""


class ConfigError(CompanionError, ValueError):
    """A configuration file or option that cannot be used; the message names the file/option."""


class LinkError(CompanionError):
    """An endpoint that cannot be opened, parsed or used; the message names the endpoint."""


class ProtocolError(CompanionError):
    """A MAVLink exchange that went wrong."""


class LocalProtocolError(ProtocolError):
    """We sent something the peer could not accept."""


class RemoteProtocolError(ProtocolError):
    """The peer sent something we cannot accept."""


class MissionSyncError(RemoteProtocolError):
    """A mission/fence/rally download that failed (time-out, refusal, bad items)."""


class CommandTimeoutError(ProtocolError):
    """A command that was not acknowledged after all retries."""

    def __init__(self, command: int, attempts: int) -> None:
        super().__init__(f"command {command}: no COMMAND_ACK after {attempts} attempts")
        self.command = command
        self.attempts = attempts


class CommandRejectedError(LocalProtocolError):
    """A COMMAND_ACK with a result other than ACCEPTED; ``result`` is the MAV_RESULT."""

    def __init__(self, command: int, result: int) -> None:
        super().__init__(f"command {command}: refused with MAV_RESULT {result}")
        self.command = command
        self.result = result
