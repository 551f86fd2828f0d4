"""``nsb-run --campaign N --scheduler ADDRESS``: the campaign's runs on a Dask distributed cluster.

Dask distributed is an optional extra (``pip install 'nsb-boat[cluster]'``); it is imported only here, and
only when a scheduler is given. Each seed is one task, :func:`fly_remote`: on whichever worker runs it, the
world and plan files are written to a temporary folder (so the workers need the project installed, not
the campaign's files), ``python -m mavlink_sim.runner --quiet --no-plots`` flies the seed there exactly as a
local campaign run does (its simulator, companion and MAVSDK on that machine's loopback), and the task returns
the exit status, the report and the tail of the run's output. The temporary folder (track, tlog, logs) is
removed; the client writes each report where a local campaign would (``OUT/campaign/seed_S/``) and
aggregates them in the same code (:func:`mavlink_sim.runner.campaign.run_campaign`).

One run takes a bit more than one core (simulator, companion, ground station), so a worker should have one
thread per core: ``dask worker tcp://HOST:8786 --nworkers N --nthreads 1``. ``jobs`` (``--jobs``) limits the
runs in flight on the whole cluster; by default every seed is submitted and the workers' threads set the pace.
"""

from __future__ import annotations

import importlib
import socket
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavlink_sim.runner.progress import ProgressBar

__all__ = ["ClusterError", "RemoteRun", "fly_remote", "run_on_cluster"]

_CONNECT_TIMEOUT_S = 5.0
_TAIL_CHARS = 4000


class ClusterError(RuntimeError):
    """No cluster to run on: Dask distributed missing, or the scheduler cannot be reached."""


@dataclass(frozen=True)
class RemoteRun:
    """What one task sends back: exit status, report (None if the run left none), output tail, worker host."""

    status: int
    report: dict[str, Any] | None
    output: str
    host: str


def fly_remote(world_name: str, world_text: str, plan_name: str, plan_text: str, options: Sequence[str]) -> RemoteRun:
    """Fly one run from the files' contents, in a temporary folder of this machine (the Dask task).

    Parameters
    ----------
    world_name
        The world file's name with its folder (``echo_park/world.toml``): the scenario is named after it.
    world_text, plan_text
        The files' contents.
    plan_name
        The plan file's name.
    options
        ``nsb-run`` options after ``--world``, ``--plan`` and ``--out`` (seed, time-outs, clock).
    """
    import json  # noqa: PLC0415 - a task: keep the unpickled function's module light

    with tempfile.TemporaryDirectory(prefix="nsb-campaign-") as tmp:
        world = Path(tmp) / "scenario" / world_name
        world.parent.mkdir(parents=True)
        world.write_text(world_text, encoding="utf-8")
        plan = Path(tmp) / "scenario" / plan_name
        plan.write_text(plan_text, encoding="utf-8")
        out = Path(tmp) / "out"
        argv = [sys.executable, "-m", "mavlink_sim.runner", "--world", str(world), "--plan", str(plan)]
        argv += ["--out", str(out), "--quiet", "--no-plots", *options]
        done = subprocess.run(argv, stdin=subprocess.DEVNULL, capture_output=True, text=True, check=False)
        report: dict[str, Any] | None = None
        try:
            loaded = json.loads((out / "report.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            loaded = None
        if isinstance(loaded, dict):
            report = loaded
        output = (done.stdout + done.stderr)[-_TAIL_CHARS:]
    return RemoteRun(done.returncode, report, output, socket.gethostname())


def run_on_cluster(
    *,
    scheduler: str,
    world_path: Path,
    plan_path: Path,
    options: Sequence[Sequence[str]],
    jobs: int | None,
    progress: ProgressBar,
) -> tuple[list[RemoteRun], int]:
    """Run one :func:`fly_remote` task per entry of ``options`` on the cluster at ``scheduler``.

    Returns
    -------
    The results in the order of ``options``, and the number of worker threads the cluster had.

    Raises
    ------
    ClusterError
        Dask distributed is not installed, or the scheduler cannot be reached.
    """
    try:
        # The optional extra, imported only when asked for (and untyped to mypy either way).
        distributed: Any = importlib.import_module("distributed")
    except ImportError:
        raise ClusterError(
            "--scheduler needs Dask distributed, the optional extra: pip install 'nsb-boat[cluster]'"
        ) from None
    world_name = f"{world_path.parent.name}/{world_path.name}" if world_path.parent.name else world_path.name
    try:
        world_text = world_path.read_text(encoding="utf-8")
        plan_text = plan_path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ClusterError(f"cannot read the scenario: {exc}") from exc
    try:
        client = distributed.Client(scheduler, timeout=_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ClusterError(f"--scheduler {scheduler}: cannot reach the Dask scheduler: {exc}") from None
    with client:
        threads = sum(client.nthreads().values())
        total = len(options)
        limit = total if jobs is None else max(1, jobs)
        results: dict[int, RemoteRun] = {}
        index_of: dict[object, int] = {}

        def submit() -> object:
            index = len(index_of)
            future = client.submit(
                fly_remote, world_name, world_text, plan_path.name, plan_text, list(options[index]), pure=False
            )
            index_of[future.key] = index
            return future

        in_flight = distributed.as_completed([submit() for _ in range(min(limit, total))])
        progress.update(0, total, None, None, label="runs")
        for future in in_flight:
            error = future.exception()
            if error is None:
                results[index_of[future.key]] = future.result()
            else:  # the task itself failed (a worker lost, the project missing there): no report
                results[index_of[future.key]] = RemoteRun(-1, None, f"{type(error).__name__}: {error}", "?")
            progress.update(len(results), total, None, None, label="runs")
            if len(index_of) < total:
                in_flight.add(submit())
    return [results[i] for i in range(total)], threads
