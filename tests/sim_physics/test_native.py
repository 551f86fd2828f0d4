"""The mypyc build of the simulator's float modules is the same code: same numbers, and only while fresh.

``scripts/build_native.py`` compiles the modules of ``pyproject.toml``'s ``[tool.nsb-native]`` into
``build/native/``; ``scripts/nsb_native.py`` loads them in place of the sources only while every source
matches the build. Here:

* a simulated run (physics, sensors, actuators, wind: the Echo Park world, 60 s with a steady RC override
  and the companion's stream rates) gives the very same floats, to the last bit, in a process that uses the
  build and in one with ``NSB_NATIVE=0``; with ``NSB_NATIVE_EXPECTED=1`` (``scripts/test`` sets it when the
  build succeeded) the first process must actually have loaded every compiled module, so that the
  comparison is between compiled and interpreted code and not between two copies of the source;
* the finder declines a build whose source changed, and a module imported from another checkout.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[2]

_CHILD = """
import json, sys
sys.path.insert(0, "scripts")
import bench_sim
from mavlink_sim.app import SimConfig, Simulation, default_world_path
sim, channel, override = bench_sim._in_process()
rows = []
for frame in range(1, 601):
    sim.advance_to(frame * 0.1)
    sim.router.flush()
    sim.router.on_data(channel, override)
    sim.autopilot.settle_outputs()
    t = sim.boat.truth
    e = sim.sensors.fused(t)
    g = sim.sensors.gps(t)
    rows.append([t.north_m, t.east_m, t.heading_rad, t.u_m_s, t.v_m_s, t.r_rad_s, t.wind_speed_m_s,
                 t.thrust_left_n, t.rudder_rad, e.north_m, e.east_m, e.heading_rad, e.velocity_north_m_s,
                 g.north_m, g.east_m, g.speed_m_s, sim.sensors.compass(t), sim.sensors.gyro(t)])
try:
    import nsb_native
    status = nsb_native.status()
except ImportError:
    status = "off: no .pth"
import mavlink_sim.dynamics, mavlink_sim.sensors, mavlink_sim.actuators, mavlink_sim.environment
files = [m.__file__ for m in (mavlink_sim.dynamics, mavlink_sim.sensors, mavlink_sim.actuators,
                              mavlink_sim.environment)]
print(json.dumps({"rows": [[x.hex() for x in row] for row in rows], "status": status, "files": files}))
"""


def _run(native: bool) -> dict[str, object]:
    env = dict(os.environ)
    env["NSB_NATIVE"] = "1" if native else "0"
    done = subprocess.run(
        [sys.executable, "-c", _CHILD], cwd=ROOT, env=env, capture_output=True, text=True, check=True, timeout=120
    )
    result: dict[str, object] = json.loads(done.stdout.splitlines()[-1])
    return result


def test_the_compiled_modules_give_the_same_floats_as_the_source() -> None:
    compiled = _run(native=True)
    source = _run(native=False)
    assert all(str(f).endswith(".py") for f in source["files"]), source["files"]  # type: ignore[attr-defined]
    if os.environ.get("NSB_NATIVE_EXPECTED") == "1":
        assert str(compiled["status"]).startswith("on"), compiled["status"]
        assert not any(str(f).endswith(".py") for f in compiled["files"]), compiled["files"]  # type: ignore[attr-defined]
    assert compiled["rows"] == source["rows"]


def test_every_listed_module_is_one_the_test_above_runs() -> None:
    listed = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["nsb-native"]["modules"]
    assert sorted(listed) == sorted(
        f"mavlink_sim/{name}.py" for name in ("dynamics", "sensors", "actuators", "environment")
    )


def _finder_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("nsb_native_under_test", ROOT / "scripts" / "nsb_native.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _manifest(source_root: Path, source: str) -> dict[str, object]:
    digest = hashlib.sha256((source_root / source).read_bytes()).hexdigest()
    return {
        "source_root": str(source_root),
        "modules": {"pkg_x.mod": {"source": source, "sha256": digest, "extension": "ext/pkg_x/mod.so"}},
    }


def test_the_finder_declines_a_build_whose_source_changed(tmp_path: Path) -> None:
    native = _finder_module()
    (tmp_path / "pkg_x").mkdir()
    (tmp_path / "pkg_x" / "mod.py").write_text("X = 1\n")
    (tmp_path / "ext" / "pkg_x").mkdir(parents=True)
    (tmp_path / "ext" / "pkg_x" / "mod.so").write_bytes(b"")  # never loaded here: find_spec only
    finder = native.NativeFinder(tmp_path, _manifest(tmp_path, "pkg_x/mod.py"))
    spec = finder.find_spec("pkg_x.mod", [str(tmp_path / "pkg_x")])
    assert spec is not None
    assert spec.origin == str(tmp_path / "ext" / "pkg_x" / "mod.so")
    assert finder.find_spec("pkg_x.other", [str(tmp_path / "pkg_x")]) is None  # not in the build

    (tmp_path / "pkg_x" / "mod.py").write_text("X = 2\n")  # edited after the build
    stale = native.NativeFinder(tmp_path, _manifest(tmp_path, "pkg_x/mod.py"))
    (tmp_path / "pkg_x" / "mod.py").write_text("X = 3\n")
    assert not stale.fresh()
    assert stale.find_spec("pkg_x.mod", [str(tmp_path / "pkg_x")]) is None


def test_the_finder_declines_a_module_imported_from_another_checkout(tmp_path: Path) -> None:
    native = _finder_module()
    for checkout in ("main", "worktree"):
        (tmp_path / checkout / "pkg_x").mkdir(parents=True)
        (tmp_path / checkout / "pkg_x" / "mod.py").write_text("X = 1\n")  # the same text, another file
    (tmp_path / "main" / "ext" / "pkg_x").mkdir(parents=True)
    (tmp_path / "main" / "ext" / "pkg_x" / "mod.so").write_bytes(b"")
    finder = native.NativeFinder(tmp_path / "main", _manifest(tmp_path / "main", "pkg_x/mod.py"))
    assert finder.find_spec("pkg_x.mod", [str(tmp_path / "worktree" / "pkg_x")]) is None
    assert finder.find_spec("pkg_x.mod", [str(tmp_path / "main" / "pkg_x")]) is not None


def test_no_usable_manifest_means_pure_python(tmp_path: Path) -> None:
    native = _finder_module()
    before = list(sys.meta_path)
    (tmp_path / "manifest.json").write_text("{not json")
    native.install(tmp_path)
    assert native.status().startswith("off: no usable build")
    assert sys.meta_path == before
