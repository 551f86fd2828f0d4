"""Shared fixtures of the guidance tests: default parameters and the Echo Park layout."""

from __future__ import annotations

import json
from importlib.resources import files
from typing import Any

import pytest

from guidance import GuidanceParams
from params import ParamValues
from params.definitions import PARAMS


def guidance_params(**overrides: float) -> GuidanceParams:
    return GuidanceParams.from_values(ParamValues(PARAMS, overrides))


@pytest.fixture(scope="session")
def params() -> GuidanceParams:
    return guidance_params()


@pytest.fixture(scope="session")
def layout() -> dict[str, Any]:
    text = (files("mavlink_sim") / "scenarios" / "echo_park" / "layout.json").read_text(encoding="utf-8")
    data: dict[str, Any] = json.loads(text)
    return data
