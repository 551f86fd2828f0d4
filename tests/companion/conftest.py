"""Fixtures for the companion's tests: the real mosquitto broker of the logs tests."""

from tests.companion_logs.broker import mosquitto_broker

__all__ = ["mosquitto_broker"]
