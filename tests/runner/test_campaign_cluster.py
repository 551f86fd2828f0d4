"""Issue 11 item 6: ``nsb-run --campaign N --scheduler ADDRESS`` runs the seeds on a Dask cluster.

A local Dask cluster (two worker processes, one thread each) started here; two seeds of the small
scenario through it and the same two seeds as local processes give the same summary (lockstep runs are
repeatable, issue 11 item 7), bar the wall-clock figures; campaign.json has the same shape either way.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mavlink_sim.runner.__main__ import main

distributed = pytest.importorskip("distributed")
pytestmark = pytest.mark.serial  # a cluster of its own: not beside another worker's runs

DATA = Path(__file__).parent / "data" / "small"
WALL_CLOCK = {"wall_time_s", "realtime_factor"}


def _campaign(out: Path, *extra: str) -> dict[str, object]:
    argv = ["--campaign", "2", "--seed", "7", "--world", str(DATA / "world.toml"), "--plan", str(DATA / "mission.plan")]
    status = main([*argv, "--out", str(out), "--quiet", "--timeout-s", "400", "--wall-timeout-s", "100", *extra])
    assert status == 0
    document = json.loads((out / "campaign" / "campaign.json").read_text())
    assert isinstance(document, dict)
    return document


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_campaign_on_a_local_dask_cluster_matches_the_local_one(tmp_path: Path) -> None:
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
    ) as cluster:
        remote = _campaign(tmp_path / "cluster", "--scheduler", cluster.scheduler_address)
    local = _campaign(tmp_path / "local", "--jobs", "2")
    assert set(remote) == set(local)
    assert remote["scheduler"] is not None
    assert local["scheduler"] is None
    summaries = [dict(d["summary"]) for d in (remote, local)]  # type: ignore[call-overload]
    for summary in summaries:
        assert summary["completed"] == 2
        for key in ("wall_time_s", "jobs"):
            summary.pop(key)
        summary["fields"] = {k: v for k, v in summary["fields"].items() if k not in WALL_CLOCK}
    assert summaries[0] == summaries[1]
    for run in remote["runs"]:  # type: ignore[attr-defined]
        assert (Path(run["dir"]) / "report.json").exists()
        assert "ran on" in (Path(run["dir"]) / "runner.out").read_text()


def test_unreachable_scheduler_exits_2_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["--campaign", "1", "--world", str(DATA / "world.toml"), "--plan", str(DATA / "mission.plan")]
    status = main([*argv, "--out", str(tmp_path), "--quiet", "--scheduler", "tcp://127.0.0.1:9"])
    assert status == 2
    assert "--scheduler tcp://127.0.0.1:9" in capsys.readouterr().err
