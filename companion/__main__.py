"""``nsb-companion``: the command line, the TOML configuration, logging, and ``asyncio.run``.

Configuration comes from defaults, then the TOML file (``--config``), then the command line; the
parameter values from their defaults, then the ``.parm`` file (``--params``, also where PARAM_SET
changes are saved), then the ``[params]`` table of the TOML file. Bad input exits with status 2 and
one line naming the file, option or field and the reason. SIGTERM/SIGINT: neutral outputs, logs
flushed, exit 0.
"""

from __future__ import annotations

import argparse
import asyncio
import difflib
import gc
import logging
import math
import sys
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from companion.app import Companion, CompanionConfig, run
from companion.errors import CompanionError, ConfigError, LinkError
from companion.link import parse_endpoint
from companion.mqtt_config import MqttConfig
from companion.paramserver import COMPONENT_SPECS
from companion.signing import SigningError, read_key_file
from params import ParamError, ParamValues, read_parm

__all__ = ["build_config", "main", "parse_args"]

_DEFAULT_FC = "udpout:127.0.0.1:14560"
_DEFAULT_GCS = "udpout:127.0.0.1:14550"
_CONFIG_KEYS = {
    "fc",
    "gcs",
    "params",
    "state_dir",
    "tlog",
    "mqtt",
    "log_level",
    "mqtt_prefix",
    "vessel_id",
    "signing_key",
}
_MQTT_TLS_KEYS = ("ca_file", "cert_file", "key_file")


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The command line."""
    parser = argparse.ArgumentParser(
        prog="nsb-companion",
        description="NSB guidance companion service: routes MAVLink between the flight controller and ground "
        "stations, downloads the mission, and drives the thrusters and rudder.",
    )
    parser.add_argument("--config", type=Path, help="TOML configuration file (CLI options override it)")
    parser.add_argument(
        "--fc",
        help=f"flight controller endpoint (default {_DEFAULT_FC}); udpin:, udpout:, tcp:, "
        "tcpin:HOST:PORT or /dev/ttyX:BAUD",
    )
    parser.add_argument("--gcs", action="append", help=f"ground station endpoint, may repeat (default {_DEFAULT_GCS})")
    parser.add_argument("--params", type=Path, help=".parm file: loaded at start, PARAM_SET changes saved to it")
    parser.add_argument("--state-dir", type=Path, help="directory for mission progress (default ./companion-state)")
    parser.add_argument("--tlog", type=Path, help="record all MAVLink traffic to this .tlog file")
    parser.add_argument("--mqtt", action="append", help="MQTT broker URL mqtt[s]://user:pass@host:port, may repeat")
    parser.add_argument("--mqtt-prefix", help="MQTT topic prefix (default nsb)")
    parser.add_argument("--vessel-id", help="MQTT vessel id (default boat)")
    parser.add_argument("--mqtt-ca-file", help="CA certificate for mqtts://")
    parser.add_argument("--mqtt-cert-file", help="client certificate for mqtts://")
    parser.add_argument("--mqtt-key-file", help="client key for mqtts://")
    parser.add_argument(
        "--signing-key",
        type=Path,
        help="MAVLink 2 signing: a file holding a passphrase whose SHA-256 is the key (MAVProxy's convention); "
        "every frame of ours is signed, and from the ground stations only frames signed with it are accepted",
    )
    parser.add_argument("--log-level", help="DEBUG, INFO, WARNING (default) or ERROR")
    return parser.parse_args(argv)


def _read_toml(path: Path) -> dict[str, Any]:
    """The file's tables, checked for shape: ``[companion]`` keys known and typed, ``[params]`` values numbers.

    Raises
    ------
    ConfigError
        ``"<file>: <table.key>: <reason>"`` (``"<file>: toml: ..."`` for a syntax error or duplicate key).
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        msg = f"{path}: cannot read: {exc.strerror or exc}"
        raise ConfigError(msg) from exc
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        msg = f"{path}: file: line {line}: not UTF-8 text (byte 0x{raw[exc.start]:02x})"
        raise ConfigError(msg) from exc
    except tomllib.TOMLDecodeError as exc:
        msg = f"{path}: toml: {exc}"
        raise ConfigError(msg) from exc
    extra = set(data) - {"companion", "params"}
    if extra:
        msg = f"{path}: {sorted(extra)[0]}: unknown table (expected [companion] and [params])"
        raise ConfigError(msg)
    for name in ("companion", "params"):
        if not isinstance(data.get(name, {}), dict):
            msg = f"{path}: {name}: expected a table ([{name}]), got {type(data[name]).__name__}"
            raise ConfigError(msg)
    _check_companion_table(path, data.get("companion", {}))
    for name, value in data.get("params", {}).items():
        if isinstance(value, bool) or not isinstance(value, int | float):
            msg = f"{path}: params.{name}: {value!r} is not a number"
            raise ConfigError(msg)
        if not math.isfinite(value):
            msg = f"{path}: params.{name}: {value!r} is not a finite number"
            raise ConfigError(msg)
    return data


