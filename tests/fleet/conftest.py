"""Fixtures of the fleet tests: the flex1 scenarios (FMUs must have been built with `make fmus`)."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FLEX1_NAMES = ("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController")


@pytest.fixture(scope="session")
def flex1_path() -> Path:
    for name in FLEX1_NAMES:
        path = ROOT / "fmus" / "dist" / "fmi2" / f"{name}.fmu"
        if not path.is_file():
            pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make fmus` first")
    return ROOT / "scenarios" / "flex1.toml"


@pytest.fixture(scope="session")
def fleet_path(flex1_path) -> Path:
    return ROOT / "scenarios" / "flex1_fleet.toml"


@pytest.fixture
def flex1(flex1_path):
    """A fresh flex1 Scenario without CSV and plots."""
    from orchestrator.scenario import load_scenario
    scenario = load_scenario(flex1_path)
    scenario.write_csv = False
    scenario.write_plots = False
    return scenario
