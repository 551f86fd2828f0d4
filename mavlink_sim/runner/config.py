"""What one run is (:class:`RunConfig`) and how its children are started (:class:`Launch`): the light part.

nsb-run starts the simulator and the companion first thing, before it imports what it needs to check the
scenario, to talk to the ground station and to write the report (numpy, pyproj, MAVSDK, ...: most of a
second): this module imports none of that, so the children load their own modules while the runner loads
its. A scenario that turns out not to load stops them again (:meth:`Launch.abandon`).
"""

from __future__ import annotations

import importlib.resources
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from mavlink_sim.runner.ports import free_udp_ports
from mavlink_sim.runner.processes import ChildProcess

__all__ = [
    "COMPANION_READY",
    "PX4_COMPANION_PARAMS",
    "PX4_SIM_PARAMS",
    "PX4_WHY",
    "SIM_READY",
    "Launch",
    "RunConfig",
    "companion_command",
    "default_plan",
    "default_suite",
    "default_world",
    "sim_command",
]


def _echo_park(name: str) -> Path:
    return Path(str(importlib.resources.files("mavlink_sim") / "scenarios" / "echo_park" / name))


def default_world() -> Path:
    """The installed Echo Park ``world.toml``."""
    return _echo_park("world.toml")


def default_plan() -> Path:
    """The installed Echo Park ``mission.plan``."""
    return _echo_park("mission.plan")


def default_suite() -> Path:
    """The installed suite (``mavlink_sim/scenarios/suite``)."""
    return Path(str(importlib.resources.files("mavlink_sim") / "scenarios" / "suite"))


SIM_READY = "nsb-sim: ready"
COMPANION_READY = "nsb-companion: ready"
LOCKSTEP_MIN_SPEEDUP = 2.0
"""For the default wall-clock limit: a healthy lockstep run goes 20-60x here; slower than 2x means stuck."""


@dataclass(frozen=True)
class RunConfig:
    """Everything one run needs.

    Attributes
    ----------
    world_path, plan_path
        The scenario files.
    out_dir
        Where the child logs go.
    report_path, track_path, tlog_path
        Output files.
    plots_dir
        Where the figures go, or None for none.
    lockstep
        Lockstep clock (else real time scaled by ``speedup``).
    speedup
        Real-time factor when not in lockstep.
    timeout_s
        Simulated time after which the run stops as failed.
    wall_timeout_s
        Wall time after which the run stops as failed (None: derived from ``timeout_s`` and the clock).
    seed
        Random seed for the simulator (None: the world's).
    quiet
        No progress bar.
    startup_timeout_s
        Per child, and for MAVSDK to see the autopilot.
    """

    world_path: Path
    plan_path: Path
    out_dir: Path
    report_path: Path
    track_path: Path
    tlog_path: Path
    plots_dir: Path | None
    lockstep: bool = True
    speedup: float = 1.0
    timeout_s: float = 3600.0
    wall_timeout_s: float | None = None
    seed: int | None = None
    quiet: bool = False
    startup_timeout_s: float = 30.0
    lock_timeout_s: float | None = None
    extra_sim_args: tuple[str, ...] = ()
    extra_companion_args: tuple[str, ...] = ()
    autopilot: str = "ardupilot"

    @property
    def px4(self) -> bool:
        """The PX4 flavour (``nsb-run --autopilot px4``, see :data:`PX4_SIM_PARAMS`, :data:`PX4_COMPANION_PARAMS`)."""
        return self.autopilot == "px4"

    def wall_limit_s(self) -> float:
        """The wall-clock time-out actually used."""
        if self.wall_timeout_s is not None:
            return self.wall_timeout_s
        speed = LOCKSTEP_MIN_SPEEDUP if self.lockstep else self.speedup
        return self.timeout_s / speed + 120.0