def _check_companion_table(path: Path, table: dict[str, Any]) -> None:
    """Every ``[companion]`` key known (a typo names the closest one) and a string (or list of strings)."""
    known = _CONFIG_KEYS | {f"mqtt_{k}" for k in _MQTT_TLS_KEYS}
    for key, value in table.items():
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1, cutoff=0.7)
            hint = f" (did you mean {close[0]!r}?)" if close else f" (expected one of: {', '.join(sorted(known))})"
            msg = f"{path}: companion.{key}: unknown key{hint}"
            raise ConfigError(msg)
        lists = key in ("gcs", "mqtt")
        if not isinstance(value, str) and not (lists and isinstance(value, list)):
            wanted = "a string or a list of strings" if lists else "a string"
            msg = f"{path}: companion.{key}: expected {wanted}, got {type(value).__name__} {value!r}"
            raise ConfigError(msg)
        if lists:
            _as_list(value, f"{path}: companion.{key}")
        elif isinstance(value, str) and not value.strip():
            msg = f"{path}: companion.{key}: expected a non-empty string"
            raise ConfigError(msg)


def _as_list(value: object, where: str) -> list[str]:
    if isinstance(value, str):
        return [value]
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return list(value)
    msg = f"{where}: expected a string or a list of strings"
    raise ConfigError(msg)


def build_config(args: argparse.Namespace) -> tuple[CompanionConfig, str]:
    """Merge defaults, the TOML file and the CLI into a typed config; also return the log level."""
    data: dict[str, Any] = _read_toml(args.config) if args.config else {}
    where = str(args.config) if args.config else "config"
    table: dict[str, Any] = data.get("companion", {})

    def pick(name: str, cli: object, default: object) -> Any:  # noqa: ANN401
        return cli if cli is not None else table.get(name, default)

    def source(name: str, cli: object) -> str:
        """Where a value came from, for an error: the option, or the file and key."""
        return f"--{name.replace('_', '-')}" if cli is not None else f"{where}: companion.{name}"

    fc = str(pick("fc", args.fc, _DEFAULT_FC))
    gcs = args.gcs if args.gcs is not None else _as_list(table.get("gcs", [_DEFAULT_GCS]), f"{where}: gcs")
    for option, cli, endpoints in (("fc", args.fc, [fc]), ("gcs", args.gcs, gcs)):
        for endpoint in endpoints:
            try:
                parse_endpoint(endpoint)
            except LinkError as exc:
                msg = f"{source(option, cli)}: {exc}" if cli is None else str(exc)
                raise ConfigError(msg) from exc
    params_path = pick("params", args.params, None)
    params_path = Path(params_path) if params_path is not None else None
    values = _param_values(where, data.get("params", {}), params_path)
    mqtt_urls = args.mqtt if args.mqtt is not None else _as_list(table.get("mqtt", []), f"{where}: mqtt")
    mqtt_options: dict[str, Any] = {}
    prefix = pick("mqtt_prefix", args.mqtt_prefix, None)
    vessel = pick("vessel_id", args.vessel_id, None)
    if prefix is not None:
        mqtt_options["topic_prefix"] = str(prefix)
    if vessel is not None:
        mqtt_options["vessel_id"] = str(vessel)
    for key in _MQTT_TLS_KEYS:
        value = pick(f"mqtt_{key}", getattr(args, f"mqtt_{key}"), None)
        if value is not None:
            mqtt_options[key] = str(value)
    try:
        mqtt = tuple(MqttConfig.from_url(url, **mqtt_options) for url in mqtt_urls)
    except ValueError as exc:
        msg = f"{source('mqtt', args.mqtt)}: {exc}"
        raise ConfigError(msg) from exc
    tlog = pick("tlog", args.tlog, None)
    key_path = pick("signing_key", args.signing_key, None)
    try:
        signing_key = read_key_file(Path(key_path)) if key_path is not None else None
    except SigningError as exc:
        raise ConfigError(str(exc)) from exc
    config = CompanionConfig(
        fc=fc,
        gcs=tuple(gcs),
        values=values,
        params_path=params_path,
        state_dir=Path(pick("state_dir", args.state_dir, "companion-state")),
        tlog=Path(tlog) if tlog is not None else None,
        mqtt=mqtt,
        signing_key=signing_key,
    )
    level = str(pick("log_level", args.log_level, "WARNING")).upper()
    if level not in ("DEBUG", "INFO", "WARNING", "ERROR"):
        msg = f"{source('log_level', args.log_level)}: {level!r} is not DEBUG, INFO, WARNING or ERROR"
        raise ConfigError(msg)
    return config, level


