"""Tests of the companion's logs: the ``.tlog`` writer and the MQTT bridge (with a real mosquitto)."""
