"""Fixtures shared by every test directory: where the FMUs and scenarios are."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FLEX1_NAMES = ("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController")


def fmu_path(version: int, name: str) -> Path:
    path = ROOT / "fmus" / "dist" / f"fmi{version}" / f"{name}.fmu"
    if not path.is_file():
        pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make fmus` first")
    return path


@pytest.fixture(scope="session")
def flex1_scenario_path() -> Path:
    for name in FLEX1_NAMES:
        fmu_path(2, name)
    return ROOT / "scenarios" / "flex1.toml"


@pytest.fixture
def flex1(flex1_scenario_path):
    """A fresh flex1 Scenario (no CSV, no plots unless a test turns them on)."""
    from orchestrator.scenario import load_scenario
    scenario = load_scenario(flex1_scenario_path)
    scenario.write_csv = False
    scenario.write_plots = False
    return scenario
