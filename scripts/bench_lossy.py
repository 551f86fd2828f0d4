"""Plan uploads through a lossy radio, ground station -> companion -> simulator (issue 9's figure).

``python scripts/bench_lossy.py [--client pymavlink|mavsdk] [--runs N] [--loss P] [--delay S]
[--mavsdk-timeout S] [--direct]`` starts a simulator (ArduPilot flavour, two ``udpin`` endpoints) and
a companion (in this process, its FC link on the first endpoint, its ground-station endpoint ``udpin``),
puts a seeded :class:`mavlink_sim.radio.LossyProxy` (``--loss`` each way, ``--delay`` each way) in front of
the companion's ground-station port and uploads N plans (Echo Park's mission, fence and rally, every
position shifted by the run number so each plan differs) through it with the chosen client. After
each plan a clean station on the simulator's second endpoint downloads the three lists and each list is
classified (:func:`tests.sim.lossy.outcome`): completed (the station was told ACCEPTED and the vehicle
stores it), failed cleanly (the station reported failure and the vehicle kept the previous list),
failed partly stored (reported, and the vehicle holds what ArduPilot's non-atomic mission and rally
uploads leave: the new items received, then the old ones), or not clean (reported failure but stored:
the final ACK was lost; ACCEPTED but not stored; broken).
``--direct`` leaves the companion out (the proxy in front of the simulator) for comparison.

Through the companion a failed ArduPilot mission or rally list is put back by the companion
(companion/mission_restore.py): after a failure the bench waits for the vehicle's 8 s time-out and the
companion's restore before it downloads. It checks, and prints, that every plan either completed (every
list told ACCEPTED and downloaded back identical) or failed with every list that did not complete back to
the previous plan's list ("failed, previous kept"; "all three previous" when no list of it completed);
anything else is "NOT CLEAN" and the exit status is 1.

It prints one line per plan and a summary: plans completed, plans failed clean, lists by outcome, the
median and 90th percentile of a completed plan's upload time, and the companion relay's and restorer's
counters.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ctypes
import socket
import statistics
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from companion.app import Companion, CompanionConfig, run
from mavlink_sim.codec import MissionItem
from mavlink_sim.pytest_plugin import start_simulator
from mavlink_sim.radio import Impairment, LossyProxy
from tests.sim.lossy import Station, download_items, outcome, plan_lists, upload_items

_NAMES = ("mission", "fence", "rally")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class CompanionThread:
    """The companion service on its own event loop in a thread."""

    def __init__(self, fc: str, gcs_port: int, state_dir: Path, params: dict[str, float]) -> None:
        from params import ParamValues  # noqa: PLC0415
        from params.definitions import COMPANION_SPECS, GUIDANCE_SPECS  # noqa: PLC0415

        values = ParamValues(GUIDANCE_SPECS + COMPANION_SPECS, params)
        self.config = CompanionConfig(fc=fc, gcs=(f"udpin:127.0.0.1:{gcs_port}",), state_dir=state_dir, values=values)
        self.app: Companion | None = None
        self._loop = asyncio.new_event_loop()
        self._stop: asyncio.Event | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)

        async def main() -> None:
            self._stop = asyncio.Event()

            def ready(app: Companion) -> None:
                self.app = app
                self._ready.set()

            await run(self.config, ready=ready, stop=self._stop)

        self._loop.run_until_complete(main())

    def __enter__(self) -> CompanionThread:
        self._thread.start()
        if not self._ready.wait(20):
            msg = "companion did not start"
            raise RuntimeError(msg)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(10)


# --- clients -----------------------------------------------------------------------------------------


def _pymavlink_upload(port: int, wanted: dict[int, list[MissionItem]]) -> dict[int, str]:
    station = Station(port)
    try:
        return {kind: upload_items(station, wanted[kind], kind) for kind in (0, 1, 2)}
    finally:
        station.close()


class MavsdkClient:
    """A MAVSDK-Python 4.1 ground station connected to ``udpout://127.0.0.1:port``."""

    def __init__(self, port: int, timeout_s: float | None) -> None:
        self.port = port
        self.timeout_s = timeout_s
        self.mavsdk: Any = None
        self.mission: Any = None

    async def open(self) -> None:
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: PLC0415 - only for this client
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync  # noqa: PLC0415

        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        if self.timeout_s is not None:
            # Mavsdk::set_timeout_s (not wrapped by MAVSDK-Python 4.1): MAVSDK's documented knob for a
            # high-latency link; the default is 0.5 s.
            inner = self.mavsdk._mavsdk
            inner._lib.mavsdk_set_timeout_s.argtypes = [ctypes.c_void_p, ctypes.c_double]
            inner._lib.mavsdk_set_timeout_s(inner._handle, self.timeout_s)
        await self.mavsdk.add_any_connection(f"udpout://127.0.0.1:{self.port}")
        system = await self.mavsdk.first_autopilot(timeout_s=30.0)
        if system is None:
            msg = "MAVSDK found no autopilot"
            raise RuntimeError(msg)
        self.mission = MissionRawAsync(system)

    async def upload(self, wanted: dict[int, list[MissionItem]]) -> dict[int, str]:
        from mavsdk.asyncio.plugins.mission_raw import MissionItem as RawItem  # noqa: PLC0415

        calls = (self.mission.upload_mission, self.mission.upload_geofence, self.mission.upload_rally_points)
        results: dict[int, str] = {}
        for kind in (0, 1, 2):
            items = [
                RawItem(
                    it.seq, it.frame, it.command, int(k == 0), it.autocontinue,
                    it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, kind,
                )
                for k, it in enumerate(wanted[kind])
            ]  # fmt: skip
            try:
                await calls[kind](items)
                results[kind] = "accepted"
            except Exception as exc:
                results[kind] = f"{type(exc).__name__}: {exc}"[:60]
        return results


