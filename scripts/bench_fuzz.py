"""The long fuzz run: N fuzzed frames into each endpoint of the companion and the simulator, while the boat drives.

    .venv/bin/python scripts/bench_fuzz.py --frames 1000000            # every endpoint, one process each
    .venv/bin/python scripts/bench_fuzz.py --frames 100000 --endpoint sim --seed 7

The frames and the endpoints are those of the CI fuzz test (``tests/fuzzing.py``): the companion's FC side, its
ground-station side and the simulator's own port, each through that side's framer, in the in-memory pairing of
the companion's core with the simulator's autopilot (``tests/companion/pairing.py``) on the small scenario. The
boat flies between bursts of 200 frames; every 20 000 frames the FC is restarted with the operator's plan and the
mission started again, so that most frames arrive while it drives (the fuzzer itself disarms it, changes modes
and replaces plans, as an attacker on an unsigned link could). At the end the FC is restarted once more and the
mission must be flown to its end.

Reported per endpoint: frames, wall time, crashes (an exception out of either side: the frame is written to the
corpus, ``tests/data/fuzz_corpus/<endpoint>-<hash>.bin``, replayed by ``tests/companion/test_fuzz_corpus.py``),
faults caught by the core's supervisor, NaN in an actuator command, resident memory at start/peak/end, and
whether the mission then completed. Exit 1 if anything failed.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import random
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.core import Drive
from mavlink_sim.missions import MISSION
from tests import fuzzing
from tests.companion.pairing import AUTO, Pair

BURST = 200
RESTART_EVERY = 20_000


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


def _restart(pair: Pair) -> bool:
    """The FC restarts with the operator's plan and the mission is started again; whether it armed."""
    pair.reboot_fc()
    pair.run(3.0)
    try:
        pair.start(AUTO)
    except AssertionError:
        return False
    return True


def _resume(pair: Pair) -> None:
    """The operator takes the boat back after the fuzzer stopped it (mode changed, disarmed): AUTO and arm."""
    pair.set_mode(AUTO)
    pair.gcs_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)


def _nan_commands(pair: Pair) -> int:
    return sum(fuzzing.insane(c) for c in fuzzing.own_commands(pair.fc_received))


def run_endpoint(endpoint: str, frames: int, seed: int, corpus: Path) -> dict[str, Any]:
    rng = random.Random(f"{seed}-{endpoint}")
    pair = Pair()
    pair.start(AUTO)
    pair.run(3.0)
    stations = fuzzing.stations()
    started = time.perf_counter()
    rss_start = rss_peak = _rss_mb()
    sent = crashes = nan_commands = failed_restarts = driving_bursts = bursts = resumes = 0
    while sent < frames:
        mav = stations[1] if endpoint == "companion-fc" else stations[2 if rng.random() < 0.1 else 0]
        data = fuzzing.frame(rng, mav)
        if data is None:
            continue
        sent += 1
        crash = fuzzing.fire(pair, endpoint, data)
        if crash is not None:
            crashes += 1
            corpus.mkdir(parents=True, exist_ok=True)
            name = f"{endpoint}-{hashlib.sha1(data).hexdigest()[:12]}"
            (corpus / f"{name}.bin").write_bytes(data)
            print(f"CRASH {name}\n{crash}", file=sys.stderr)
        if sent % BURST == 0:
            bursts += 1
            if pair.core.state is not Drive.DRIVING:
                resumes += 1
                if pair.core.controller.has_mission and len(pair.autopilot.missions.items(MISSION)) > 1:
                    _resume(pair)
                else:  # the fuzzer cleared or replaced the plan: the FC restarts with the operator's
                    failed_restarts += not _restart(pair)
            pair.run(0.3)
            driving_bursts += pair.core.state is Drive.DRIVING
            nan_commands += _nan_commands(pair)
            pair.forget_received()
        if sent % RESTART_EVERY == 0:
            failed_restarts += not _restart(pair)
            rss_peak = max(rss_peak, _rss_mb())
    fuzz_s = time.perf_counter() - started
    rss_end = _rss_mb()
    completed = _restart(pair) and pair.run(
        900.0, until=lambda: "Restore reached" in pair.texts() or pair.boat.contact is not None
    )
    return {
        "endpoint": endpoint,
        "frames": sent,
        "fuzz_wall_s": round(fuzz_s, 1),
        "frames_per_s": round(sent / fuzz_s),
        "crashes": crashes,
        "faults": dict(pair.core.faults),
        "nan_actuator_commands": nan_commands,
        "driving_share": round(driving_bursts / max(bursts, 1), 3),
        "failed_restarts": failed_restarts,
        "resumes": resumes,
        "rss_mb": [round(rss_start, 1), round(max(rss_peak, rss_end), 1), round(rss_end, 1)],
        "mission_completed_after": bool(completed and pair.boat.contact is None),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=1_000_000, help="frames per endpoint (default 10^6)")
    parser.add_argument("--endpoint", choices=fuzzing.ENDPOINTS, action="append", help="default: every one")
    parser.add_argument("--seed", type=int, default=2009)
    parser.add_argument("--jobs", type=int, default=2, help="endpoints fuzzed at once (processes)")
    parser.add_argument("--corpus", type=Path, default=fuzzing.CORPUS, help="where crash frames are written")
    parser.add_argument("--json", type=Path, help="write the results here too")
    args = parser.parse_args()
    endpoints = args.endpoint or list(fuzzing.ENDPOINTS)
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        results = list(
            pool.map(
                run_endpoint,
                endpoints,
                [args.frames] * len(endpoints),
                [args.seed] * len(endpoints),
                [args.corpus] * len(endpoints),
            )
        )
    print(
        "| endpoint | frames | wall s | frames/s | crashes | faults | NaN commands | driving | RSS MB start/peak/end "
        "| mission after |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        print(
            f"| {r['endpoint']} | {r['frames']} | {r['fuzz_wall_s']} | {r['frames_per_s']} | {r['crashes']} "
            f"| {sum(r['faults'].values())} | {r['nan_actuator_commands']} | {r['driving_share']:.0%} "
            f"| {'/'.join(str(v) for v in r['rss_mb'])} | {'completed' if r['mission_completed_after'] else 'NO'} |"
        )
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    ok = all(
        r["crashes"] == 0 and not r["faults"] and r["nan_actuator_commands"] == 0 and r["mission_completed_after"]
        for r in results
    )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
