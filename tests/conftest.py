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
ONE_WORKER_MODULES = frozenset({
    "tests/packaging/test_wheel_install.py",      # the wheel, the sdist and a venv with the wheel installed
    "tests/packaging/test_pytest_plugin.py",      # a 4 s flex1 run
    "tests/sweep/test_sweep.py",                  # the 20-run sweep
    "tests/fleet/test_fleet.py",                  # 16 slaves over 30 s
    "tests/fmu/test_fmu_conformance.py",          # one bad-input subprocess per archive, its report cached
    "tests/fmu/test_flex1_loop.py",               # the 40 s paper run
    "tests/flex/test_flex2_loop.py",              # the flex2 paper run
    "tests/robot/test_panda_flex_loop.py",        # three 20 s PandaFlex runs
    "tests/platforms/test_cross_platform.py",     # every archive unpacked
    "tests/platforms/test_cross_check.py",        # the cross-check layout of every FMU
})
# Slow tests (`make test-quick` leaves them out: -m "not slow"): whole modules, or test functions ("file::name").
# Chosen from `pytest --durations=0` (2 workers, loaded machine): each a few seconds or more, or needing a build that
# `make test-quick` does not make (sanitizer, fuzz, cross-platform, robot, scalar FMI 3 builds).
SLOW = frozenset({
    "tests/fmu/test_sanitizers.py", "tests/fmu/test_fmu_conformance.py", "tests/fmu/test_flex1_loop.py",
    "tests/fmu/test_state_validation.py", "tests/fmu/test_other_importers.py",
    "tests/fmu/test_flex1_numerics.py::test_source_fmu_rebuilds_to_a_binary_with_the_same_results",
    "tests/fmu/test_internal_rate.py::test_whole_multiples_of_the_internal_period_give_the_same_trajectory",
    "tests/fmu/test_model_structure.py::test_declared_dependencies_equal_the_probe",
    "tests/fuzz/test_fuzz.py", "tests/packaging/test_wheel_install.py", "tests/sweep/test_sweep.py",
    "tests/fleet/test_fleet.py", "tests/orchestrator/test_flex1.py",
    "tests/orchestrator/test_archive_security.py::test_malicious_member_names_are_refused_cleanly",
    "tests/can/test_can_hil.py", "tests/can/test_can_hil_lockstep.py", "tests/can/test_can_udp_namespace.py",
    "tests/can/test_can_log_replay.py", "tests/can/test_can_sweep.py",
    "tests/can/test_can_fleet.py::test_fleet_hil_lockstep_is_bit_identical_to_run",
    "tests/can/test_can_native_channel.py::test_native_channel_is_bit_identical_to_the_python_can_path",
    "tests/can/test_can_flex1.py::test_timeout_raises_the_fault_flag_safe_mode_and_recovery",
    "tests/platforms/test_cross_platform.py", "tests/platforms/test_cross_check.py",
    "tests/platforms/test_generated_archives.py", "tests/platforms/test_fmi3_scalar.py",
    "tests/platforms/test_stable_step.py",
    "tests/flex/test_flex2_loop.py", "tests/flex/test_cft4_flex.py",
    "tests/flex/test_flex_chain_oracle.py::test_derivatives_match_sympy_closed_forms",
    "tests/rigid/test_plants.py::test_cft4_plant_matches_the_independent_model",
    "tests/robot/test_panda_loop.py", "tests/robot/test_panda_flex_loop.py", "tests/robot/test_cartesian.py",
    "tests/robot/test_tables.py", "tests/robot/test_tune.py", "tests/robot/test_flex_master_trajectory.py",
    "tests/robot/test_joint_limit_parameters.py", "tests/robot/test_free_fall.py",
    "tests/orchestrator/test_checkpoints.py::test_a_urdf_robot_killed_and_resumed",     # needs `make robots`
})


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
