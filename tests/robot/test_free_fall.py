"""Each generated slave-plant FMU (Panda, UR5; FMI 2 and 3) in free fall (tau = 0) from a random state over 1 s
against pinocchio's aba on pinocchio's own reading of the URDF (masses and inertias x 1.15 as the generated
slave, friction (14) of the URDF's <dynamics> added as a torque), integrated by scipy DOP853 (rtol 1e-11).
The FMU runs RK4 at 1 ms communication steps with n_substeps = 16 (62.5 us). Tolerance: max |q - q_ref| over
the second <= 1e-8 rad and max |qd - qd_ref| <= 1e-7 rad/s (measured 4e-11...1.3e-10 rad, 3e-10...1.5e-9 rad/s;
with n_substeps = 4 the Panda's fast wrist gives 2.5e-6 rad: the difference is RK4's own error)."""
from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.integrate import solve_ivp

from orchestrator.robot.examples import example_urdf
from orchestrator.robot.tables import COULOMB_SHAPE
from orchestrator.robot.urdf import load_chain
from tests.robot.conftest import pinocchio_model

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = {"Panda": ("panda", {"tip": "panda_link8"}), "UR5": ("ur5", {})}
SLAVE_SCALE = 1.15     # orchestrator robot build's default slave_mass_scale (the FMU's mass defaults)
STEP, SUBSTEPS = 1e-3, 16


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("name", sorted(ROBOTS))
def test_generated_plant_free_fall_agrees_with_pinocchio(name, fmi):
    import pinocchio as pin
    path = ROOT / "fmus" / "dist" / f"fmi{fmi}" / f"{name}SlavePlant.fmu"
    if not path.is_file():
        pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make robots`")
    robot, kwargs = ROBOTS[name]
    urdf = example_urdf(robot)
    chain = load_chain(urdf, **kwargs)        # only for joint names, limits and friction
    model = pinocchio_model(urdf, chain.locked, SLAVE_SCALE)
    data = model.createData()
    rng = np.random.default_rng(zlib.crc32(name.encode()) % 1000 + fmi)   # not hash(): salted per process
    lower = np.array([j.lower for j in chain.joints])
    upper = np.array([j.upper for j in chain.joints])
    q0 = lower + (upper - lower) * rng.uniform(0.3, 0.7, chain.n)
    v0 = rng.uniform(-0.5, 0.5, chain.n)
    damping = np.array([j.damping for j in chain.joints])
    friction = np.array([j.friction for j in chain.joints])

    def rhs(_, x):
        q, v = x[:chain.n], x[chain.n:]
        tau = -damping * v - friction * np.tanh(COULOMB_SHAPE * v)
        return np.concatenate([v, pin.aba(model, data, q, v, tau)])

    times = np.arange(0, 1.0 + STEP / 2, STEP)
    ref = solve_ivp(rhs, (0, 1.0), np.concatenate([q0, v0]), method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=times)
    start = {"n_substeps": SUBSTEPS, **{f"q0[{i + 1}]": q0[i] for i in range(chain.n)},
             **{f"qd0[{i + 1}]": v0[i] for i in range(chain.n)}}
    outputs = [f"q[{i + 1}]" for i in range(chain.n)] + [f"qd[{i + 1}]" for i in range(chain.n)]
    if fmi == 3:   # arrays
        outputs = ["q", "qd"]
        start = {"n_substeps": SUBSTEPS, "q0": list(q0), "qd0": list(v0)}
    result = simulate_fmu(str(path), stop_time=1.0, step_size=STEP, output_interval=STEP, start_values=start,
                          output=outputs)
    if fmi == 3:
        q = np.array([list(r) for r in result["q"]])
        qd = np.array([list(r) for r in result["qd"]])
    else:
        q = np.column_stack([result[f"q[{i + 1}]"] for i in range(chain.n)])
        qd = np.column_stack([result[f"qd[{i + 1}]"] for i in range(chain.n)])
    k = min(len(q), len(times))
    assert np.allclose(result["time"][:k], times[:k])
    err_q = np.abs(q[:k] - ref.y[:chain.n].T[:k]).max()
    err_v = np.abs(qd[:k] - ref.y[chain.n:].T[:k]).max()
    print(f"{name} FMI {fmi}: max |q - q_ref| = {err_q:.2e} rad, max |qd - qd_ref| = {err_v:.2e} rad/s")
    assert k == len(times)
    assert err_q <= 1e-8 and err_v <= 1e-7, (err_q, err_v)
    assert np.ptp(q[:, 1]) > 1e-2   # it really fell


@pytest.mark.parametrize("fmi", [2, 3])
def test_generated_flexible_plant_free_fall_agrees_with_pinocchio(fmi):
    """PandaFlexSlavePlant with tau = 0 from a random state: links M q'' + N = K (theta - q) by pinocchio's aba,
    rotors J theta'' + B theta' + K (theta - q) = 0 (reduced model (1)-(2)), K, J, B of robots/panda.flex.toml
    (K of the URDF). The stiff joints (wrist modes ~ 800 rad/s) need n_substeps = 64 (15.6 us) for 1e-8 rad:
    measured max |q - q_ref| 7.4e-7, 4.6e-8, 2.8e-9 rad at 16, 32, 64 substeps, RK4's fourth order, so the
    difference is the integrator's, not the model's."""
    import tomllib

    import pinocchio as pin
    from orchestrator.robot.flex import load_flex_params
    path = ROOT / "fmus" / "dist" / f"fmi{fmi}" / "PandaFlexSlavePlant.fmu"
    if not path.is_file():
        pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make robots`")
    urdf = example_urdf("panda")
    chain = load_chain(urdf, tip="panda_link8")
    flex = load_flex_params(chain, ROOT / "robots" / "panda.flex.toml")
    assert flex["K"] == [7000.0] * 7                     # from the URDF's <dynamics K="7000">
    assert tomllib.loads((ROOT / "robots" / "panda.flex.toml").read_text())["default"]["J"] == flex["J"][0]
    K, J, B = (np.array(flex[k]) for k in ("K", "J", "B"))
    model = pinocchio_model(urdf, chain.locked, SLAVE_SCALE)
    data = model.createData()
    n = chain.n
    rng = np.random.default_rng(77 + fmi)
    lower = np.array([j.lower for j in chain.joints])
    upper = np.array([j.upper for j in chain.joints])
    q0 = lower + (upper - lower) * rng.uniform(0.3, 0.7, n)
    v0 = rng.uniform(-0.5, 0.5, n)
    th0 = q0 + rng.uniform(-0.01, 0.01, n)
    thd0 = rng.uniform(-0.5, 0.5, n)

    def rhs(_, x):
        q, v, th, thd = x[:n], x[n:2 * n], x[2 * n:3 * n], x[3 * n:]
        spring = K * (th - q)
        return np.concatenate([v, pin.aba(model, data, q, v, spring), thd, (-B * thd - spring) / J])

    times = np.arange(0, 1.0 + STEP / 2, STEP)
    ref = solve_ivp(rhs, (0, 1.0), np.concatenate([q0, v0, th0, thd0]), method="DOP853", rtol=1e-11, atol=1e-12,
                    t_eval=times)
    substeps = 64
    if fmi == 2:
        start = {"n_substeps": substeps}
        for name, values in (("q0", q0), ("qd0", v0), ("theta0", th0), ("thetad0", thd0)):
            start.update({f"{name}[{i + 1}]": values[i] for i in range(n)})
        outputs = [f"{k}[{i + 1}]" for k in ("q", "theta") for i in range(n)]
    else:
        start = {"n_substeps": substeps, "q0": list(q0), "qd0": list(v0), "theta0": list(th0), "thetad0": list(thd0)}
        outputs = ["q", "theta"]
    result = simulate_fmu(str(path), stop_time=1.0, step_size=STEP, output_interval=STEP, start_values=start,
                          output=outputs)
    if fmi == 3:
        q, th = (np.array([list(r) for r in result[k]]) for k in ("q", "theta"))
    else:
        q, th = (np.column_stack([result[f"{k}[{i + 1}]"] for i in range(n)]) for k in ("q", "theta"))
    assert len(q) == len(times)
    err_q = np.abs(q - ref.y[:n].T).max()
    err_th = np.abs(th - ref.y[2 * n:3 * n].T).max()
    print(f"PandaFlex FMI {fmi}: max |q - q_ref| = {err_q:.2e} rad, max |theta - theta_ref| = {err_th:.2e} rad")
    assert err_q <= 1e-8 and err_th <= 1e-8, (err_q, err_th)
    assert np.ptp(q[:, 1]) > 1e-2
