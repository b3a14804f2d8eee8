"""Fixtures of the URDF robot tests: example-robot-data URDFs and pinocchio reduced models."""
from __future__ import annotations

import numpy as np
import pytest

from tests.robot import urdfs


@pytest.fixture(scope="session")
def prismatic_urdf(tmp_path_factory):
    return urdfs.write(tmp_path_factory.mktemp("urdf") / "prismatic.urdf", urdfs.prismatic_chain())


def pinocchio_model(path, locked_names=(), mass_scale: float = 1.0):
    """pinocchio's model of the URDF with the named joints locked at 0 (buildReducedModel), masses scaled."""
    import pinocchio as pin
    full = pin.buildModelFromUrdf(str(path))
    if locked_names:
        full = pin.buildReducedModel(full, [full.getJointId(n) for n in locked_names], pin.neutral(full))
    if mass_scale != 1.0:
        for i in range(1, full.njoints):
            inertia = full.inertias[i]
            full.inertias[i] = pin.Inertia(inertia.mass * mass_scale, inertia.lever,
                                           np.asarray(inertia.inertia) * mass_scale)
    return full


def run_generated(robot: str, scenario_name: str, out, overrides=()):
    """Runs scenarios/<scenario_name>.toml of a generated robot (no CSV, no plots); (memory, summary)."""
    from pathlib import Path

    from orchestrator.execution import run_scenario
    from orchestrator.scenario import load_scenario
    root = Path(__file__).resolve().parents[2]
    for role in ("MasterRobot", "SlavePlant", "SlaveController"):
        if not (root / "fmus" / "dist" / "fmi2" / f"{robot}{role}.fmu").is_file():
            pytest.fail(f"the {robot} FMUs are missing: run `make robots`")
    scenario = load_scenario(root / "scenarios" / f"{scenario_name}.toml")
    scenario.write_csv = False
    scenario.write_plots = False
    result, memory, summary = run_scenario(scenario, out, list(overrides))
    assert result.completed, result.error
    return memory, summary


def refused_at_initialization(fmu, start_values: dict) -> list[str]:
    """The messages an FMU logs when fmpy's simulate_fmu with these start values fails at initialization."""
    from fmpy import simulate_fmu
    from tests.fmpy_logger import collected_messages
    with collected_messages() as (logger, messages), pytest.raises(Exception, match="ExitInitializationMode"):
        simulate_fmu(str(fmu), stop_time=0.01, step_size=0.001, start_values=start_values, logger=logger)
    return messages
