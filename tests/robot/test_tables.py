"""Generated FMUs have the interface of the hand-written rigid ones, take their data from the URDF, and the
generated master checks its trajectory against the URDF limits."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu

from orchestrator.robot.build import scenario_text
from tests.fmpy_logger import collected_messages
from orchestrator.robot.examples import example_urdf
from orchestrator.robot.tables import ARM2_ROBOT, ROLES
from orchestrator.robot.urdf import load_chain

ROOT = Path(__file__).resolve().parents[2]


def table(name: str) -> dict:
    return {v["name"]: v for v in tomllib.loads((ROOT / "fmus" / name / "variables.toml").read_text())["variable"]}


def generated(robot: str, role: str) -> dict:
    path = ROOT / "build" / "robots" / robot / f"{robot}{role}" / "variables.toml"
    if not path.is_file():
        pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make robots`")
    return {v["name"]: v for v in tomllib.loads(path.read_text())["variable"]}


@pytest.mark.parametrize("role", ROLES)
@pytest.mark.parametrize("robot", ["Panda", "UR5"])
def test_generated_interface_is_the_hand_written_one(robot, role):
    hand, gen = table(f"Arm2{role}"), generated(robot, role)
    for name, v in hand.items():
        if name in ARM2_ROBOT:
            continue
        assert name in gen, name
        for key in ("causality", "type", "vector", "unit"):
            assert gen[name].get(key) == v.get(key), (name, key)


def test_panda_data_comes_from_the_urdf():
    chain = load_chain(example_urdf("panda"), tip="panda_link8")
    plant, controller = generated("Panda", "SlavePlant"), generated("Panda", "SlaveController")
    master = generated("Panda", "MasterRobot")
    assert np.allclose(master["mass"]["start"], [j.mass for j in chain.joints])
    assert np.allclose(plant["mass"]["start"], 1.15 * np.array(master["mass"]["start"]))
    assert controller["mass"]["start"] == plant["mass"]["start"]
    assert master["tau_max"]["start"] == [87.0] * 4 + [12.0] * 3            # <limit effort>
    assert master["q_min"]["start"][3] == -3.0718 and master["q_max"]["start"][5] == 3.7525
    assert plant["Bv"]["start"] == [0.003] * 7                              # <dynamics damping>
    assert master["q0"]["start"] == master["traj_offset"]["start"]


def test_committed_scenarios_are_the_generated_skeletons():
    for name, robot, kwargs in (("Panda", "panda", {"tip": "panda_link8"}), ("UR5", "ur5", {})):
        chain = load_chain(example_urdf(robot), **kwargs)
        committed = (ROOT / "scenarios" / f"{name.lower()}.toml").read_text()
        assert committed == scenario_text(chain, name, 2, 0.0005, 1.15)


def test_master_rejects_a_trajectory_outside_the_limits():
    path = ROOT / "fmus" / "dist" / "fmi2" / "PandaMasterRobot.fmu"
    # joint 4 in [-3.0718, -0.0698], offset -1.5708: an amplitude of 1.6 leaves the range
    with collected_messages() as (logger, messages), pytest.raises(Exception, match="ExitInitializationMode"):
        simulate_fmu(str(path), stop_time=0.01, step_size=0.001, start_values={"traj_a1[4]": 1.6}, logger=logger)
    assert any("trajectory of joint 4 leaves the joint limits" in m for m in messages), messages
    ok = simulate_fmu(str(path), stop_time=0.01, step_size=0.001, start_values={"traj_a1[4]": 1.4})
    assert len(ok["time"]) > 1


@pytest.mark.parametrize("role", ROLES)
def test_generated_flexible_interface_is_the_flex1_one(role):
    from orchestrator.robot.flex import FLEX1_ROBOT
    hand, gen = table(f"Flex1{role}"), generated("PandaFlex", role)
    for name, v in hand.items():
        if name in FLEX1_ROBOT:
            continue
        assert name in gen, name
        for key in ("causality", "type", "vector", "unit"):
            assert gen[name].get(key) == v.get(key), (name, key)
    assert gen["K"]["start"] == [7000.0] * 7


def test_committed_flexible_scenario_is_the_generated_skeleton():
    from orchestrator.robot.build import flex_scenario_text
    chain = load_chain(example_urdf("panda"), tip="panda_link8")
    committed = (ROOT / "scenarios" / "panda_flex.toml").read_text()
    assert committed == flex_scenario_text(chain, "PandaFlex", 2, 0.0005, 1.15, "robots/panda.flex.toml",
                                           gains="paper")     # make robots: --flex-gains paper


def test_flexible_rotors_start_where_the_springs_hold_gravity():
    """theta0 = q0 + K^-1 g(q0) with pinocchio's g of the slave (masses x 1.15)."""
    import pinocchio as pin
    from tests.robot.conftest import pinocchio_model
    chain = load_chain(example_urdf("panda"), tip="panda_link8")
    plant = generated("PandaFlex", "SlavePlant")
    model = pinocchio_model(example_urdf("panda"), chain.locked, 1.15)
    q0 = np.array(plant["q0"]["start"])
    g = pin.computeGeneralizedGravity(model, model.createData(), q0)
    assert np.allclose(plant["theta0"]["start"], q0 + g / 7000.0, rtol=0, atol=1e-12)