def sim_command(config: RunConfig, sim_port: int) -> list[str]:
    """The simulator's command line."""
    argv = [sys.executable, "-m", "mavlink_sim", "--world", str(config.world_path)]
    argv += ["--lockstep"] if config.lockstep else ["--speedup", repr(config.speedup)]
    argv += ["--track", str(config.track_path), "--listen", f"udpin:127.0.0.1:{sim_port}"]
    if config.seed is not None:
        argv += ["--seed", str(config.seed)]
    if config.lockstep and config.lock_timeout_s is not None:
        argv += ["--param", f"SIM_LOCK_TMO={config.lock_timeout_s!r}"]
    if config.px4:
        argv += ["--autopilot", "px4"]
        for name, value in PX4_SIM_PARAMS.items():
            argv += ["--param", f"{name}={value}"]
    return argv + list(config.extra_sim_args)


def companion_command(config: RunConfig, sim_port: int, gcs_port: int, state_dir: str) -> list[str]:
    """The companion's command line: its defaults, only the endpoints and files differ.

    PX4: a ``.parm`` file in the state dir with :data:`PX4_COMPANION_PARAMS` (written by :class:`Launch`).
    """
    argv = [sys.executable, "-m", "companion", "--fc", f"udpout:127.0.0.1:{sim_port}"]
    argv += ["--gcs", f"udpout:127.0.0.1:{gcs_port}", "--tlog", str(config.tlog_path), "--state-dir", state_dir]
    if config.px4:
        argv += ["--params", str(Path(state_dir) / PX4_PARM_NAME)]
    return argv + list(config.extra_companion_args)


#: The simulator's PX4 set-up for the companion's OFFBOARD strategy: offboard loss disarms (PX4's default 0,
#: Position mode, falls back to Hold without RC and leaves the DO_SET_ACTUATOR thrust on).
PX4_SIM_PARAMS = {"COM_OBL_RC_ACT": 7}
#: The companion's PX4 output profile: DO_SET_ACTUATOR (see :data:`PX4_WHY`).
PX4_COMPANION_PARAMS = {"OUT_PROFILE": 2}
PX4_PARM_NAME = "px4.parm"
PX4_WHY = (
    "nsb-run: PX4: the companion drives OUT_PROFILE 2 (DO_SET_ACTUATOR): PX4 holds actuator-set values in "
    "every mode, and the only FC-side stop is PX4's own offboard-loss action; the simulator's PX4 is set "
    "COM_OBL_RC_ACT 7 (Disarm), which the companion reads before it drives, so if the companion dies PX4 "
    "leaves OFFBOARD after COM_OF_LOSS_T (1 s) and disarms: every output to its disarmed value"
)


class Launch:
    """The two children of a run on free loopback ports (the simulator started first), and the companion's state dir.

    :meth:`start` needs no event loop; :func:`~mavlink_sim.runner.run.fly` waits for their ready lines and
    stops them.
    """

    def __init__(self, config: RunConfig) -> None:
        self.sim_port, self.gcs_port = free_udp_ports(2)
        for path in (config.track_path, config.tlog_path):
            path.parent.mkdir(parents=True, exist_ok=True)
            path.unlink(missing_ok=True)
        self._state_dir = tempfile.TemporaryDirectory(prefix="nsb-run-")
        if config.px4:
            lines = "".join(f"{name} {value}\n" for name, value in PX4_COMPANION_PARAMS.items())
            (Path(self._state_dir.name) / PX4_PARM_NAME).write_text(lines, encoding="utf-8")
        self.sim = ChildProcess("nsb-sim", sim_command(config, self.sim_port), config.out_dir / "sim.log")
        companion_argv = companion_command(config, self.sim_port, self.gcs_port, self._state_dir.name)
        self.companion = ChildProcess("nsb-companion", companion_argv, config.out_dir / "companion.log")

    @classmethod
    def start(cls, config: RunConfig) -> Launch:
        """Start the simulator, then the companion (see :class:`~mavlink_sim.runner.processes.ChildProcess`).

        Raises
        ------
        ProcessFailedError
            A command cannot be started (the one started is stopped again).
        """
        launch = cls(config)
        try:
            launch.sim.spawn(SIM_READY)
            launch.companion.spawn(COMPANION_READY)
        except BaseException:
            launch.abandon()
            raise
        return launch

    def abandon(self) -> None:
        """Kill both children at once and remove the state dir (a run that will not be flown)."""
        self.companion.kill_now()
        self.sim.kill_now()
        self.cleanup()

    def cleanup(self) -> None:
        """Remove the companion's state dir (once both children have exited)."""
        self._state_dir.cleanup()
