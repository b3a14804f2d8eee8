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


# ---- how the suite runs in parallel (`make test`: pytest-xdist, `--dist loadgroup`) and what `make test-quick` skips
# Modules whose module-scoped fixtures are expensive (a build, a long run shared by their tests): all their tests
# go to one worker, so that the fixture is made once.
ONE_WORKER_MODULES: frozenset[str] = frozenset()
# Slow tests (`make test-quick` leaves them out: -m "not slow"): whole modules, or test functions ("file::name").
SLOW: frozenset[str] = frozenset()


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: left out by `make test-quick` (tests/conftest.py: SLOW)")


def _slow(item) -> bool:
    path = item.nodeid.split("::")[0]
    return path in SLOW or f"{path}::{getattr(item, 'originalname', item.name)}" in SLOW


def pytest_collection_modifyitems(config, items):
    for item in items:
        path = item.nodeid.split("::")[0]
        if path in ONE_WORKER_MODULES:
            item.add_marker(pytest.mark.xdist_group(path))
        if _slow(item):
            item.add_marker(pytest.mark.slow)
    # Modules holding a slow test first (whole modules, so that no module fixture is made twice by a split): the
    # workers then end together instead of one of them finishing a long test alone.
    slow_modules = {item.nodeid.split("::")[0] for item in items if _slow(item)}
    items.sort(key=lambda item: item.nodeid.split("::")[0] not in slow_modules)
