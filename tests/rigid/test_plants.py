"""Each rigid plant FMU alone against an independent scipy solution of its ODE (issue 4).

References (never calling our C): arm2 - the closed form M, C, g of robots.md with friction (14), in
tests/reference/arm2_monolithic.py; cft4 - tests/reference/cft4_dynamics.py, M from hand-written body
Jacobians of docs/cft4_surrogate.md, C from Christoffel symbols of finite differences of M, g from finite
differences of the potential. Both solved by DOP853 at rtol 1e-10 (cft4) / 1e-11 (arm2) under a constant
torque. The masters are run as plants: PID gains zero, the constant torque as tau_ext.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import arm2_monolithic as arm2
import cft4_dynamics as cft4
from tests.fmu.loop import Fmu, fmu_path
from tests.rigid.helpers import require_fmus

H = 5e-4                       # communication step of the scenarios
RECORD_EVERY = 20              # compare every 10 ms


def run_plant(name: str, fmi: int, tmp_path, parameters: dict, torque, stop: float):
    """Steps one plant FMU under a constant torque (tau, or tau_ext of a master with zero PID gains);
    returns (t, q, qd) every RECORD_EVERY steps."""
    n = len(torque)
    fmu = Fmu(fmu_path(name, fmi), "plant", tmp_path)
    if "Master" in name:
        parameters = {**parameters, **{f"{g}[{i + 1}]": 0.0 for g in ("Kp", "Kd", "Ki") for i in range(n)}}
    for key, value in parameters.items():
        fmu.set(key, value)
    fmu.enter_init()
    fmu.slave.exitInitializationMode()
    torque_input = "tau_ext" if "Master" in name else "tau"
    for i in range(n):
        fmu.set(f"{torque_input}[{i + 1}]", float(torque[i]))
    steps = int(round(stop / H))
    t, q, qd = [], [], []
    for k in range(steps + 1):
        if k % RECORD_EVERY == 0:
            t.append(k * H)
            q.append([fmu.get(f"q[{i + 1}]") for i in range(n)])
            qd.append([fmu.get(f"qd[{i + 1}]") for i in range(n)])
        if k < steps:
            fmu.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    fmu.free()
    return np.array(t), np.array(q), np.array(qd)


def scaled_error(ours, reference) -> float:
    """max |ours - reference| / max(1, max |reference|), the worst joint."""
    return float(max(np.max(np.abs(ours[:, i] - reference[:, i])) / max(1.0, np.max(np.abs(reference[:, i])))
                     for i in range(reference.shape[1])))


# ------------------------------------------------------------------------------------------------ arm2

def arm2_solution(robot: arm2.Arm2Robot, q0, qd0, tau, t_eval):
    def f(t, x):
        return [x[2], x[3], *arm2.acceleration(robot, x[:2], x[2:], tau)]
    sol = solve_ivp(f, (0.0, t_eval[-1]), [*q0, *qd0], method="DOP853", t_eval=t_eval, rtol=1e-11, atol=1e-13)
    assert sol.success
    return sol.y[:2].T, sol.y[2:].T


ARM2_FRICTION = {"Bv": (0.8, 0.5), "Bf1": (1.5, 0.8), "w1": (50.0, 50.0), "Bf2": (0.6, 0.3), "w2": (5.0, 5.0)}


@pytest.mark.parametrize("name, fmi, with_friction", [
    ("Arm2SlavePlant", 2, False), ("Arm2SlavePlant", 2, True), ("Arm2SlavePlant", 3, True),
    ("Arm2MasterRobot", 2, True)])
def test_arm2_plant_matches_the_closed_form(name, fmi, with_friction, tmp_path):
    """3 s from q0 with q0' = (1.5, -2) rad/s (Coriolis and centrifugal terms active) under tau = g(q0) +
    (3, -1) N m: the arm swings through large angles. FMU with n_substeps = 4 (RK4 at 0.125 ms).
    Tolerance 1e-7 scaled by max(1, |x|): the reference is good to ~1e-10 and RK4's global error at 0.125 ms
    is ~1e-9 here (measured <= 2.6e-10 in all four cases); a wrong term of M, C, g or (14) (e.g. a2 off by
    1 %, a sign of C) gives > 1e-3. Without friction the slave's forearm whirls (q2 over 22 rad)."""
    require_fmus("arm2")
    master = "Master" in name
    robot = arm2.MASTER if master else arm2.SLAVE
    q0 = (0.5, 0.8) if master else (0.6, 0.7)            # the FMUs' defaults: q_d(0), and q_d(0) + (0.1, -0.1)
    qd0 = (1.5, -2.0)
    friction = ARM2_FRICTION if with_friction else {}
    robot = arm2.Arm2Robot(**{**robot.__dict__, **friction})
    tau = [g + d for g, d in zip(robot.gravity(q0), (3.0, -1.0))]
    parameters = {"n_substeps": 4, **{f"qd0[{i + 1}]": v for i, v in enumerate(qd0)},
                  **{f"q0[{i + 1}]": v for i, v in enumerate(q0)},
                  **{f"{k}[{i + 1}]": v[i] for k, v in friction.items() for i in range(2)}}
    t, q, qd = run_plant(name, fmi, tmp_path, parameters, tau, 3.0)
    q_ref, qd_ref = arm2_solution(robot, q0, qd0, tau, t)
    assert np.ptp(q_ref[:, 1]) > 0.5                         # it really moves
    assert scaled_error(q, q_ref) < 1e-7
    assert scaled_error(qd, qd_ref) < 1e-7


