"""world.toml ``[sensors]`` noise: GPS profiles, overrides, their errors, and what the readings then look like."""

from __future__ import annotations

import math
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from mavlink_sim.app import SimConfig, Simulation
from mavlink_sim.boat import Boat, Truth
from mavlink_sim.sensors import NoiseFigures, Sensors
from mavlink_sim.world import GPS_PROFILES, SENSOR_KEYS, SensorRates, World, WorldError, load_world
from params.vessels import vessel

HEAD = """
[origin]
lat = 34.0
lon = -118.0

[vessel]
profile = "qboat_i"
start = { north = 0.0, east = 0.0, heading_deg = 90.0 }

[wind]
mean_speed = 1.39
gust_speed = 3.06
from_deg = 240.0

[run]
seed = 7
"""

DEG = math.pi / 180.0


def world_with(tmp_path: Path, sensors: str | None) -> World:
    text = HEAD if sensors is None else HEAD + "\n[sensors]\n" + sensors + "\n"
    path = tmp_path / "world.toml"
    path.write_text(text, encoding="utf-8")
    return load_world(path)


# ------------------------------------------------------------------------------------------- profiles


def test_no_sensors_table_is_the_standard_profile(tmp_path):
    world = world_with(tmp_path, None)
    assert world.gps_profile == "standard"
    assert world.sensor_noise == NoiseFigures() == GPS_PROFILES["standard"]
    assert world.sensors == SensorRates()


def test_standard_profile_is_vessel_md(tmp_path):
    n = world_with(tmp_path, 'gps = "standard"').sensor_noise
    assert n == NoiseFigures()
    assert (n.gps_slow_sigma_m, n.gps_white_sigma_m, n.gps_velocity_sigma_m_s) == (1.6, 0.4, 0.07)
    assert 60.0 <= n.gps_slow_tau_s <= 120.0
    assert n.gps_fix_type == 3
    assert n.compass_white_sigma_rad == 0.5 * DEG
    assert n.compass_bias_rad == 1.0 * DEG
    assert n.compass_deviation_rad == 1.5 * DEG
    assert n.gyro_density_rad_s_sqrt_hz == 0.05 * DEG


def test_rtk_profile_is_centimetre_level_and_keeps_the_rates(tmp_path):
    world = world_with(tmp_path, 'gps = "rtk"\ngps_rate_hz = 5')
    n = world.sensor_noise
    assert world.gps_profile == "rtk"
    assert (n.gps_slow_sigma_m, n.gps_slow_tau_s, n.gps_white_sigma_m) == (0.02, 60.0, 0.01)
    assert n.gps_velocity_sigma_m_s * math.sqrt(2.0) == pytest.approx(0.02, abs=0.001)
    assert n.gps_fix_type == 6  # GPS_FIX_TYPE_RTK_FIXED
    assert n.compass_white_sigma_rad == NoiseFigures().compass_white_sigma_rad  # compass and gyro as standard
    assert world.sensors == SensorRates(gps_hz=5.0)  # the other rates keep their defaults


# ------------------------------------------------------------------------------------------- overrides


def test_explicit_keys_override_the_profile(tmp_path):
    text = 'gps = "rtk"\ngps_white_noise_m = 0.05\ncompass_bias_deg = 2\ngyro_bias_deg_s = 0'
    n = world_with(tmp_path, text).sensor_noise
    assert n.gps_white_sigma_m == 0.05
    assert n.gps_slow_sigma_m == 0.02  # the rest from the profile
    assert n.compass_bias_rad == pytest.approx(2.0 * DEG)
    assert n.gyro_bias_sigma_rad_s == 0.0


def test_every_key_sets_its_figure_in_si_units(tmp_path):
    lines = [f"{key} = {i + 1.5}" for i, key in enumerate(SENSOR_KEYS)]
    n = world_with(tmp_path, "\n".join(lines)).sensor_noise
    for i, (field, factor, _) in enumerate(SENSOR_KEYS.values()):
        assert getattr(n, field) == pytest.approx((i + 1.5) * factor), field
    assert {f for f, _, _ in SENSOR_KEYS.values()} <= {f.name for f in fields(NoiseFigures)}


def test_overrides_equal_to_the_defaults_give_the_same_figures_bit_for_bit(tmp_path):
    text = "gps_slow_error_m = 1.6\ngps_slow_tau_s = 90\ncompass_noise_deg = 0.5\ngyro_noise_density_deg_s_rthz = 0.05"
    assert world_with(tmp_path, text).sensor_noise == NoiseFigures()


