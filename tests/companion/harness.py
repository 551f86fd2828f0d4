"""Run the companion in-process (its real links over loopback UDP) against the scripted peers."""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Mapping
from dataclasses import dataclass
from pathlib import Path

from companion.app import Companion, CompanionConfig, run
from companion.mqtt import MqttConfig
from companion.paramserver import COMPONENT_SPECS
from companion.state import LocalFrame
from params import ParamValues
from tests.companion.peers import GroundStation, ScriptedAutopilot

HOME = (47.0, 8.0)
FRAME = LocalFrame(*HOME)


def geo(north_m: float, east_m: float) -> tuple[float, float]:
    return FRAME.to_geodetic(north_m, east_m)


@dataclass
class Rig:
    fc: ScriptedAutopilot
    gcs: GroundStation
    app: Companion
    stop: asyncio.Event
    task: asyncio.Task[None]


@contextlib.asynccontextmanager
async def companion_rig(
    state_dir: Path,
    params: Mapping[str, float] | None = None,
    *,
    fc: ScriptedAutopilot | None = None,
    params_path: Path | None = None,
    tlog: Path | None = None,
    mqtt: tuple[MqttConfig, ...] = (),
    signing_key: bytes | None = None,
) -> AsyncIterator[Rig]:
    fc = fc or ScriptedAutopilot()
    gcs = GroundStation()
    fc_port = await fc.start()
    gcs_port = await gcs.open()
    # These loopback tests read the DO_SET_SERVO commands (profile 0, accepted without an FC-side stop)
    # unless a test picks another profile; the default profile (RC override) is flown by nsb-run's tests.
    values = ParamValues(COMPONENT_SPECS, {"OUT_PROFILE": 0, "OUT_NOSTOP_OK": 1} | dict(params or {}))
    config = CompanionConfig(
        fc=f"udpout:127.0.0.1:{fc_port}",
        gcs=(f"udpout:127.0.0.1:{gcs_port}",),
        values=values,
        state_dir=state_dir,
        params_path=params_path,
        tlog=tlog,
        mqtt=mqtt,
        signing_key=signing_key,
    )
    stop = asyncio.Event()
    ready: asyncio.Future[Companion] = asyncio.get_running_loop().create_future()
    task = asyncio.create_task(run(config, ready=ready.set_result, stop=stop))
    app = await asyncio.wait_for(ready, 5)
    rig = Rig(fc, gcs, app, stop, task)
    try:
        yield rig
    finally:
        stop.set()
        try:
            await asyncio.wait_for(task, 5)
        finally:
            await fc.stop()
            gcs.close()


async def wait_synced(rig: Rig, timeout: float = 5.0) -> None:  # noqa: ASYNC109
    await rig.gcs.wait_for(lambda: any(t.startswith("Mission:") for t in rig.gcs.texts()), timeout)