# ------------------------------------------------------------------------------------------------ cft4

def test_cft4_reference_reproduces_the_documented_mass_matrix():
    """Sanity of the independent model: docs/cft4_surrogate.md §3 prints M and g at the Table 4 pose (from
    its own script) to 5 significant digits; agreement to half a unit of the last printed digit."""
    M = cft4.mass_matrix(cft4.MASTER, cft4.TABLE4)
    documented = np.array([[13.5, 0.24625, 0.52676, -0.14464], [0.24625, 0.24336, 0, 0],
                           [0.52676, 0, 0.48847, -0.0084], [-0.14464, 0, -0.0084, 0.2754]])
    np.testing.assert_allclose(M, documented, rtol=0, atol=5e-6)
    np.testing.assert_allclose(cft4.gravity(cft4.MASTER, cft4.TABLE4), [0, 0, 5.6147, 0.62425], rtol=0, atol=5e-5)


def test_cft4_reference_satisfies_the_skew_symmetry_of_m_dot_minus_2c():
    """M' - 2C skew-symmetric (equations.md §R) with M' from an independent directional difference of M;
    tolerance 1e-8: both differences are accurate to ~1e-10."""
    q, qd = np.array(cft4.TABLE5), np.array([0.3, -0.7, 1.1, -1.9])
    eps = 1e-5
    M_dot = (cft4.mass_matrix(cft4.SLAVE, q + eps * qd) - cft4.mass_matrix(cft4.SLAVE, q - eps * qd)) / (2 * eps)
    S = M_dot - 2 * cft4.coriolis_matrix(cft4.SLAVE, q, qd)
    assert np.max(np.abs(S + S.T)) < 1e-8


CFT4_QD0 = np.array([0.2, 0.8, -0.6, 1.5])            # m/s, rad/s: every velocity term active
CFT4_DELTA = np.array([8.0, 0.3, 0.4, -0.2])          # N, N m beyond the gravity torque at q0


@pytest.mark.parametrize("name, fmi, with_friction", [
    ("Cft4SlavePlant", 2, False), ("Cft4SlavePlant", 2, True), ("Cft4SlavePlant", 3, False),
    ("Cft4MasterRobot", 2, True)])
def test_cft4_plant_matches_the_independent_model(name, fmi, with_friction, tmp_path):
    """2 s under tau = g(q0) + delta from q0 (Table 5 slave / Table 4 master) with q0' = CFT4_QD0, ideal
    encoders, n_substeps = 4. Without friction the forearm whirls through several turns (q5 to ~10 rad),
    with friction (the FMUs' defaults, (14)) the motion dies out within the run (stiff tanh terms).
    Tolerance 1e-7 scaled by max(1, |x|): the reference's finite differences (EPS = 1e-5) and DOP853 at
    rtol 1e-10 are good to ~1e-9 (measured <= 3.7e-10 in all four cases); a missing
    reflected rotor inertia or a COM misplaced by 1 mm gives > 1e-4."""
    require_fmus("cft4")
    master = "Master" in name
    robot = cft4.MASTER if master else cft4.SLAVE
    q0 = np.array(cft4.TABLE4 if master else cft4.TABLE5)
    parameters = {"n_substeps": 4, **{f"qd0[{i + 1}]": v for i, v in enumerate(CFT4_QD0)},
                  **{f"encoder_resolution[{i + 1}]": 0.0 for i in range(4)}}
    if not with_friction:
        robot = cft4.without_friction(robot)
        parameters.update({f"{k}[{i + 1}]": 0.0 for k in ("Bv", "Bf1", "Bf2") for i in range(4)})
    tau = cft4.gravity(robot, q0) + CFT4_DELTA
    t, q, qd = run_plant(name, fmi, tmp_path, parameters, tau, 2.0)
    q_ref, qd_ref = cft4.simulate(robot, q0, CFT4_QD0, tau, t)
    assert np.ptp(q_ref[:, 3]) > 0.02                        # the elbow really moves (>= 1 degree)
    assert scaled_error(q, q_ref) < 1e-7
    assert scaled_error(qd, qd_ref) < 1e-7


def test_cft4_plant_at_the_default_single_rk4_step(tmp_path):
    """The same with friction at the FMU's default n_substeps = 1 (RK4 at 0.5 ms, what the scenarios
    use): the stiff friction slope at rest (|lambda| h ~ 0.25) costs accuracy; tolerance 1e-6
    (measured ~5e-8 on q2')."""
    require_fmus("cft4")
    robot, q0 = cft4.SLAVE, np.array(cft4.TABLE5)
    parameters = {**{f"qd0[{i + 1}]": v for i, v in enumerate(CFT4_QD0)},
                  **{f"encoder_resolution[{i + 1}]": 0.0 for i in range(4)}}
    tau = cft4.gravity(robot, q0) + CFT4_DELTA
    t, q, qd = run_plant("Cft4SlavePlant", 2, tmp_path, parameters, tau, 2.0)
    q_ref, qd_ref = cft4.simulate(robot, q0, CFT4_QD0, tau, t)
    assert scaled_error(q, q_ref) < 1e-6
    assert scaled_error(qd, qd_ref) < 1e-6