BAD = [
    ("gps_white_noise = 0.1", "sensors.gps_white_noise", "unknown key"),
    ('gps = "dgps"', "sensors.gps", "unknown GPS profile 'dgps' (known: rtk, standard)"),
    ('gps = "RTK"', "sensors.gps", "unknown GPS profile"),
    ("gps = 1", "sensors.gps", "expected a non-empty string"),
    ("gps = true", "sensors.gps", "expected a non-empty string"),
    ('gps_slow_error_m = "1.6"', "sensors.gps_slow_error_m", "expected a number, got str"),
    ("compass_noise_deg = true", "sensors.compass_noise_deg", "expected a number, got bool"),
    ("gyro_bias_deg_s = [0.3]", "sensors.gyro_bias_deg_s", "expected a number, got list"),
    ("gps_white_noise_m = nan", "sensors.gps_white_noise_m", "expected a finite number"),
    ("gps_slow_error_m = inf", "sensors.gps_slow_error_m", "expected a finite number"),
    ("gps_slow_tau_s = -inf", "sensors.gps_slow_tau_s", "expected a finite number"),
    ("gps_velocity_noise_m_s = -0.1", "sensors.gps_velocity_noise_m_s", "below the minimum 0"),
    ("compass_deviation_deg = -1.5", "sensors.compass_deviation_deg", "below the minimum 0"),
    ("gyro_noise_density_deg_s_rthz = -0.05", "sensors.gyro_noise_density_deg_s_rthz", "below the minimum 0"),
    ("gps_slow_tau_s = 0", "sensors.gps_slow_tau_s", "must be positive"),
    ("gps_slow_tau_s = -60", "sensors.gps_slow_tau_s", "must be positive"),
    ("gps_slow_smoothing_s = 0.0", "sensors.gps_slow_smoothing_s", "must be positive"),
    ("fused_heading_tau_s = 0", "sensors.fused_heading_tau_s", "must be positive"),
    ("gyro_rate_hz = false", "sensors.gyro_rate_hz", "expected a number, got bool"),
]


@pytest.mark.parametrize(("line", "key", "reason"), BAD, ids=[b[0] for b in BAD])
def test_sensor_errors_name_file_key_and_reason(tmp_path, line, key, reason):
    with pytest.raises(WorldError) as info:
        world_with(tmp_path, line)
    message = str(info.value)
    assert message.startswith(f"{tmp_path / 'world.toml'}: {key}: "), message
    assert reason in message
    assert info.value.key == key


# ------------------------------------------------------------------------------------------- readings


def test_the_simulator_reads_the_world_figures(tmp_path):
    world = world_with(tmp_path, 'gps = "rtk"')
    simulation = Simulation(SimConfig(world_path=world.path))
    assert simulation.sensors.noise == world.sensor_noise
    assert simulation.sensors.noise.gps_slow_sigma_m == 0.02


def test_the_draws_do_not_depend_on_the_figures():
    """The same seed gives the same random draws whatever the figures: errors scale with them."""
    truth = Truth(0.0, 5.0, 5.0, 0.3, 1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, None, math.inf)
    scaled = NoiseFigures(gps_slow_sigma_m=0.16, gps_white_sigma_m=0.04, gps_velocity_sigma_m_s=0.007)
    a = Sensors(SensorRates(), seed=3)
    b = Sensors(SensorRates(), seed=3, noise=scaled)
    for k in range(300):
        t = replace(truth, t_s=float(k))
        fa, fb = a.gps(t), b.gps(t)
        assert fb.north_m - t.north_m == pytest.approx(0.1 * (fa.north_m - t.north_m), rel=1e-9, abs=1e-12)
        assert fb.velocity_east_m_s == pytest.approx(0.1 * fa.velocity_east_m_s, rel=1e-9, abs=1e-12)
    assert a.compass_deviation_phase_rad == b.compass_deviation_phase_rad


def horizontal_errors(world: World, seed: int, duration_s: float) -> dict[str, np.ndarray]:
    """Fly open loop in a slow circle; GPS at its rate and the fused estimate at 10 Hz against the truth."""
    boat = Boat(world, vessel(world.vessel_profile), seed)
    sensors = Sensors(world.sensors, seed + 1, noise=world.sensor_noise)
    boat.set_inputs(0.35, 0.3, 0.15)
    gps: list[float] = []
    speed: list[float] = []
    fused: list[float] = []
    for k in range(round(duration_s * 10)):
        boat.advance(0.1)
        truth = boat.truth
        estimate = sensors.fused(truth)
        fused.append(math.hypot(estimate.north_m - truth.north_m, estimate.east_m - truth.east_m))
        if k % 10 == 0:
            fix = sensors.gps(truth)
            gps.append(math.hypot(fix.north_m - truth.north_m, fix.east_m - truth.east_m))
            speed.append(fix.speed_m_s - truth.speed_m_s)
    assert boat.contact is None
    return {"gps": np.array(gps), "fused": np.array(fused), "speed": np.array(speed)}


@pytest.mark.parametrize("seed", [1, 2009])
def test_rtk_stays_at_centimetres_and_standard_at_metres(tmp_path, seed):
    rtk = horizontal_errors(world_with(tmp_path, 'gps = "rtk"'), seed, 900.0)
    standard = horizontal_errors(world_with(tmp_path, 'gps = "standard"'), seed, 900.0)
    rms = {name: float(np.sqrt(np.mean(e["gps"] ** 2))) for name, e in (("rtk", rtk), ("standard", standard))}
    # RTK: a few centimetres, never a decimetre; the fused estimate within its bound of 3 x 2 cm
    assert 0.005 < rms["rtk"] < 0.06
    assert rtk["gps"].max() < 0.15
    assert rtk["fused"].max() <= 3.0 * 0.02 * math.sqrt(2.0) + 1e-9
    assert float(rtk["speed"].std()) < 0.025
    # standard: metres (about 2 m CEP), the fused estimate carrying the same slow error
    assert 0.7 < rms["standard"] < 5.0
    assert float(np.sqrt(np.mean(standard["fused"] ** 2))) > 0.5
    assert float(standard["speed"].std()) > 0.05


def test_the_readme_documents_every_key():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    for key in ("gps_rate_hz", "compass_rate_hz", "gyro_rate_hz", *SENSOR_KEYS):
        assert f"`{key}`" in readme, key
    for profile in GPS_PROFILES:
        assert f'`gps = "{profile}"`' in readme, profile
