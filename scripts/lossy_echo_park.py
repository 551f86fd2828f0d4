"""A full Echo Park mission flown with the ground-station link through a lossy radio (issue 9).

``python scripts/lossy_echo_park.py [--loss 0.2] [--delay 0.2] [--seed 1] [--out DIR]`` starts the simulator
in lockstep (ArduPilot flavour, Echo Park world, no plan), the companion (in this process, as
``scripts/bench_lossy.py`` does) and a seeded :class:`mavlink_sim.radio.LossyProxy` in front of the
companion's ground-station port; a pymavlink ground station behind the radio heartbeats at 1 Hz, uploads
the Echo Park plan (mission, fence, rally: tests/sim/lossy.py ``upload_items``), waits for the companion's
``Mission: 22 targets``, arms and starts the mission (each COMMAND_LONG sent again until its COMMAND_ACK
comes back through the radio) and waits for ``Restore reached``. The radio is only on the ground-station
link: the FC link is the simulator's lockstep link and stays clean (see the README's "Lossy radios").

It prints the upload time, the targets reached (the companion's memory), the contacts and the deepest
safety-zone entry of the simulator's truth track (``mavlink_sim.runner.report``), the mission's simulated
and wall time, and the relay's and the radio's counters.
"""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_lossy import CompanionThread, free_port

from mavlink_sim.pytest_plugin import start_simulator
from mavlink_sim.radio import Impairment, LossyProxy
from mavlink_sim.runner.report import contact_count, max_zone_penetration
from mavlink_sim.runner.run import judge_inputs
from mavlink_sim.runner.scenario import load_scenario
from mavlink_sim.runner.track import load_track
from tests.sim.lossy import ECHO_PARK, M, Station, plan_lists, upload_items

_WORLD = ECHO_PARK.parent / "world.toml"


def _command(station: Station, command: int, *params: float, attempts: int = 20) -> int | None:
    """COMMAND_LONG to 1/1 until its COMMAND_ACK arrives (1.5 s each, the protocol's time-out)."""
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    for _ in range(attempts):
        station.send(M.MAVLink_command_long_message(1, 1, command, 0, *p))
        deadline = time.monotonic() + 1.5
        while time.monotonic() < deadline:
            for msg in station.receive(0.05):
                if msg.get_type() == "COMMAND_ACK" and msg.command == command and msg.get_srcComponent() == 1:
                    return int(msg.result)
    return None


def fly(args: argparse.Namespace) -> int:  # noqa: PLR0915 - one flight, start to end
    """Fly once; print the figures."""
    out = Path(args.out or tempfile.mkdtemp(prefix="lossy-echo-park-"))
    out.mkdir(parents=True, exist_ok=True)
    track_path = out / "track.csv"
    sim = start_simulator(lockstep=True, track=track_path, seed=args.seed)
    fc_port = int(sim.endpoint.rsplit(":", 1)[1])
    gcs_port = free_port()
    radio = Impairment(drop=args.loss, delay_s=args.delay)
    texts: list[tuple[float, str]] = []
    lockstep: list[str] = []

    def stop_sim() -> None:  # its lockstep summary (frames advanced on a time-out) is its last stderr line
        sim.process.terminate()
        with contextlib.suppress(subprocess.TimeoutExpired):
            sim.process.wait(10)
        with contextlib.suppress(OSError):
            lockstep.extend(line for line in Path(sim.stderr_path).read_text().splitlines() if "lockstep" in line)
        sim.stop()

    with contextlib.ExitStack() as stack:
        stack.callback(stop_sim)
        companion = stack.enter_context(CompanionThread(f"udpout:127.0.0.1:{fc_port}", gcs_port, out / "state", {}))
        assert companion.app is not None
        core = companion.app.core
        say = core.say

        def hear(severity: int, text: str) -> None:
            texts.append((time.monotonic(), text))
            say(severity, text)

        core.say = hear  # type: ignore[method-assign] # the operator's texts, before the radio loses any
        proxy = stack.enter_context(LossyProxy(gcs_port, radio, radio, seed=args.seed))
        station = Station(proxy.port)
        stack.callback(station.close)
        stop = threading.Event()

        def heartbeats() -> None:
            while not stop.wait(1.0):
                station.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))  # a GCS, as QGC sends

        beat = threading.Thread(target=heartbeats, daemon=True)
        beat.start()
        stack.callback(stop.set)
        time.sleep(2.0)
        start = time.monotonic()
        wanted = plan_lists(0)
        results = {kind: upload_items(station, wanted[kind], kind) for kind in (0, 1, 2)}
        upload_s = time.monotonic() - start
        print(f"upload through the radio: {results} in {upload_s:.1f} s", flush=True)
        if any(r != "accepted" for r in results.values()):
            return 1
        deadline = time.monotonic() + 60
        while not any("Mission: 22 targets" in t for _, t in texts) and time.monotonic() < deadline:
            time.sleep(0.2)
        arm = None
        for _ in range(30):  # pre-arm checks clear on their own (GPS fix)
            arm = _command(station, 400, 1.0)
            if arm == 0:
                break
            time.sleep(0.5)
        started = _command(station, 300, 0.0, 0.0)
        armed_at = time.monotonic()
        print(f"arm: {arm}, mission start: {started}", flush=True)
        deadline = time.monotonic() + args.wall_limit_s
        while not any(t == "Restore reached" for _, t in texts) and time.monotonic() < deadline:
            time.sleep(0.5)
        restore = any(t == "Restore reached" for _, t in texts)
        wall_s = time.monotonic() - armed_at
        visited = len(core.controller.memory.visited)
        skipped = len(core.controller.memory.skipped)
        relay = core.relay.counts
        counts = dict(proxy.counts)
    track = load_track(track_path)
    scenario = load_scenario(_WORLD, ECHO_PARK)
    zones = judge_inputs(scenario).zones
    penetration = max_zone_penetration(track, zones)
    t = track["t_s"]
    print(f"radio: loss {args.loss} each way, delay {args.delay} s, seed {args.seed}; proxy {counts}")
    print(f"targets reached {visited}/22 (skipped {skipped}), restore reached {restore}")
    print(f"contacts {contact_count(track)}, deepest zone entry {penetration.depth_m:.2f} m")
    print(f"track {float(t[-1]) - float(t[0]):.0f} s simulated, mission {wall_s:.0f} s wall after arming")
    print(f"relay {relay}")
    print(lockstep[-1] if lockstep else "nsb-sim: no lockstep summary")
    print(f"out: {out}")
    return 0 if restore and visited + skipped == 22 else 1


def main() -> int:
    """Command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--loss", type=float, default=0.2)
    parser.add_argument("--delay", type=float, default=0.2)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--wall-limit-s", type=float, default=1200.0)
    parser.add_argument("--out", type=Path, default=None)
    return fly(parser.parse_args())


if __name__ == "__main__":
    sys.exit(main())
