"""Shared helpers for the simulator tests: a sans-I/O autopilot with a fake clock, message builders."""

from __future__ import annotations

import importlib.resources
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from mavlink_sim.autopilot import Autopilot
from mavlink_sim.boat import Boat
from mavlink_sim.codec import Packer, Parser, mavlink
from mavlink_sim.sensors import Sensors
from mavlink_sim.world import load_world
from params._autopilot import AUTOPILOT_SPECS, PX4_SPECS
from params._sim import SIM_SPECS
from params.values import ParamValues
from params.vessels import vessel

SCENARIOS = Path(str(importlib.resources.files("mavlink_sim") / "scenarios"))
WORLD = SCENARIOS / "echo_park" / "world.toml"
PLAN = SCENARIOS / "echo_park" / "mission.plan"


def from_peer(message, system_id: int = 255, component_id: int = 190):
    """``message`` as received from (system_id, component_id): framed and parsed back."""
    data = Packer(system_id, component_id).pack(message)
    (parsed,) = Parser().feed(data)
    return parsed


class Bench:
    """An autopilot with a fake clock: ``advance(dt)`` moves physics and ticks, ``send`` delivers."""

    def __init__(self, px4: bool = False, params: dict[str, float] | None = None) -> None:
        self.world = load_world(str(WORLD))
        specs = (PX4_SPECS if px4 else AUTOPILOT_SPECS) + SIM_SPECS
        values = ParamValues(specs, params or {})
        self.boat = Boat(self.world, vessel(self.world.vessel_profile), self.world.seed)
        self.sensors = Sensors(self.world.sensors, self.world.seed + 1, noise=self.world.sensor_noise)
        self.ap = Autopilot(self.world, self.boat, self.sensors, values, px4=px4)
        self.t = 0.0
        self._steps = 0
        self._packer = Packer(1, 1)
        self._parser = Parser()
        self.out: list[Any] = self._wire(self.ap.tick(0.0))

    def _wire(self, messages) -> list[Any]:
        """Frame and parse back, so tests see exactly what goes on the wire."""
        data = b"".join(self._packer.pack(m) for m in messages)
        return self._parser.feed(data) if data else []

    def teleport(self, north_m: float, east_m: float) -> None:
        """Put the hull at rest where the FC's *estimate* is at this offset from the start pose.

        The estimate carries the GPS's slowly varying error (time constant 90 s): the truth is placed that
        far the other way, so that the autopilot's own position checks see the offset whatever the noise.
        """
        error_n, error_e = self.sensors.slow_position_error_m(self.boat.t_s)
        x = self.boat._x
        north = self.world.start_north_m + north_m - error_n
        east = self.world.start_east_m + east_m - error_e
        self.boat._x = (north, east, x[2], 0.0, 0.0, 0.0)
        self.boat._truth = None

    def advance(self, dt: float, step: float = 0.01) -> list[Any]:
        got: list[Any] = []
        for _ in range(round(dt / step)):
            self._steps += 1
            self.t = round(self._steps * step, 9)
            self.boat.advance(step)
            got += self._wire(self.ap.tick(self.t))
        self.out += got
        return got

    def send(self, message, system_id: int = 255, component_id: int = 190) -> list[Any]:
        got = self._wire(self.ap.receive(from_peer(message, system_id, component_id), self.t))
        self.out += got
        return got

    def command(
        self, command: int, *params: float, system_id: int = 255, component_id: int = 190, confirmation: int = 0
    ):
        p = list(params) + [0.0] * (7 - len(params))
        return self.send(mavlink.MAVLink_command_long_message(1, 1, command, confirmation, *p), system_id, component_id)


def of_type(messages: Iterable[Any], name: str) -> list[Any]:
    return [m for m in messages if m.get_type() == name]


def ack_result(messages: Iterable[Any], command: int) -> int:
    (ack,) = [m for m in messages if m.get_type() == "COMMAND_ACK" and m.command == command]
    return int(ack.result)


def texts(messages: Iterable[Any]) -> list[str]:
    return [m.text for m in messages if m.get_type() == "STATUSTEXT"]
