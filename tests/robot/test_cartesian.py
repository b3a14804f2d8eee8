"""The Cartesian trajectory option of the generated rigid masters (`robot build --trajectory cartesian`): tip
kinematics and inverse kinematics of src_c/rigid/chain_ik.c against pinocchio (independent oracle, tests only),
the PandaCart master's initialization check, and the Panda coordinating on a Cartesian tip path.

- Tip point x(q), Jacobian J (3 x n) and J' q' at 20 random states agree with pinocchio's frame placement,
  getFrameJacobian (LOCAL_WORLD_ALIGNED) and the classical frame acceleration at q'' = 0, to 1e-12 (m, m/s^2).
- The IK for 30 targets within 5 cm of the hold posture's tip: pinocchio's forward kinematics of the solution
  reproduces the target to 1e-9 m, the held null-space coordinates Z^T (q - q_hold) are 0 to 1e-9 rad.
- Along a tip path, q_d' and q_d'' satisfy pinocchio's J q_d' = x_d' and J q_d'' + J' q_d' = x_d'' (1e-9), are
  the derivatives of q_d(t) (central differences, 1e-6), and at the hold posture q_d' = pinv(J) x_d' (numpy).
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from orchestrator.errors import RobotError
from orchestrator.robot.cartesian import path_at, tip_point
from orchestrator.robot.chainlib import ChainModel
from orchestrator.robot.examples import example_urdf
from orchestrator.robot.tables import chain_values, default_trajectory
from orchestrator.robot.urdf import load_chain
from tests.robot.conftest import pinocchio_model, refused_at_initialization, run_generated

ROOT = Path(__file__).resolve().parents[2]
MASTER = ROOT / "fmus" / "dist" / "fmi2" / "PandaCartMasterRobot.fmu"
UR5_HOLD = [0.3, -1.2, 1.5, -1.0, -1.5, 0.2]     # bent: the UR5's zero posture is stretched (edge of the workspace)


def case(name: str, prismatic_urdf):
    """(urdf, chain, hold posture)"""
    if name == "panda":
        urdf = example_urdf("panda")
        chain = load_chain(urdf, tip="panda_link8")
    elif name == "ur5":
        urdf = example_urdf("ur5")
        chain = load_chain(urdf, tip="tool0")
        return urdf, chain, np.array(UR5_HOLD)
    elif name == "prismatic":
        urdf, chain = prismatic_urdf, load_chain(prismatic_urdf, tip="tool")
    else:   # 3 joints, j4 locked: no redundancy (j4 turns about the line of the tool point)
        urdf, chain = prismatic_urdf, load_chain(prismatic_urdf, ["j1", "j2", "j3"], tip="tool")
    return urdf, chain, np.array(default_trajectory(chain)["traj_offset"]) + 0.3


CASES = ["panda", "ur5", "prismatic", "prismatic-3-joints"]


@pytest.fixture(params=CASES)
def robot(request, prismatic_urdf):
    import pinocchio as pin
    urdf, chain, hold = case(request.param, prismatic_urdf)
    model = pinocchio_model(urdf, chain.locked)
    ours = ChainModel(chain_values(chain), 9.81)
    tip = tip_point(chain)
    return pin, model, model.createData(), model.getFrameId(chain.tip), ours, tip, hold, chain


def pin_tip(pin, model, data, frame, q):
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[frame].translation.copy()


def pin_jacobian(pin, model, data, frame, q):
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    return pin.getFrameJacobian(model, data, frame, pin.LOCAL_WORLD_ALIGNED)[:3]


def pin_acceleration(pin, model, data, frame, q, v, a):
    pin.forwardKinematics(model, data, q, v, a)
    pin.updateFramePlacements(model, data)
    return pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED).linear.copy()


def test_tip_kinematics_agree_with_pinocchio(robot):
    pin, model, data, frame, ours, tip, hold, chain = robot
    rng = np.random.default_rng(11)
    for _ in range(20):
        q = hold + rng.uniform(-0.5, 0.5, chain.n)
        v = rng.uniform(-1.0, 1.0, chain.n)
        assert np.abs(ours.tip_position(q, tip) - pin_tip(pin, model, data, frame, q)).max() < 1e-12
        assert np.abs(ours.tip_jacobian(q, tip) - pin_jacobian(pin, model, data, frame, q)).max() < 1e-12
        bias = pin_acceleration(pin, model, data, frame, q, v, np.zeros(chain.n))
        assert np.abs(ours.tip_bias_acceleration(q, v, tip) - bias).max() < 1e-12


def test_inverse_kinematics_reproduces_the_target(robot):
    pin, model, data, frame, ours, tip, hold, chain = robot
    task = ours.ik_task(tip, hold)
    Z = np.array([list(task.Z[k])[:chain.n] for k in range(chain.n - 3)]).reshape(chain.n - 3, chain.n)
    assert np.allclose(Z @ pin_jacobian(pin, model, data, frame, hold).T, 0.0, atol=1e-12)   # null(J(q_hold))
    centre = pin_tip(pin, model, data, frame, hold)
    rng = np.random.default_rng(5)
    worst, most = 0.0, 0
    for _ in range(30):
        target = centre + rng.uniform(-0.05, 0.05, 3)
        q, iterations = ours.inverse_kinematics(task, target)
        worst = max(worst, float(np.abs(pin_tip(pin, model, data, frame, q) - target).max()))
        most = max(most, iterations)
        assert np.all(np.abs(Z @ (q - hold)) < 1e-9)
    print(f"{chain.robot} ({chain.n} joints): IK max |x(q) - x_d| = {worst:.2e} m, at most {most} iterations")
    assert worst < 1e-9
    with pytest.raises(RobotError, match="inverse kinematics"):
        ours.inverse_kinematics(task, centre + np.array([0.0, 0.0, 5.0]))     # out of reach


def test_joint_references_are_the_derivatives_of_the_inverse_kinematics(robot):
    pin, model, data, frame, ours, tip, hold, chain = robot
    task = ours.ik_task(tip, hold)
    centre = pin_tip(pin, model, data, frame, hold)
    path = {"traj_omega": 2 * math.pi * 0.2}
    for k, axis in enumerate("xyz"):
        path.update({f"cart_offset_{axis}": centre[k], f"cart_a1_{axis}": 0.03 * (k + 1) / 3,
                     f"cart_a2_{axis}": -0.01, f"cart_a3_{axis}": 0.004})
    x, xd, _ = path_at(path, 0.0)
    q, qd, _ = ours.ik_desired(task, x, xd, np.zeros(3))
    assert np.abs(q - hold).max() < 1e-12                                       # x_d(0) = the hold tip
    assert np.abs(qd - np.linalg.pinv(pin_jacobian(pin, model, data, frame, hold)) @ xd).max() < 1e-10
    eps = 1e-5
    for t in (0.4, 1.3, 2.9, 4.1):
        x, xd, xdd = path_at(path, t)
        q, qd, qdd = ours.ik_desired(task, x, xd, xdd)
        J = pin_jacobian(pin, model, data, frame, q)
        assert np.abs(J @ qd - xd).max() < 1e-9
        assert np.abs(pin_acceleration(pin, model, data, frame, q, qd, qdd) - xdd).max() < 1e-9
        (qp, qdp, _), (qm, qdm, _) = (ours.ik_desired(task, *path_at(path, t + s)) for s in (eps, -eps))
        assert np.abs((qp - qm) / (2 * eps) - qd).max() < 1e-6
        assert np.abs((qdp - qdm) / (2 * eps) - qdd).max() < 1e-5


# ---------------------------------------------------------------------------- the PandaCart FMUs (make robots)

def master_starts() -> dict:
    path = ROOT / "build" / "robots" / "PandaCart" / "PandaCartMasterRobot" / "variables.toml"
    if not MASTER.is_file() or not path.is_file():
        pytest.fail("the PandaCart FMUs are missing: run `make robots`")
    return {v["name"]: v.get("start") for v in tomllib.loads(path.read_text())["variable"]}


def refused(start_values: dict) -> list[str]:
    return [m for m in refused_at_initialization(MASTER, start_values) if "Cartesian trajectory" in m]


def test_cartesian_master_refuses_unreachable_paths_and_limit_violations():
    master_starts()
    assert any("no joint position for x_d(t = 0 s)" in m for m in refused({"cart_offset_z": 3.0}))
    # 0.3 m at w = 2 pi 0.2 drives joint 4 past its 2.175 rad/s; q_max[1] = 0.01 cuts joint 1's swing
    assert any("joint 4 leaves the joint limits" in m for m in refused({"cart_a1_x": 0.3}))
    assert any("joint 1 leaves the joint limits" in m for m in refused({"q_max[1]": 0.01}))


def test_committed_scenario_is_the_generated_skeleton():
    from orchestrator.robot.build import scenario_text
    chain = load_chain(example_urdf("panda"), tip="panda_link8")
    committed = (ROOT / "scenarios" / "panda_cart.toml").read_text()
    assert committed == scenario_text(chain, "PandaCart", 2, 0.0005, 1.15, "cartesian")


def test_build_refuses_the_cartesian_option_where_it_has_no_meaning(tmp_path, prismatic_urdf):
    from orchestrator.robot.build import BuildOptions, build_robot
    options = dict(dist=tmp_path / "dist", tables=tmp_path / "tables", scenario=tmp_path / "s.toml",
                   trajectory="cartesian")
    with pytest.raises(RobotError, match="fourth derivative"):
        build_robot(example_urdf("panda"), BuildOptions(name="X", flexible=True, **options))
    with pytest.raises(RobotError, match="at least 3"):
        build_robot(prismatic_urdf, BuildOptions(name="X", joints=("j1", "j2"), **options))
    assert not any(tmp_path.iterdir())


def test_panda_coordinates_on_a_cartesian_tip_path(tmp_path):
    """scenarios/panda_cart.toml, 20 s at 2 kHz: the master's q_ref puts pinocchio's panda_link8 on x_d(t) (1e-9 m);
    the slave coordinates: per joint max |e| over 15...20 s <= 1.1 x over 10...15 s and <= 0.01 rad, and the
    slave's tip (pinocchio) stays within 5 % of the tip path's range of the master's tip (measured: 4.2e-3 m of a
    0.11 m range; the master's own PID leaves its tip 2.0e-2 m off x_d). Measured ultimate max |e| per joint:
    3.3e-3, 3.7e-4, 3.5e-3, 5.9e-4, 7.1e-3, 2.4e-3, 4.9e-3 rad."""
    import pinocchio as pin
    starts = master_starts()
    memory, _ = run_generated("PandaCart", "panda_cart", tmp_path)
    chain = load_chain(example_urdf("panda"), tip="panda_link8")
    model = pinocchio_model(example_urdf("panda"), chain.locked)
    data, frame = model.createData(), model.getFrameId("panda_link8")
    t = memory.time
    early, late = (t >= 10.0) & (t < 15.0), t >= 15.0
    for i in range(1, chain.n + 1):
        e = np.abs(memory[f"controller.e[{i}]"])
        assert np.all(np.isfinite(e))
        assert e[late].max() <= 1.1 * e[early].max() and e[late].max() <= 0.01, (i, e[late].max())

    def tips(name: str, rows) -> np.ndarray:
        Q = np.column_stack([memory[f"{name}[{i}]"] for i in range(1, chain.n + 1)])
        return np.array([pin_tip(pin, model, data, frame, Q[k]) for k in rows])

    rows = np.nonzero(t >= 10.0)[0][::20]
    reference = tips("master.q_ref", rows)
    path = np.array([path_at(starts, t[k])[0] for k in rows])
    assert np.abs(reference - path).max() < 1e-9
    master, slave = tips("master.q", rows), tips("slave.q", rows)
    gap = float(np.abs(slave - master).max())
    span = float(np.ptp(path, axis=0).min())
    print(f"PandaCart: max |x_slave - x_master| = {gap:.3g} m over 10...20 s (path range {span:.3g} m), "
          f"master tip vs x_d {np.abs(master - path).max():.3g} m")
    assert gap <= 0.05 * span
