"""``nsb-run --suite DIR``: fly every scenario folder of a suite and judge each against its goals.

A suite is a directory of scenario folders, each holding ``world.toml``, ``mission.plan`` and
``expect.toml`` (written by ``scripts/make_suite.py`` for the shipped suite)::

    description = "..."        # optional
    wind_class = "calm"        # calm | echo_park | strong
    unreachable = [3]          # mission seqs (vehicle numbering) that cannot be reached: they must be skipped
    timeout_s = 900.0          # optional simulated-time limit (else nsb-run's --timeout-s)
    max_penetration_m = 0.8    # optional, instead of the wind class's limit
    max_path_ratio = 1.15      # optional goal on path_ratio

Goals on the report (issue 8), all on the simulator's truth track: ``report`` (the run left one),
``no_contact``, ``reachable_reached`` (every target not listed as unreachable), ``unreachable_skipped``,
``restore_reached``, ``zone_penetration`` (``max_zone_penetration_m`` at most the class's limit,
:data:`PENETRATION_LIMITS_M`) and ``path_ratio`` (only with ``max_path_ratio``). The runs go through the
campaign's machinery (one ``python -m mavlink_sim.runner`` process each, ``--jobs`` at once);
``OUT/suite.json`` holds every report, the expectations and the goals.
"""

from __future__ import annotations

import json
import math
import sys
import time
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from mavlink_sim.runner.campaign import format_worst, run_commands, run_options, worst_of
from mavlink_sim.runner.config import default_suite
from mavlink_sim.runner.progress import ProgressBar
from mavlink_sim.runner.scenario import ScenarioError, load_scenario

__all__ = [
    "EXPECT_FILE",
    "PENETRATION_LIMITS_M",
    "Expect",
    "SuiteError",
    "SuiteScenario",
    "default_suite",
    "discover",
    "format_suite_table",
    "judge",
    "load_expect",
    "parse_expect",
    "run_suite",
]

EXPECT_FILE = "expect.toml"
PENETRATION_LIMITS_M = {"calm": 0.5, "echo_park": 1.0, "strong": 1.5}
"""Deepest allowed entry into a safety zone by wind class, metres: calm water, Echo Park's 5 km/h wind with
11 km/h gusts, 2.5 m/s wind with 4.5 m/s gusts or a 0.3 m/s current."""


class SuiteError(ValueError):
    """A suite that cannot be flown; ``str`` is ``"<file>: <key>: <reason>"``."""


@dataclass(frozen=True, slots=True)
class Expect:
    """What the judge expects of one scenario.

    Attributes
    ----------
    wind_class
        ``calm``, ``echo_park`` or ``strong``.
    unreachable
        Mission sequence numbers that cannot be reached (they must be skipped).
    description
        One line for people.
    timeout_s
        Simulated-time limit for this scenario, or None for nsb-run's.
    max_penetration_m
        The deepest allowed zone entry, metres (the wind class's unless the file says otherwise).
    max_path_ratio
        Goal on ``path_ratio``, or None for no such goal.
    max_target_distance_m
        Goal on the truth's closest approach to every reached target (``target_min_distance_m``, e.g. the
        acceptance radius with RTK), or None.
    max_restore_error_m
        Goal on ``restore_error_m`` (the truth's distance from the restore point over the last 10 s),
        or None.
    """

    wind_class: str
    unreachable: tuple[int, ...] = ()
    description: str = ""
    timeout_s: float | None = None
    max_penetration_m: float = PENETRATION_LIMITS_M["calm"]
    max_path_ratio: float | None = None
    max_target_distance_m: float | None = None
    max_restore_error_m: float | None = None


@dataclass(frozen=True, slots=True)
class SuiteScenario:
    """One scenario folder of a suite."""

    name: str
    world: Path
    plan: Path
    expect: Expect
    targets: tuple[int, ...]