def _param_values(where: str, toml_params: dict[str, Any], params_path: Path | None) -> ParamValues:
    """Defaults, then the ``.parm`` file (if it exists yet), then the TOML file's ``[params]``, each checked."""
    overrides: dict[str, float] = {}
    if params_path is not None and params_path.exists():
        overrides |= read_parm(params_path, COMPONENT_SPECS)
    specs = {spec.name: spec for spec in COMPONENT_SPECS}
    for name, value in toml_params.items():
        spec = specs.get(name)
        if spec is None:
            close = difflib.get_close_matches(name.upper(), specs, n=1, cutoff=0.8)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            msg = f"{where}: params.{name}: not a known parameter{hint}"
            raise ConfigError(msg)
        try:
            overrides[name] = spec.validate(value)
        except ParamError as exc:
            msg = f"{where}: params.{exc}"
            raise ConfigError(msg) from exc
    try:
        values = ParamValues(COMPONENT_SPECS, overrides)
    except ParamError as exc:
        msg = f"{where}: params: {exc}"
        raise ConfigError(msg) from exc
    return values


_GC_GEN0_THRESHOLD = 20000


def _ready(app: Companion) -> None:
    del app
    _settle_gc()
    sys.stdout.write("nsb-companion: ready\n")
    sys.stdout.flush()


def _settle_gc() -> None:
    """Move everything built at start-up out of the collector's sight and collect young objects less often.

    The per-period work allocates many short-lived containers; with the default gen-0 threshold (700) the
    collector ran every few periods and re-scanned start-up objects (modules, pymavlink's classes) on each
    older-generation pass. Frozen start-up objects are never scanned again; cycles are still collected.
    """
    gc.collect()
    gc.freeze()
    gc.set_threshold(_GC_GEN0_THRESHOLD, 20, 20)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    args = parse_args(argv)
    try:
        config, level = build_config(args)
    except (CompanionError, ParamError) as exc:
        sys.stderr.write(f"nsb-companion: {exc}\n")
        return 2
    if config.tlog is not None:
        try:  # a tlog that cannot be written is bad input (exit 2 naming it), not a traceback at start-up
            with config.tlog.open("ab"):
                pass
        except OSError as exc:
            sys.stderr.write(f"nsb-companion: --tlog {config.tlog}: cannot write: {exc.strerror or exc}\n")
            return 2
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    try:
        asyncio.run(run(config, ready=_ready))
    except CompanionError as exc:
        sys.stderr.write(f"nsb-companion: {exc}\n")
        return 2
    except KeyboardInterrupt:
        return 0
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
