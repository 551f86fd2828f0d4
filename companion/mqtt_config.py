"""MQTT bridge configuration: :class:`MqttConfig`, built from keywords or an ``mqtt://`` URL, and checked.

Every field is validated when the config is built, so a bad value is reported at start-up, naming
the field (a :class:`ValueError`; the password is never echoed). :meth:`MqttConfig.from_url` reads
``mqtt://[user[:password]@]host[:port][?key=value&...]`` (``mqtts://`` for TLS) and
:meth:`MqttConfig.ssl_context` builds the verified TLS context. The bridge itself is
:class:`companion.mqtt.MqttBridge`, which re-exports this class.

Library workaround (Python 3.11.7, paho-mqtt 2.2): paho leaves the socket of a failed TLS handshake
open, so the context's sockets close themselves when their handshake fails (:class:`_ClosingSSLSocket`).
"""

from __future__ import annotations

import dataclasses
import math
import ssl
from dataclasses import dataclass, field
from typing import Any, Final
from urllib.parse import SplitResult, parse_qsl, unquote, urlsplit

__all__ = ["MqttConfig"]

_DEFAULT_PORTS: Final = {"mqtt": 1883, "mqtts": 8883}
_TOPIC_FORBIDDEN: Final = ("+", "#", "\0")


@dataclass(frozen=True)
class MqttConfig:
    """Where and how the bridge connects, and what it publishes.

    Parameters
    ----------
    host
        Broker host name or address.
    port
        Broker TCP port (1883 plain, 8883 TLS by convention).
    username, password
        Credentials, or ``None`` for an anonymous connection (a password needs a user name).
    tls
        Connect with TLS. The broker's certificate is always verified against ``ca_file`` (or the
        system's CAs if ``None``), host name included; there is no insecure mode.
    ca_file
        PEM file of the CA(s) that signed the broker's certificate (TLS only).
    cert_file, key_file
        PEM client certificate and its key, for brokers that require one (TLS only; the key may
        also be in ``cert_file``).
    topic_prefix
        First topic levels (may contain ``/``, no wildcards), e.g. ``nsb`` or ``fleet/nsb``.
    vessel_id
        One topic level naming this vessel.
    state_rate_hz
        Highest rate of ``state`` and of ``internals`` messages (each).
    event_buffer
        Events kept while the broker is away; when full the oldest is dropped.
    keepalive_s
        MQTT keep-alive: the broker declares the bridge gone (and publishes its will) after 1.5x this.
    connect_timeout_s
        Time-out for connecting and for each acknowledged publish.
    reconnect_min_s, reconnect_max_s
        Exponential back-off between connection attempts: from the minimum, doubling, capped.
    shutdown_timeout_s
        On cancellation, time allowed to deliver buffered events and the ``offline`` status.
    client_id
        MQTT client identifier; ``None`` lets the client pick a random one.
    protocol_level
        5 (MQTT 5.0, the default) or 4 (MQTT 3.1.1, for a broker without 5.0). Only 5.0 lets the broker say
        it refused a publish (a PUBACK reason code, e.g. "Not authorized" by its ACL), which the bridge
        counts and logs; a 3.1.1 broker drops a refused publish silently.

    Raises
    ------
    ValueError
        If a value is out of range or inconsistent; the message names the field.
    """

    host: str
    port: int = 1883
    username: str | None = None
    password: str | None = field(default=None, repr=False)
    tls: bool = False
    ca_file: str | None = None
    cert_file: str | None = None
    key_file: str | None = None
    topic_prefix: str = "nsb"
    vessel_id: str = "boat"
    state_rate_hz: float = 2.0
    event_buffer: int = 1000
    keepalive_s: int = 10
    connect_timeout_s: float = 5.0
    reconnect_min_s: float = 0.2
    reconnect_max_s: float = 5.0
    shutdown_timeout_s: float = 1.0
    client_id: str | None = None
    protocol_level: int = 5

    def __post_init__(self) -> None:  # noqa: PLR0912 (one check per field)
        problems: list[str] = []
        if not self.host or any(c.isspace() for c in self.host):
            problems.append(f"host {self.host!r}: must be a non-empty host name or address")
        if isinstance(self.port, bool) or not isinstance(self.port, int) or not 1 <= self.port <= 65535:
            problems.append(f"port {self.port!r}: must be an integer in 1..65535")
        if self.password is not None and self.username is None:
            problems.append("password: given without a username")
        if not self.tls:
            problems.extend(
                f"{name}: given but TLS is off (use mqtts:// or tls=True)"
                for name in ("ca_file", "cert_file", "key_file")
                if getattr(self, name) is not None
            )
        if self.key_file is not None and self.cert_file is None:
            problems.append("key_file: given without a cert_file")
        levels = self.topic_prefix.split("/")
        if not self.topic_prefix or "" in levels or any(c in self.topic_prefix for c in _TOPIC_FORBIDDEN):
            problems.append(f"topic_prefix {self.topic_prefix!r}: needs non-empty levels without '+', '#'")
        if not self.vessel_id or any(c in self.vessel_id for c in (*_TOPIC_FORBIDDEN, "/")):
            problems.append(f"vessel_id {self.vessel_id!r}: must be one non-empty topic level (no '/', '+', '#')")
        for name in ("state_rate_hz", "connect_timeout_s", "reconnect_min_s", "shutdown_timeout_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                problems.append(f"{name} {value!r}: must be a positive number")
        if not (isinstance(self.reconnect_max_s, int | float) and self.reconnect_max_s >= self.reconnect_min_s):
            problems.append(f"reconnect_max_s {self.reconnect_max_s!r}: must be >= reconnect_min_s")
        if isinstance(self.event_buffer, bool) or not isinstance(self.event_buffer, int) or self.event_buffer < 1:
            problems.append(f"event_buffer {self.event_buffer!r}: must be an integer >= 1")
        if isinstance(self.keepalive_s, bool) or not isinstance(self.keepalive_s, int) or self.keepalive_s < 1:
            problems.append(f"keepalive_s {self.keepalive_s!r}: must be an integer >= 1")
        if self.protocol_level not in (4, 5) or isinstance(self.protocol_level, bool):
            problems.append(f"protocol_level {self.protocol_level!r}: must be 5 (MQTT 5.0) or 4 (MQTT 3.1.1)")
        if problems:
            raise ValueError("MQTT config: " + "; ".join(problems))

    @classmethod
    def from_url(cls, url: str, **overrides: Any) -> MqttConfig:  # noqa: ANN401 (field values of any type)
        """Build a config from ``mqtt://[user[:password]@]host[:port][?key=value&...]`` (``mqtts://`` for TLS).

        User name and password are percent-decoded (write ``@`` as ``%40``). The default port is
        1883 for ``mqtt`` and 8883 for ``mqtts``. Query keys set other fields: ``topic_prefix``,
        ``vessel_id``, ``state_rate_hz``, ``event_buffer``, ``ca_file``, ``cert_file``, ``key_file``,
        ``client_id``, ``protocol_level``. Keyword ``overrides`` (any field) win over the URL.

        Raises
        ------
        ValueError
            Naming the bad part: scheme, host, port, path, a query key or value (the password is
            never echoed).
        TypeError
            If an override is not a field of :class:`MqttConfig`.
        """
        parts = urlsplit(url.strip())
        shown = _redacted(parts)
        where = f"MQTT URL {shown!r}"
        scheme = parts.scheme.lower()
        if scheme not in _DEFAULT_PORTS:
            msg = f"{where}: scheme {parts.scheme!r} is not supported (use mqtt:// or mqtts://)"
            raise ValueError(msg)
        if not parts.hostname:
            msg = f"{where}: host is missing (mqtt://host:port)"
            raise ValueError(msg)
        try:
            port = parts.port
        except ValueError:
            port_text = parts.netloc.rpartition("@")[2].rpartition("]")[2].rpartition(":")[2]
            msg = f"{where}: port {port_text!r} is not a number in 1..65535"
            raise ValueError(msg) from None
        if port is not None and not 1 <= port <= 65535:
            msg = f"{where}: port {port} is not a number in 1..65535"
            raise ValueError(msg)
        if parts.path not in ("", "/"):
            msg = f"{where}: path {parts.path!r} is not supported (set the topic with ?topic_prefix=...)"
            raise ValueError(msg)
        if parts.fragment:
            msg = f"{where}: fragment {parts.fragment!r} is not supported"
            raise ValueError(msg)
        values: dict[str, Any] = {
            "host": parts.hostname,
            "port": port if port is not None else _DEFAULT_PORTS[scheme],
            "tls": scheme == "mqtts",
            "username": unquote(parts.username) if parts.username is not None else None,
            "password": unquote(parts.password) if parts.password is not None else None,
        }
        values.update(_query_values(parts.query, where))
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(overrides) - known)
        if unknown:
            msg = f"MqttConfig.from_url: unknown override(s) {unknown}"
            raise TypeError(msg)
        values.update(overrides)
        try:
            return cls(**values)
        except ValueError as exc:
            msg = f"{where}: {exc}"
            raise ValueError(msg) from None

    def ssl_context(self) -> ssl.SSLContext | None:
        """The verified TLS context (CA, optional client certificate), or ``None`` without TLS.

        Raises
        ------
        ValueError
            If a certificate or key file cannot be read or used; the message names the file.
        """
        if not self.tls:
            return None
        try:
            context = ssl.create_default_context(cafile=self.ca_file)
        except (OSError, ssl.SSLError) as exc:
            msg = f"MQTT config: ca_file {self.ca_file!r}: {_os_reason(exc)}"
            raise ValueError(msg) from None
        if self.cert_file is not None:
            try:
                context.load_cert_chain(self.cert_file, self.key_file)
            except (OSError, ssl.SSLError) as exc:
                msg = f"MQTT config: cert_file {self.cert_file!r} / key_file {self.key_file!r}: {_os_reason(exc)}"
                raise ValueError(msg) from None
        context.sslsocket_class = _ClosingSSLSocket
        return context

    @property
    def address(self) -> str:
        """``host:port`` for log lines (no credentials)."""
        return f"[{self.host}]:{self.port}" if ":" in self.host else f"{self.host}:{self.port}"