# --- the bench -----------------------------------------------------------------------------------------


def bench(args: argparse.Namespace) -> int:  # noqa: PLR0912, PLR0915 - one measurement, start to end
    """Run the uploads; print per plan and a summary."""
    import tempfile  # noqa: PLC0415

    sim = start_simulator(listen=("udpin:127.0.0.1:0", "udpin:127.0.0.1:0"))
    fc_port = int(sim.endpoints[0].rsplit(":", 1)[1])
    clean_port = int(sim.endpoints[1].rsplit(":", 1)[1])
    gcs_port = free_port()
    radio = Impairment(drop=args.loss, delay_s=args.delay, jitter_s=args.jitter)
    params = {name: float(value) for name, _, value in (p.partition("=") for p in args.param)}
    outcomes: dict[str, int] = {}
    times: list[float] = []
    complete = failed_clean = failed_all_previous = not_clean = 0
    with contextlib.ExitStack() as stack:
        stack.callback(sim.stop)
        state = Path(stack.enter_context(tempfile.TemporaryDirectory()))
        companion = None
        if not args.direct:
            companion = stack.enter_context(CompanionThread(f"udpout:127.0.0.1:{fc_port}", gcs_port, state, params))
            time.sleep(2.0)
        target = fc_port if args.direct else gcs_port
        proxy = stack.enter_context(LossyProxy(target, radio, radio, seed=args.seed))
        clean = Station(clean_port, system_id=250)
        stack.callback(clean.close)
        loop = asyncio.new_event_loop()
        stack.callback(loop.close)
        client = None
        if args.client == "mavsdk":
            client = MavsdkClient(proxy.port, args.mavsdk_timeout)
            loop.run_until_complete(client.open())
        stored = {kind: [] for kind in (0, 1, 2)} if args.fresh else plan_lists(0)
        if not args.fresh:
            # The first plan goes through the companion over a clean link (not the radio), so that the
            # companion knows the FC's lists as a station on its radio port would have left them.
            first = Station(target, system_id=251)
            try:
                for kind in (0, 1, 2):
                    assert upload_items(first, stored[kind], kind) == "accepted"
            finally:
                first.close()
            if companion is not None and companion.app is not None:
                _settle(companion.app, 10.0)
                time.sleep(2.0)  # the companion's download of the first plan
        for run_number in range(args.runs):
            wanted = plan_lists(run_number + 1)
            start = time.monotonic()
            if client is not None:
                results = loop.run_until_complete(client.upload(wanted))
            else:
                results = _pymavlink_upload(proxy.port, wanted)
            took = time.monotonic() - start
            if any(r != "accepted" for r in results.values()):
                time.sleep(9.0)  # a transfer the station gave up on times out on the vehicle (8 s)
                if companion is not None and companion.app is not None:
                    _settle(companion.app, 10.0)  # ... and the companion puts the previous list back
            verdicts = {}
            for kind in (0, 1, 2):
                what = outcome(results[kind], download_items(clean, kind), wanted[kind], stored[kind])
                if "stored" in what or what == "completed":
                    stored[kind] = wanted[kind]
                short = what.split(" (")[0]
                verdicts[kind] = what
                key = f"{_NAMES[kind]}: {short}"
                outcomes[key] = outcomes.get(key, 0) + 1
            if all(v == "completed" for v in verdicts.values()):
                complete += 1
                times.append(took)
                plan = "completed"
            elif all(v == "completed" or v.startswith("failed cleanly") for v in verdicts.values()):
                previous_all = not any(v == "completed" for v in verdicts.values())
                plan = "failed, previous kept" + (" (all three previous)" if previous_all else "")
                failed_clean += 1
                failed_all_previous += previous_all
            else:
                plan = "NOT CLEAN"
                not_clean += 1
            print(f"plan {run_number + 1}: {took:.1f} s {plan} {verdicts}", flush=True)
        print(f"client {args.client}, loss {args.loss} each way, delay {args.delay} s, seed {args.seed}, {params} "
              f"{'direct to the simulator' if args.direct else 'through the companion'}")  # fmt: skip
        print(f"plans completed (every list ACCEPTED and downloaded back identical): {complete}/{args.runs}")
        print(
            f"plans failed with every list not completed back to the previous plan's: {failed_clean}/{args.runs}"
            f" ({failed_all_previous} of them with all three lists the previous plan's)"
        )
        print(f"plans neither: {not_clean}/{args.runs}")
        print(
            f"CHECK every plan completed or failed with the previous lists kept: {'PASS' if not not_clean else 'FAIL'}"
        )
        for name, value in sorted(outcomes.items()):
            print(f"  {name}: {value}")
        if times:
            times.sort()
            p90 = times[min(len(times) - 1, int(0.9 * len(times)))]
            print(f"completed plan upload time: median {statistics.median(times):.1f} s, p90 {p90:.1f} s")
        print(f"proxy: {proxy.counts}")
        if companion is not None and companion.app is not None:
            print(f"relay: {companion.app.core.relay.counts}")
            print(f"restore: {companion.app.core.restore.counts}")
    return 1 if not_clean else 0


def _settle(app: Companion, timeout_s: float) -> None:
    """Wait until the companion has no restore pending or running and no relayed upload (read across threads)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        core = app.core
        if not core.restore.holds_sync and not core.relay.busy:
            return
        time.sleep(0.1)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--client", choices=("pymavlink", "mavsdk"), default="pymavlink")
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--loss", type=float, default=0.3)
    parser.add_argument("--delay", type=float, default=0.2)
    parser.add_argument("--jitter", type=float, default=0.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--mavsdk-timeout", type=float, default=None, help="Mavsdk::set_timeout_s (default 0.5 s)")
    parser.add_argument("--direct", action="store_true", help="no companion: the proxy in front of the simulator")
    parser.add_argument("--param", action="append", default=[], help="a companion parameter NAME=VALUE")
    parser.add_argument("--fresh", action="store_true", help="no plan stored before the first upload")
    return bench(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