def _positive(name: str, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise SuiteError(f"{name}: {key}: expected a positive number, got {value!r}")
    return float(value)


def parse_expect(text: str, name: str = "<expect>") -> Expect:
    """Parse an ``expect.toml`` (see the module docstring).

    Raises
    ------
    SuiteError
        Bad TOML, a missing or unknown key, a wrong type, naming the file and the key.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SuiteError(f"{name}: (toml): {exc}") from None
    allowed = {
        "description",
        "wind_class",
        "unreachable",
        "timeout_s",
        "max_penetration_m",
        "max_path_ratio",
        "max_target_distance_m",
        "max_restore_error_m",
    }
    for key in data:
        if key not in allowed:
            raise SuiteError(f"{name}: {key}: unknown key (expected one of: {', '.join(sorted(allowed))})")
    wind = data.get("wind_class")
    if wind is None:
        raise SuiteError(f"{name}: wind_class: missing key")
    if wind not in PENETRATION_LIMITS_M:
        raise SuiteError(f"{name}: wind_class: {wind!r} is not one of {', '.join(PENETRATION_LIMITS_M)}")
    unreachable = data.get("unreachable", [])
    if not isinstance(unreachable, list) or not all(
        isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in unreachable
    ):
        raise SuiteError(f"{name}: unreachable: expected a list of mission sequence numbers, got {unreachable!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SuiteError(f"{name}: description: expected a string, got {description!r}")
    timeout = data.get("timeout_s")
    ratio = data.get("max_path_ratio")
    limit = data.get("max_penetration_m")
    near = data.get("max_target_distance_m")
    hold = data.get("max_restore_error_m")
    return Expect(
        wind_class=wind,
        unreachable=tuple(unreachable),
        description=description,
        timeout_s=None if timeout is None else _positive(name, "timeout_s", timeout),
        max_penetration_m=PENETRATION_LIMITS_M[wind] if limit is None else _positive(name, "max_penetration_m", limit),
        max_path_ratio=None if ratio is None else _positive(name, "max_path_ratio", ratio),
        max_target_distance_m=None if near is None else _positive(name, "max_target_distance_m", near),
        max_restore_error_m=None if hold is None else _positive(name, "max_restore_error_m", hold),
    )


def load_expect(path: Path) -> Expect:
    """Read an ``expect.toml``; :class:`SuiteError` naming the file on any problem."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SuiteError(f"{path}: file: not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SuiteError(f"{path}: file: cannot read: {exc}") from None
    return parse_expect(text, str(path))


def discover(suite_dir: Path) -> list[SuiteScenario]:
    """Every scenario folder of ``suite_dir`` (sorted by name), each checked with the project's loaders.

    Raises
    ------
    SuiteError
        No such directory, no scenario in it, a folder without one of its three files, a file that does not
        load, or an ``unreachable`` seq that is not one of the plan's targets.
    """
    if not suite_dir.is_dir():
        raise SuiteError(f"{suite_dir}: directory: not found")
    folders = sorted(p for p in suite_dir.iterdir() if p.is_dir() and (p / "world.toml").exists())
    if not folders:
        raise SuiteError(f"{suite_dir}: directory: no scenario folder (a folder with world.toml) in it")
    scenarios = []
    for folder in folders:
        for needed in ("mission.plan", EXPECT_FILE):
            if not (folder / needed).exists():
                raise SuiteError(f"{folder / needed}: file: not found")
        expect = load_expect(folder / EXPECT_FILE)
        try:
            scenario = load_scenario(folder / "world.toml", folder / "mission.plan")
        except ScenarioError as exc:
            raise SuiteError(str(exc)) from exc
        seqs = tuple(seq for seq, _, _ in scenario.targets)
        for seq in expect.unreachable:
            if seq not in seqs:
                raise SuiteError(f"{folder / EXPECT_FILE}: unreachable: seq {seq} is not a target (targets: {seqs})")
        scenarios.append(SuiteScenario(folder.name, folder / "world.toml", folder / "mission.plan", expect, seqs))
    return scenarios


def _seqs(report: Mapping[str, object], key: str) -> set[int]:
    value = report.get(key)
    return {s for s in value if isinstance(s, int)} if isinstance(value, list) else set()


def judge(report: Mapping[str, object] | None, scenario: SuiteScenario) -> dict[str, bool]:
    """The goals met by one run (see the module docstring); every goal False without a report."""
    expect = scenario.expect
    names = ["report", "no_contact", "reachable_reached", "unreachable_skipped", "restore_reached", "zone_penetration"]
    if expect.max_path_ratio is not None:
        names.append("path_ratio")
    if expect.max_target_distance_m is not None:
        names.append("target_distance")
    if expect.max_restore_error_m is not None:
        names.append("restore_error")
    if report is None:
        return dict.fromkeys(names, False)
    reached = _seqs(report, "visit_order")
    skipped = _seqs(report, "skipped_seqs")
    reachable = set(scenario.targets) - set(expect.unreachable)
    depth = report.get("max_zone_penetration_m")
    goals = {
        "report": True,
        "no_contact": report.get("collisions") == 0,
        "reachable_reached": reachable <= reached,
        "unreachable_skipped": set(expect.unreachable) <= skipped - reached,
        "restore_reached": report.get("restore_reached") is True,
        "zone_penetration": isinstance(depth, int | float) and depth <= expect.max_penetration_m,
    }
    if expect.max_path_ratio is not None:
        ratio = report.get("path_ratio")
        goals["path_ratio"] = isinstance(ratio, int | float) and ratio <= expect.max_path_ratio
    if expect.max_target_distance_m is not None:
        closest = report.get("target_min_distance_m")
        limit = expect.max_target_distance_m
        goals["target_distance"] = isinstance(closest, Mapping) and all(
            isinstance(closest.get(str(seq)), int | float) and closest[str(seq)] <= limit for seq in reached
        )
    if expect.max_restore_error_m is not None:
        error = report.get("restore_error_m")
        goals["restore_error"] = isinstance(error, int | float) and error <= expect.max_restore_error_m
    return goals


def _cell(value: object, digits: int = 2) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def format_suite_table(entries: Sequence[Mapping[str, object]]) -> str:
    """The suite as a fixed-width table, one line per scenario (``entries`` as in ``suite.json``)."""
    head = (
        f"{'scenario':<20} {'completed':<9} {'targets':>7} {'skipped':>7} {'coll':>4} "
        f"{'max penetration (zone)':<28} {'min clear':>9} {'path ratio':>10}  goal"
    )
    lines = [head, "-" * len(head)]
    for entry in entries:
        report = entry.get("report")
        r: Mapping[str, object] = report if isinstance(report, Mapping) else {}
        expect = entry.get("expect")
        limit = expect.get("max_penetration_m") if isinstance(expect, Mapping) else None
        depth = r.get("max_zone_penetration_m")
        zone = r.get("max_zone_penetration_zone")
        penetration = f"{_cell(depth)}/{_cell(limit, 1)}" + (f" ({zone})" if zone else "")
        goals = entry.get("goals")
        missed = [k for k, v in goals.items() if not v] if isinstance(goals, Mapping) else []
        verdict = "met" if entry.get("goal_met") else "NOT met: " + ", ".join(missed)
        targets = f"{_cell(r.get('targets_reached'))}/{_cell(r.get('targets_total'))}"
        lines.append(
            f"{entry.get('name')!s:<20} {_cell(r.get('completed')):<9} {targets:>7} "
            f"{_cell(r.get('targets_skipped')):>7} {_cell(r.get('collisions')):>4} {penetration:<28} "
            f"{_cell(r.get('min_obstacle_clearance_m')):>9} {_cell(r.get('path_ratio'), 3):>10}  {verdict}"
        )
    met = sum(1 for e in entries if e.get("goal_met"))
    lines.append(f"goals met: {met}/{len(entries)}  (max penetration: deepest / allowed, m; min clear: hull, m)")
    return "\n".join(lines)


def run_suite(
    *,
    suite_dir: Path,
    out_dir: Path,
    jobs: int | None,
    timeout_s: float | None,
    default_timeout_s: float,
    speedup: float | None,
    quiet: bool,
    lock_timeout_s: float | None = None,
    seed: int | None = None,
    plots: bool = True,
) -> int:
    """Fly every scenario of ``suite_dir``, write ``OUT/suite.json``, print the table; 0 if every goal is met.

    Parameters
    ----------
    suite_dir
        The suite.
    out_dir
        Each scenario's outputs go to ``OUT/suite/<name>/``, the summary to ``OUT/suite.json``.
    jobs
        Runs at once (default: the core count).
    timeout_s
        Simulated-time limit given on the command line: overrides every ``expect.toml``'s.
    default_timeout_s
        The limit for a scenario whose ``expect.toml`` has none.
    speedup, lock_timeout_s, seed
        As for a single run (``seed`` None: each world's own).
    quiet
        No progress bar and no table.
    plots
        Draw each run's figures.

    Raises
    ------
    SuiteError
        A suite that cannot be flown (see :func:`discover`), before anything is started.
    """
    scenarios = discover(suite_dir)
    base = out_dir / "suite"
    commands: list[tuple[list[str], Path]] = []
    for scenario in scenarios:
        run_dir = base / scenario.name
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "report.json").unlink(missing_ok=True)
        limit = timeout_s if timeout_s is not None else (scenario.expect.timeout_s or default_timeout_s)
        argv = [sys.executable, "-m", "mavlink_sim.runner", "--world", str(scenario.world)]
        argv += ["--plan", str(scenario.plan), "--quiet", "--out", str(run_dir)]
        if not plots:
            argv.append("--no-plots")
        commands.append(([*argv, *run_options(seed, limit, speedup, lock_timeout_s)], run_dir))
    progress = ProgressBar(sys.stderr, enabled=not quiet)
    wall0 = time.monotonic()
    results = run_commands(commands, jobs, progress)
    progress.close()
    entries: list[dict[str, object]] = []
    for scenario, (argv, run_dir), (status, report) in zip(scenarios, commands, results, strict=True):
        goals = judge(report, scenario)
        entries.append(
            {
                "name": scenario.name,
                "dir": str(run_dir),
                "world": str(scenario.world),
                "plan": str(scenario.plan),
                "exit_status": status,
                "timeout_s": float(argv[argv.index("--timeout-s") + 1]),
                "expect": asdict(scenario.expect),
                "goals": goals,
                "goal_met": all(goals.values()),
                "report": report,
            }
        )
    reports = [e["report"] if isinstance(e["report"], dict) else {} for e in entries]
    summary = {
        "scenarios": len(entries),
        "goal_met": sum(1 for e in entries if e["goal_met"]),
        "worst": worst_of(reports, [str(e["name"]) for e in entries]),
        "wall_time_s": round(time.monotonic() - wall0, 1),
    }
    document = {"suite": str(suite_dir), "summary": summary, "scenarios": entries}
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "suite.json").write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    if not quiet:
        print(format_suite_table(entries), file=sys.stderr)
        print(format_worst(summary["worst"]), file=sys.stderr)
        print(f"suite: {out_dir / 'suite.json'}", file=sys.stderr)
    return 0 if summary["goal_met"] == len(entries) else 1