_QUERY_KEYS: Final = {
    "topic_prefix": str,
    "vessel_id": str,
    "state_rate_hz": float,
    "event_buffer": int,
    "ca_file": str,
    "cert_file": str,
    "key_file": str,
    "client_id": str,
    "protocol_level": int,
}


def _query_values(query: str, where: str) -> dict[str, object]:
    """Config fields set by the URL's query (``?vessel_id=b2&state_rate_hz=5``)."""
    try:
        pairs = parse_qsl(query, keep_blank_values=True, strict_parsing=bool(query))
    except ValueError:
        msg = f"{where}: query {query!r} is not key=value&key=value"
        raise ValueError(msg) from None
    values: dict[str, object] = {}
    for key, text in pairs:
        convert = _QUERY_KEYS.get(key)
        if convert is None:
            msg = f"{where}: query key {key!r} is not one of {', '.join(sorted(_QUERY_KEYS))}"
            raise ValueError(msg)
        try:
            values[key] = convert(text)
        except ValueError:
            msg = f"{where}: query key {key!r}: {text!r} is not a valid {convert.__name__}"
            raise ValueError(msg) from None
    return values


def _redacted(parts: SplitResult) -> str:
    """The URL with its password replaced by ``***``, for error messages."""
    if parts.password is None:
        return parts.geturl()
    user_info, _, host = parts.netloc.rpartition("@")
    user = user_info.partition(":")[0]
    return parts._replace(netloc=f"{user}:***@{host}").geturl()


def _os_reason(exc: OSError | ssl.SSLError) -> str:
    return exc.strerror or str(exc) if isinstance(exc, OSError) and not isinstance(exc, ssl.SSLError) else str(exc)


class _ClosingSSLSocket(ssl.SSLSocket):
    """An SSLSocket that closes itself when its handshake fails.

    paho 2.2 drops the socket without closing it when the TLS handshake fails (e.g. the broker's
    certificate does not verify), leaving it to the garbage collector; installed through the
    documented ``SSLContext.sslsocket_class`` hook.
    """

    def do_handshake(self, block: bool = False) -> None:
        try:
            super().do_handshake(block)
        except BaseException:
            self.close()
            raise
