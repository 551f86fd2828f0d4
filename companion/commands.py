"""Commands: the ones addressed to the companion (answered), and the ones it sends (acknowledged).

* :func:`answer_command` (pure) answers a COMMAND_LONG/COMMAND_INT addressed to component 191:
  ``MAV_CMD_REQUEST_MESSAGE`` for AUTOPILOT_VERSION (148) and ``MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES``
  -> ACCEPTED and the companion's own AUTOPILOT_VERSION; any other request or command ->
  UNSUPPORTED, at once (an unanswered request stalls QGroundControl's connect). Retries (same
  command again) are answered again: answering is stateless.
* :class:`CommandClient` sends commands to the flight controller and awaits their COMMAND_ACK with
  the pending-futures pattern: one future per command id, removed in ``finally``, each attempt under
  ``asyncio.timeout``, bounded retries with ``confirmation`` counting up; a refusal raises
  :class:`CommandRejectedError` with the MAV_RESULT. Output commands (DO_SET_SERVO/ACTUATOR) are not
  sent through it: they go out every period without waiting (see :mod:`companion.outputs`).
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from companion import codec
from companion.errors import CommandRejectedError, CommandTimeoutError

__all__ = ["CommandAnswer", "CommandClient", "answer_command"]


@dataclass(frozen=True, slots=True)
class CommandAnswer:
    """The COMMAND_ACK result, and whether AUTOPILOT_VERSION follows it."""

    result: int
    send_autopilot_version: bool = False


def answer_command(command: codec.Command) -> CommandAnswer:
    """How the companion answers a command addressed to it."""
    if command.command == codec.MAV_CMD_REQUEST_MESSAGE and int(command.params[0]) == codec.MSG_ID_AUTOPILOT_VERSION:
        return CommandAnswer(codec.MAV_RESULT_ACCEPTED, send_autopilot_version=True)
    if command.command == codec.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        return CommandAnswer(codec.MAV_RESULT_ACCEPTED, send_autopilot_version=True)
    return CommandAnswer(codec.MAV_RESULT_UNSUPPORTED)


class CommandClient:
    """Sends COMMAND_LONGs to one target and waits for their acknowledgement.

    Parameters
    ----------
    send
        Sends a packed frame to the flight controller.
    encoder
        The companion's encoder.
    target
        (system, component) of the target, read at each send.
    """

    def __init__(
        self, send: Callable[[bytes], None], encoder: codec.Encoder, target: Callable[[], tuple[int, int]]
    ) -> None:
        self._send = send
        self._encoder = encoder
        self._target = target
        self._pending: dict[int, asyncio.Future[int]] = {}

    def on_ack(self, ack: codec.CommandAck) -> bool:
        """Resolve the pending command this ack is for; ``False`` if nobody waits for it."""
        future = self._pending.get(ack.command)
        if future is None or future.done():
            return False
        if ack.result == codec.MAV_RESULT_IN_PROGRESS:
            return True
        future.set_result(ack.result)
        return True

    async def send(self, command: int, params: Sequence[float], timeout_s: float = 0.5, retries: int = 3) -> int:
        """Send ``command`` and return MAV_RESULT_ACCEPTED.

        Raises
        ------
        CommandRejectedError
            The target answered with another result.
        CommandTimeoutError
            No answer after ``retries`` attempts.
        """
        if command in self._pending:
            msg = f"command {command} is already in flight"
            raise RuntimeError(msg)
        future: asyncio.Future[int] = asyncio.get_running_loop().create_future()
        self._pending[command] = future
        try:
            for attempt in range(retries):
                system, component = self._target()
                self._send(self._encoder.command_long(system, component, command, params, confirmation=attempt))
                try:
                    async with asyncio.timeout(timeout_s):
                        result = await asyncio.shield(future)
                except TimeoutError:
                    continue
                if result != codec.MAV_RESULT_ACCEPTED:
                    raise CommandRejectedError(command, result)
                return result
            raise CommandTimeoutError(command, retries)
        finally:
            del self._pending[command]
            if not future.done():
                future.cancel()
