"""Broker fixtures for this folder (other folders import them from ``tests.companion_logs.broker``)."""

from tests.companion_logs.broker import (
    mosquitto_acl_broker,
    mosquitto_auth_broker,
    mosquitto_broker,
    mosquitto_tls_broker,
)

__all__ = ["mosquitto_acl_broker", "mosquitto_auth_broker", "mosquitto_broker", "mosquitto_tls_broker"]
