"""Shared fixtures of the guidance tests: default parameters and the Echo Park layout."""

from __future__ import annotations

import importlib.util
import json
import sys
from importlib.resources import files
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from guidance import GuidanceParams
from params import ParamValues
from params.definitions import PARAMS


def guidance_params(**overrides: float) -> GuidanceParams:
    return GuidanceParams.from_values(ParamValues(PARAMS, overrides))


def load_script(name: str) -> ModuleType:
    """``scripts/<name>.py`` as a module (the in-process closed loops live there, runnable on their own)."""
    path = Path(__file__).resolve().parents[2] / "scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def params() -> GuidanceParams:
    return guidance_params()


@pytest.fixture(scope="session")
def layout() -> dict[str, Any]:
    text = (files("mavlink_sim") / "scenarios" / "echo_park" / "layout.json").read_text(encoding="utf-8")
    data: dict[str, Any] = json.loads(text)
    return data
