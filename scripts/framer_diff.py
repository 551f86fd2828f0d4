"""Both framers against pymavlink's parser on random traffic: the full run of the differential test.

Usage: .venv/bin/python scripts/framer_diff.py [--frames 1000000] [--chunk 50000] [--seed 1]

Generates ``--frames`` frames (whole and broken, see ``tests/framer_streams.py``) in runs of ``--chunk``
frames with seeds ``seed``, ``seed + 1``, ...; computes pymavlink's answer for each run once, as
datagrams and as a stream re-split at random points; feeds the same bytes to the companion's
``codec.Decoder`` and to the simulator's ``Parser`` in both modes and compares every frame (bytes,
ids, targets; the simulator's also the message type). Prints what was generated, the frames compared,
the mismatches (the first few in full), how many whole frames the framers' rule and plain pymavlink
find, and the wall time of each part. Exit status 1 on any mismatch.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from tests import framer_streams as fs
from tests.companion.test_framer import CompanionFramer
from tests.sim.test_framer import SimFramer


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1_000_000)
    parser.add_argument("--chunk", type=int, default=50_000)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    framers = {"companion": CompanionFramer(), "simulator": SimFramer()}
    kinds: Counter[str] = Counter()
    compared: Counter[str] = Counter()
    seconds: Counter[str] = Counter()
    found: dict[str, list[int]] = {}
    mismatches: list[str] = []
    datagrams = size = generated = 0
    started = time.perf_counter()
    seed = args.seed
    while generated < args.frames:
        frames = min(args.chunk, args.frames - generated)
        t0 = time.perf_counter()
        data = fs.case(seed, frames)
        seconds["traffic + pymavlink reference"] += time.perf_counter() - t0
        run = data.traffic
        kinds.update(run.counts)
        generated += run.frames
        datagrams += len(run.datagrams)
        size += len(run.stream)
        for name, framer in framers.items():
            for outcome in fs.compare(framer, data):
                key = f"{name}, {outcome.mode}"
                compared[key] += outcome.frames_out
                seconds[key] += outcome.seconds
                mismatches += [f"seed {seed}, {key}: {m}" for m in outcome.mismatches]
        t0 = time.perf_counter()
        for key, (hits, whole) in fs.recovered(data).items():
            total = found.setdefault(key, [0, 0])
            total[0] += hits
            total[1] += whole
        seconds["ground truth (plain pymavlink)"] += time.perf_counter() - t0
        print(f"  seed {seed}: {run.frames} frames, {len(mismatches)} mismatches so far", flush=True)
        seed += 1
    wall = time.perf_counter() - started
    print(f"generated: {generated} frames in {datagrams} datagrams, {size} bytes (seeds {args.seed}..{seed - 1})")
    print("  pieces: " + ", ".join(f"{k} {n}" for k, n in sorted(kinds.items())))
    for key, n in compared.items():
        print(f"compared: {key}: {n} frames out, {seconds[key]:.1f} s")
    for key, (hits, whole) in found.items():
        print(f"whole frames found: {key}: {hits} of {whole} ({100.0 * hits / whole:.2f} %)")
    for key in ("traffic + pymavlink reference", "ground truth (plain pymavlink)"):
        print(f"time: {key}: {seconds[key]:.1f} s")
    print(f"mismatches: {len(mismatches)}")
    for line in mismatches[:10]:
        print("  " + line[:400])
    print(f"wall time: {wall:.1f} s")
    return 1 if mismatches else 0


if __name__ == "__main__":
    sys.exit(main())
