"""Fixtures of the fleet tests (the flex1 fixtures come from tests/conftest.py)."""
from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import ROOT


@pytest.fixture(scope="session")
def flex1_path(flex1_scenario_path) -> Path:
    return flex1_scenario_path


@pytest.fixture(scope="session")
def fleet_path(flex1_scenario_path) -> Path:
    return ROOT / "scenarios" / "flex1_fleet.toml"
