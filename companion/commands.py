"""Commands: the ones addressed to the companion (answered), and the ones it sends (acknowledged).

* :func:`answer_command` (pure) answers a COMMAND_LONG/COMMAND_INT addressed to component 191:
  ``MAV_CMD_REQUEST_MESSAGE`` for AUTOPILOT_VERSION (148) and ``MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES``
  -> ACCEPTED and the companion's own AUTOPILOT_VERSION; any other request or command ->
  UNSUPPORTED, at once (an unanswered request stalls QGroundControl's connect). Retries (same
  command again) are answered again: answering is stateless.
* :class:`CommandQueue` (sans-I/O) sends set-up commands to the flight controller one at a time and
  matches their COMMAND_ACK, with time-outs and bounded retries (``confirmation`` counting up) read
  from the caller's clock. Output commands (DO_SET_SERVO/ACTUATOR) are not sent through it: they go
  out every period without waiting (see :mod:`companion.outputs`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion import codec

__all__ = ["CommandAnswer", "CommandOutcome", "CommandQueue", "answer_command"]


@dataclass(frozen=True, slots=True)
class CommandAnswer:
    """The COMMAND_ACK result, and whether AUTOPILOT_VERSION follows it."""

    result: int
    send_autopilot_version: bool = False


def answer_command(command: codec.Command) -> CommandAnswer:
    """How the companion answers a command addressed to it."""
    if command.command == codec.MAV_CMD_REQUEST_MESSAGE and command.params[0] == codec.MSG_ID_AUTOPILOT_VERSION:
        # Compared as a float: a NaN or inf id is simply not AUTOPILOT_VERSION (UNSUPPORTED below).
        return CommandAnswer(codec.MAV_RESULT_ACCEPTED, send_autopilot_version=True)
    if command.command == codec.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        return CommandAnswer(codec.MAV_RESULT_ACCEPTED, send_autopilot_version=True)
    return CommandAnswer(codec.MAV_RESULT_UNSUPPORTED)


@dataclass(frozen=True, slots=True)
class CommandOutcome:
    """How one queued command ended: the MAV_RESULT, or ``None`` if it was never acknowledged."""

    command: int
    result: int | None


class CommandQueue:
    """Commands to the flight controller, one at a time, each acknowledged or retried (sans-I/O).

    The acknowledgement names only the command id, so two commands with the same id (two stream
    requests, say) cannot be in flight together: the queue sends one, waits for its COMMAND_ACK (an
    IN_PROGRESS ack keeps waiting), re-sends it with ``confirmation`` counting up after ``timeout_s``,
    gives up after ``retries`` attempts, then sends the next. :meth:`replace` drops whatever was
    queued or in flight (a reconnect starts the set-up afresh; nothing is ever "already in flight").
    Every finished command lands in :attr:`outcomes` (drained by the caller).

    Parameters
    ----------
    encoder
        Packs COMMAND_LONG as the companion component.
    timeout_s, retries
        Time-out of one attempt, and attempts per command.
    """

    def __init__(self, encoder: codec.Encoder, timeout_s: float = 0.5, retries: int = 3) -> None:
        self._encoder = encoder
        self._timeout_s = timeout_s
        self._retries = retries
        self._queue: list[tuple[int, tuple[float, ...]]] = []
        self._target = (0, 0)
        self._attempt = 0
        self._deadline_s = math.inf
        self.outcomes: list[CommandOutcome] = []

    @property
    def in_flight(self) -> int | None:
        """The command id waiting for its acknowledgement, if any."""
        return self._queue[0][0] if self._queue else None

    def replace(
        self, commands: Sequence[tuple[int, Sequence[float]]], target: tuple[int, int], now_s: float
    ) -> list[bytes]:
        """Forget what was queued; queue ``commands`` for ``target`` and send the first."""
        self._queue = [(command, tuple(params)) for command, params in commands]
        self._target = target
        self._attempt = 0
        return self._send(now_s)

    def add(self, command: int, params: Sequence[float], target: tuple[int, int], now_s: float) -> list[bytes]:
        """Queue one more command (unless the same command is already queued); sent at once if the queue was idle."""
        if any(queued == command for queued, _ in self._queue):
            return []
        idle = not self._queue
        self._queue.append((command, tuple(params)))
        if not idle:
            return []
        self._target = target
        self._attempt = 0
        return self._send(now_s)

    def _send(self, now_s: float) -> list[bytes]:
        if not self._queue:
            self._deadline_s = math.inf
            return []
        command, params = self._queue[0]
        frame = self._encoder.command_long(*self._target, command, params, confirmation=self._attempt)
        self._attempt += 1
        self._deadline_s = now_s + self._timeout_s
        return [frame]

    def _finish(self, result: int | None, now_s: float) -> list[bytes]:
        command, _ = self._queue.pop(0)
        self.outcomes.append(CommandOutcome(command, result))
        self._attempt = 0
        return self._send(now_s)

    def on_ack(self, ack: codec.CommandAck, now_s: float) -> tuple[bool, list[bytes]]:
        """Whether ``ack`` was for the command in flight, and the frames to send next."""
        if ack.command != self.in_flight:
            return False, []
        if ack.result == codec.MAV_RESULT_IN_PROGRESS:
            self._deadline_s = now_s + self._timeout_s
            return True, []
        return True, self._finish(ack.result, now_s)

    def tick(self, now_s: float) -> list[bytes]:
        """Re-send on a time-out, or give up on the command and go on with the next."""
        if now_s < self._deadline_s:
            return []
        if self._attempt >= self._retries:
            return self._finish(None, now_s)
        return self._send(now_s)
