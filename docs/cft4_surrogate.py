"""Numbers of docs/cft4_surrogate.md: geometry of the cft4 surrogate, and the stability of its loops with the
paper's gains (Tables 2 and 3) at the 2 kHz sampling of the experiment.

Run:  .venv/bin/python docs/cft4_surrogate.py          (numpy + scipy; prints every number the document cites)

The dynamic model here is written independently of src_c/rigid (world-frame Jacobians of the centres of mass,
differentiated numerically); its parameters must mirror cft4_master_params_default / cft4_slave_params_default
in src_c/rigid/robots.c.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.linalg

H_SAMPLE = 0.5e-3  # s, 2 kHz (paper §5)

# ---- the paper's tables, verbatim ----
TABLE1 = np.array([  # a_{i,j}: rows j = 1..4 (height, reach, rotation, translation), columns i = 0..4
    [-0.1343, -0.05, -0.015, -0.005, -0.01],
    [0.2766, 0.05, 0.03, -0.03, 0.02],
    [2.4, 0.15, 0.05, -0.03, 0.02],
    [-0.265, 0.2, 0.1, -0.05, 0.05],
])
SF = np.array([1.0, 1.0, 1.0, 0.25])
OMEGA_HZ = 0.4
TABLE2 = {"Kp": [11000, 10000, 40000, 40000], "Kd": [50, 50, 600, 600], "Ki": [2000, 1000, 1000, 1000]}
TABLE3 = {"Kp": [10000, 8000, 8000, 8000], "Kd": [1200, 100, 100, 100], "Lp1": [500] * 4, "Lp2": [100000] * 4}
TABLE4 = np.array([-0.095, -0.4, -0.9615, 2.1473])
TABLE5_Q = np.array([-0.079, 0.0, -1.0355, 2.1165])
TABLE5_QHAT = np.array([-0.07, 0.1, -1.0, 2.0])
ENCODER_PPR = 2000.0


# ---- geometry: (l4, l5, delta1, delta2) from Table 4 -> a0 of Table 1 ----
def link_lengths() -> tuple[float, float]:
    """Solve l4 sin q4 + l5 sin(q4+q5) = a01, l4 cos q4 + l5 cos(q4+q5) = a02 (linear in l4, l5)."""
    q4, q5 = TABLE4[2], TABLE4[3]
    A = np.array([[math.sin(q4), math.sin(q4 + q5)], [math.cos(q4), math.cos(q4 + q5)]])
    l4, l5 = np.linalg.solve(A, TABLE1[:2, 0])
    return float(l4), float(l5)


def offsets() -> tuple[float, float]:
    return float(TABLE1[3, 0] - TABLE4[0]), float(TABLE1[2, 0] - TABLE4[1])


def cartesian(t: np.ndarray) -> np.ndarray:
    """(15): rows j = 0..3, x_cj,d(t)."""
    out = np.zeros((4, t.size))
    for j in range(4):
        out[j] = TABLE1[j, 0] + sum(TABLE1[j, i] * np.sin(2 * i * SF[j] * math.pi * OMEGA_HZ * t) for i in range(1, 5))
    return out


def inverse_kinematics(x: np.ndarray, l4: float, l5: float, d1: float, d2: float) -> np.ndarray:
    z, r = x[0], x[1]
    c5 = (z**2 + r**2 - l4**2 - l5**2) / (2 * l4 * l5)
    if np.any(np.abs(c5) >= 1):
        raise ValueError("trajectory leaves the workspace")
    q5 = np.arccos(c5)  # elbow branch q5 > 0, as Table 4
    q4 = np.arctan2(z, r) - np.arctan2(l5 * np.sin(q5), l4 + l5 * np.cos(q5))
    return np.array([x[3] - d1, x[2] - d2, q4, q5])


# ---- parameters: mirror of src_c/rigid/robots.c ----
@dataclasses.dataclass(frozen=True)
class Cft4:
    l4: float
    l5: float
    h: float = 0.35
    m1: float = 6.0
    m2: float = 3.0
    c2: float = 0.02
    I2: float = 0.03
    m4: float = 2.0
    c4: float = 0.17
    I4: float = 0.022
    m5: float = 1.0
    c5: float = 0.08
    I5: float = 0.003
    m_tool: float = 0.5
    motor_inertia: tuple = (1.0e-4, 1.0e-4, 1.0e-4, 1.0e-4)
    gear: tuple = (100.0, 30.0, 50.0, 50.0)
    Bv: tuple = (350.0, 10.0, 5.0, 3.0)
    Bf1: tuple = (20.0, 2.0, 3.0, 2.0)
    w1: tuple = (100.0, 50.0, 50.0, 50.0)
    Bf2: tuple = (10.0, 1.0, 1.5, 1.0)
    w2: tuple = (10.0, 5.0, 5.0, 5.0)
    g0: float = 9.81

    def slave(self) -> "Cft4":
        up, down = 1.15, 0.85
        return dataclasses.replace(
            self, m1=self.m1 * up, m2=self.m2 * up, I2=self.I2 * up, m4=self.m4 * up, I4=self.I4 * up,
            m5=self.m5 * up, I5=self.I5 * up, m_tool=self.m_tool * up,
            motor_inertia=tuple(up * v for v in self.motor_inertia), Bv=tuple(up * v for v in self.Bv),
            Bf1=tuple(down * v for v in self.Bf1), Bf2=tuple(down * v for v in self.Bf2))

    def rotor(self) -> np.ndarray:
        return np.array(self.motor_inertia) * np.array(self.gear) ** 2


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _r_minus_y(a: float) -> np.ndarray:
    """rotation about -y by a: x -> (cos a, 0, sin a)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, -s], [0, 1.0, 0], [s, 0, c]])


def _bodies(p: Cft4, q: np.ndarray):
    """(mass, COM in world, rotation to world, inertia in body axes) of carriage, turret, upper arm, forearm+tool."""
    m5t = p.m5 + p.m_tool
    c5t = (p.m5 * p.c5 + p.m_tool * p.l5) / m5t
    I5t = p.I5 + p.m5 * (p.c5 - c5t) ** 2 + p.m_tool * (p.l5 - c5t) ** 2
    base = np.array([q[0], 0.0, p.h])
    R2 = _rz(q[1])
    R4 = R2 @ _r_minus_y(q[2])
    R5 = R2 @ _r_minus_y(q[2] + q[3])
    elbow = base + R4 @ np.array([p.l4, 0, 0])
    return [
        (p.m1, np.array([q[0], 0.0, 0.0]), np.eye(3), np.zeros((3, 3))),
        (p.m2, base + R2 @ np.array([p.c2, 0, 0]), R2, p.I2 * np.eye(3)),
        (p.m4, base + R4 @ np.array([p.c4, 0, 0]), R4, np.diag([0, p.I4, p.I4])),
        (m5t, elbow + R5 @ np.array([c5t, 0, 0]), R5, np.diag([0, I5t, I5t])),
    ]


def _angular_jacobians(q: np.ndarray) -> list[np.ndarray]:
    ez = np.array([0, 0, 1.0])
    a = -_rz(q[1]) @ np.array([0, 1.0, 0])
    zero = np.zeros(3)
    return [np.column_stack([zero] * 4), np.column_stack([zero, ez, zero, zero]),
            np.column_stack([zero, ez, a, zero]), np.column_stack([zero, ez, a, a])]


def _com_jacobians(p: Cft4, q: np.ndarray, eps: float = 1e-6) -> list[np.ndarray]:
    J = [np.zeros((3, 4)) for _ in range(4)]
    for i in range(4):
        dq = np.zeros(4)
        dq[i] = eps
        plus, minus = _bodies(p, q + dq), _bodies(p, q - dq)
        for k in range(4):
            J[k][:, i] = (plus[k][1] - minus[k][1]) / (2 * eps)
    return J


def mass_matrix(p: Cft4, q: np.ndarray) -> np.ndarray:
    M = np.diag(p.rotor())
    for (m, _, R, I), Jv, Jw in zip(_bodies(p, q), _com_jacobians(p, q), _angular_jacobians(q)):
        M = M + m * Jv.T @ Jv + Jw.T @ (R @ I @ R.T) @ Jw
    return M


def gravity(p: Cft4, q: np.ndarray) -> np.ndarray:
    gvec = np.array([0, 0, -p.g0])
    return -sum(b[0] * Jv.T @ gvec for b, Jv in zip(_bodies(p, q), _com_jacobians(p, q)))


def gravity_jacobian(p: Cft4, q: np.ndarray, eps: float = 1e-5) -> np.ndarray:
    G = np.zeros((4, 4))
    for i in range(4):
        dq = np.zeros(4)
        dq[i] = eps
        G[:, i] = (gravity(p, q + dq) - gravity(p, q - dq)) / (2 * eps)
    return G


def viscous(p: Cft4, at_rest: bool) -> np.ndarray:
    """Linearized friction (14): Bv while moving (tanh saturated); Bv + Bf1 w1 + Bf2 w2 at rest."""
    b = np.array(p.Bv)
    if at_rest:
        b = b + np.array(p.Bf1) * np.array(p.w1) + np.array(p.Bf2) * np.array(p.w2)
    return np.diag(b)


# ---- linear loops ----
def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    n, m = B.shape
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * h)
    return E[:n, :n], E[:n, n:]


def rk4_matrix(A: np.ndarray, dt: float) -> np.ndarray:
    X = A * dt
    I = np.eye(A.shape[0])
    return I + X + X @ X / 2 + X @ X @ X / 6 + X @ X @ X @ X / 24


def plant_matrices(p: Cft4, q: np.ndarray, at_rest: bool) -> tuple[np.ndarray, np.ndarray]:
    """x = (dq, dq'), u = torque deviation: M dq'' = u - G dq - B dq'."""
    Minv = np.linalg.inv(mass_matrix(p, q))
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [-Minv @ gravity_jacobian(p, q), -Minv @ viscous(p, at_rest)]])
    return A, np.vstack([np.zeros((4, 4)), Minv])


def master_continuous(p: Cft4, q: np.ndarray, at_rest: bool) -> np.ndarray:
    """PID of Table 2 around a fixed reference: x = (dq, dq', I), I' = -dq, u = -Kp dq - Kd dq' + Ki I."""
    A, B = plant_matrices(p, q, at_rest)
    Kp, Kd, Ki = (np.diag(TABLE2[k]) for k in ("Kp", "Kd", "Ki"))
    K = np.hstack([-Kp, -Kd])
    top = np.hstack([A + B @ K, B @ Ki])
    bottom = np.hstack([-np.eye(4), np.zeros((4, 8))])
    return np.vstack([top, bottom])


def master_discrete(p: Cft4, q: np.ndarray, at_rest: bool, velocity: str) -> np.ndarray:
    """Sampled PID (h = 0.5 ms, ZOH torque, forward-Euler integral as src_c/rigid/pid.c).
    velocity = 'true' (plant velocity measured) or 'difference' ((q_k - q_{k-1}) / h of the position)."""
    h = H_SAMPLE
    A, B = plant_matrices(p, q, at_rest)
    Phi, Gam = zoh(A, B, h)
    Kp, Kd, Ki = (np.diag(TABLE2[k]) for k in ("Kp", "Kd", "Ki"))
    Z, I4 = np.zeros((4, 4)), np.eye(4)
    if velocity == "true":
        # state (dq, dq', I); u_k = -Kp dq - Kd dq' + Ki I; I+ = I - h dq
        U = np.hstack([-Kp, -Kd, Ki])
        top = np.hstack([Phi, np.zeros((8, 4))]) + Gam @ U
        return np.vstack([top, np.hstack([-h * I4, Z, I4])])
    # state (dq, dq', I, q_prev); v = (dq - q_prev)/h
    U = np.hstack([-Kp - Kd / h, Z, Ki, Kd / h])
    top = np.hstack([Phi, np.zeros((8, 8))]) + Gam @ U
    return np.vstack([top, np.hstack([-h * I4, Z, I4, Z]), np.hstack([I4, Z, Z, Z])])


def slave_controller_linear(model: Cft4, q: np.ndarray, gains: dict | None = None):
    """Observers (4), (6) and control (2) linearized at rest (C terms are quadratic in velocities and vanish),
    master at rest at q (q_m deviation 0). z = (e^, e^d, q^s, q^sd); y = dq_s; u = tau - g_s(q).
    Returns (Az, Bz, Cz, Dz): z' = Az z + Bz y, u = Cz z + Dz y."""
    gains = TABLE3 if gains is None else gains
    Minv = np.linalg.inv(mass_matrix(model, q))
    G = gravity_jacobian(model, q)
    Kp, Kd, L1, L2 = (np.diag(gains[k]) for k in ("Kp", "Kd", "Lp1", "Lp2"))
    Z, I4 = np.zeros((4, 4)), np.eye(4)
    Az = np.block([
        [-L1, I4, Z, Z],
        [-Minv @ Kp - L2, -Minv @ Kd, Z, Z],
        [Z, Z, -L1, I4],
        [Z, -Minv @ Kd, -L2, Z],
    ])
    Bz = np.vstack([L1, L2, L1, -Minv @ Kp + L2])
    # q^mdd = -(M^-1 Kp + L2)(e - e^) + L2 (q_s - q^s);  tau = M q^mdd + g_s - Kd e^d - Kp e
    M = mass_matrix(model, q)
    qmdd_z = np.hstack([Minv @ Kp + L2, Z, -L2, Z])
    qmdd_y = -(Minv @ Kp + L2) + L2
    Cz = M @ qmdd_z + np.hstack([Z, -Kd, Z, Z])
    Dz = M @ qmdd_y + G - Kp
    return Az, Bz, Cz, Dz


def slave_continuous(plant: Cft4, model: Cft4, q: np.ndarray, at_rest: bool) -> np.ndarray:
    A, B = plant_matrices(plant, q, at_rest)
    A = A.copy()
    # the plant's own gravity stiffness is in A; the controller's g_s(q_s) enters through Dz
    Az, Bz, Cz, Dz = slave_controller_linear(model, q)
    Cy = np.hstack([np.eye(4), np.zeros((4, 4))])
    top = np.hstack([A + B @ Dz @ Cy, B @ Cz])
    bottom = np.hstack([Bz @ Cy, Az])
    return np.vstack([top, bottom])


def slave_discrete(plant: Cft4, model: Cft4, q: np.ndarray, at_rest: bool, substeps: int | None,
                   gains: dict | None = None) -> np.ndarray:
    """Sampled controller: tau_k from (z_k, y_k), held (ZOH); z integrated over h with y_k held, by RK4 with
    `substeps` substeps (None: exactly, matrix exponential)."""
    h = H_SAMPLE
    A, B = plant_matrices(plant, q, at_rest)
    Phi, Gam = zoh(A, B, h)
    Az, Bz, Cz, Dz = slave_controller_linear(model, q, gains)
    nz = Az.shape[0]
    aug = np.block([[Az, Bz], [np.zeros((4, nz + 4))]])
    if substeps is None:
        E = scipy.linalg.expm(aug * h)
    else:
        E = np.linalg.matrix_power(rk4_matrix(aug, h / substeps), substeps)
    P, Q = E[:nz, :nz], E[:nz, nz:]
    Cy = np.hstack([np.eye(4), np.zeros((4, 4))])
    top = np.hstack([Phi + Gam @ Dz @ Cy, Gam @ Cz])
    bottom = np.hstack([Q @ Cy, P])
    return np.vstack([top, bottom])


def observer_error_matrix(model: Cft4, q: np.ndarray) -> np.ndarray:
    """Linear part of the estimation-error dynamics of (6): (e~q, e~q') with e~q' = e~qd - Lp1 e~q,
    e~qd' = -Lp2 e~q + (terms driven by the plant): per joint s^2 + Lp1 s + Lp2."""
    L1, L2 = (np.diag(TABLE3[k]) for k in ("Lp1", "Lp2"))
    return np.block([[-L1, np.eye(4)], [-L2, np.zeros((4, 4))]])


def damping(eigs: np.ndarray) -> float:
    osc = [z for z in eigs if abs(z.imag) > 1e-6]
    return min((-z.real / abs(z) for z in osc), default=1.0)


def spectral_radius(A: np.ndarray) -> float:
    return float(max(abs(np.linalg.eigvals(A))))


def discrete_summary(Phi: np.ndarray) -> tuple[float, float, float]:
    """(spectral radius, min damping and max |s| of the discrete-equivalent poles s = ln(z)/h)."""
    z = np.linalg.eigvals(Phi)
    s = np.log(z.astype(complex)) / H_SAMPLE
    return float(max(abs(z))), damping(s), float(max(abs(s)))


def fmt(z: complex) -> str:
    return f"{z.real:.4g}{z.imag:+.4g}j" if abs(z.imag) > 1e-9 else f"{z.real:.4g}"


def main() -> None:
    l4, l5 = link_lengths()
    d1, d2 = offsets()
    print("## geometry")
    print(f"l4 = {l4!r} m, l5 = {l5!r} m, delta1 = {d1!r} m, delta2 = {d2!r} rad")
    t = np.linspace(0, 10, 20001)
    x = cartesian(t)
    q = inverse_kinematics(x, l4, l5, d1, d2)
    rho = np.hypot(x[0], x[1])
    print(f"|(z, r)| in [{rho.min():.4f}, {rho.max():.4f}] m (annulus [{l4 - l5:.4f}, {l4 + l5:.4f}])")
    for j, name in enumerate(["q1", "q2", "q4", "q5"]):
        dq = np.gradient(q[j], t)
        print(f"{name}: range [{q[j].min():.4f}, {q[j].max():.4f}], max|q'| = {abs(dq).max():.3f}, "
              f"max|q''| = {abs(np.gradient(dq, t)).max():.2f}")
    print(f"Table 5 slave pose -> tool (z, r) = ({l4*math.sin(TABLE5_Q[2]) + l5*math.sin(TABLE5_Q[2]+TABLE5_Q[3]):.4f}, "
          f"{l4*math.cos(TABLE5_Q[2]) + l5*math.cos(TABLE5_Q[2]+TABLE5_Q[3]):.4f})")

    master = Cft4(l4=l4, l5=l5)
    slave = master.slave()
    print("\n## encoders (2000 PPR, 4 counts per pulse) and reflected inertias")
    reach = l4 + l5
    for j, name in enumerate(["q1", "q2", "q4", "q5"]):
        res = 2 * math.pi / (4 * ENCODER_PPR * master.gear[j])
        tool = res if j == 0 else res * reach  # the tool is at most l4 + l5 from every revolute axis
        unit = "m" if j == 0 else "rad"
        print(f"{name}: N = {master.gear[j]:g}, resolution = {res:.4g} {unit}/count, at the tool <= {tool*1e3:.4f} mm, "
              f"reflected inertia master {master.rotor()[j]:.4g}, slave {slave.rotor()[j]:.4g}")

    poses = {"Table 4 (master start)": TABLE4, "Table 5 (slave start)": TABLE5_Q}
    samples = q[:, ::200].T  # every 0.1 s along the master trajectory
    print("\n## mass matrix at the Table 4 pose (master)")
    np.set_printoptions(precision=5, suppress=True, linewidth=140)
    print(mass_matrix(master, TABLE4))
    print("gravity:", gravity(master, TABLE4))

    print("\n## master PID loop (Table 2), continuous-time eigenvalues")
    for name, pose in poses.items():
        for at_rest in (False, True):
            ev = np.linalg.eigvals(master_continuous(master, pose, at_rest))
            print(f"{name}, friction {'at rest' if at_rest else 'moving (Bv only)'}: "
                  f"max Re = {ev.real.max():.4g}, min damping = {damping(ev):.3f}")
            if not at_rest:
                print("   eigenvalues:", ", ".join(fmt(z) for z in sorted(ev, key=lambda z: z.real)))
    worst = min(damping(np.linalg.eigvals(master_continuous(master, s, False))) for s in samples)
    print(f"along the trajectory (every 0.1 s, Bv only): min damping = {worst:.3f}")
    for vel in ("true", "difference"):
        for at_rest in (False, True):
            res = [discrete_summary(master_discrete(master, s, at_rest, vel)) for s in samples]
            r, d, f = max(x[0] for x in res), min(x[1] for x in res), max(x[2] for x in res)
            print(f"sampled at 0.5 ms, velocity '{vel}', {'at rest' if at_rest else 'moving'}: max spectral radius "
                  f"{r:.8f} (ln(rho)/h = {math.log(r) / H_SAMPLE:.4g} 1/s), min damping of ln(z)/h = {d:.3f}, "
                  f"fastest |ln(z)/h| = {f:.4g} 1/s")

    bare = dataclasses.replace(master, motor_inertia=(0.0,) * 4)
    for vel in ("true", "difference"):
        r = max(spectral_radius(master_discrete(bare, s, False, vel)) for s in samples)
        print(f"without reflected rotor inertia, velocity '{vel}': max spectral radius {r:.4g}"
              f" ({'unstable' if r > 1 else 'stable'})")

    print("\n## slave loop (Table 3, controller model = slave nominal; friction not compensated)")
    for name, pose in poses.items():
        for at_rest in (False, True):
            ev = np.linalg.eigvals(slave_continuous(slave, slave, pose, at_rest))
            print(f"{name}, friction {'at rest' if at_rest else 'moving (Bv only)'}: "
                  f"max Re = {ev.real.max():.4g}, min damping = {damping(ev):.3f}, max |lambda| = {abs(ev).max():.4g}")
    ev = np.linalg.eigvals(slave_continuous(slave, slave, TABLE4, False))
    print("   eigenvalues (Table 4, moving):", ", ".join(fmt(z) for z in sorted(ev, key=lambda z: z.real)))
    worst = min(damping(np.linalg.eigvals(slave_continuous(slave, slave, s, False))) for s in samples)
    print(f"along the trajectory (Bv only): min damping = {worst:.3f}")
    ev = np.linalg.eigvals(slave_continuous(slave, master, TABLE4, False))
    print(f"controller model = master parameters (15 % model error): max Re = {ev.real.max():.4g}, "
          f"min damping = {damping(ev):.3f}")

    print("\n## sampled slave controller (0.5 ms), observers integrated by RK4 with N substeps, inputs held")
    obs = np.linalg.eigvals(observer_error_matrix(slave, TABLE4))
    print("observer error poles s^2 + Lp1 s + Lp2:", fmt(obs[0]), fmt(obs[1]), f"|lambda| = {abs(obs[0]):.4g}, "
          f"|lambda| h = {abs(obs[0]) * H_SAMPLE:.4g}")
    Az = slave_controller_linear(slave, TABLE4)[0]
    ez = np.linalg.eigvals(Az)
    print(f"controller-state matrix Az: max |lambda| = {abs(ez).max():.4g}, |lambda|max h = {abs(ez).max()*H_SAMPLE:.4g},"
          f" rho(RK4, 1 substep) = {spectral_radius(rk4_matrix(Az, H_SAMPLE)):.5f}, "
          f"rho(exact) = {spectral_radius(scipy.linalg.expm(Az * H_SAMPLE)):.5f}")
    exact = slave_discrete(slave, slave, TABLE4, False, None)
    for N in (None, 1, 2, 4, 8):
        for at_rest in (False, True):
            res = [discrete_summary(slave_discrete(slave, slave, s, at_rest, N)) for s in samples]
            r, d, f = max(x[0] for x in res), min(x[1] for x in res), max(x[2] for x in res)
            label = "exact (expm)" if N is None else f"N = {N}"
            print(f"{label}, {'at rest' if at_rest else 'moving'}: max spectral radius {r:.6f} "
                  f"(ln(rho)/h = {math.log(r) / H_SAMPLE:.4g} 1/s), min damping of ln(z)/h = {d:.3f}, "
                  f"fastest |ln(z)/h| = {f:.4g} 1/s")
        if N is not None:
            diff = np.abs(slave_discrete(slave, slave, TABLE4, False, N) - exact).max() / np.abs(exact).max()
            print(f"   closed-loop transition matrix vs exact: max relative entry difference {diff:.3g}")
    bare = dataclasses.replace(slave, motor_inertia=(0.0,) * 4)
    r = max(spectral_radius(slave_discrete(bare, bare, s, False, 1)) for s in samples)
    print(f"without reflected rotor inertia (N = 1): max spectral radius {r:.4g} ({'unstable' if r > 1 else 'stable'})")
    ev = np.linalg.eigvals(slave_continuous(dataclasses.replace(slave, Bv=(0.0,) * 4), slave, TABLE4, False))
    print(f"without plant friction the slowest continuous pole is {max(ev.real):.4g} 1/s "
          "(the uncompensated friction slows this slowest mode down)")
    # how far from the limit: scale Lp2 (and Lp1 with it) until the sampled loop is unstable
    for scale in (4, 16, 64, 256, 1024):
        gains = dict(TABLE3, Lp1=[v * scale**0.5 for v in TABLE3["Lp1"]], Lp2=[v * scale for v in TABLE3["Lp2"]])
        r = spectral_radius(slave_discrete(slave, slave, TABLE4, False, 1, gains))
        r_exact = spectral_radius(slave_discrete(slave, slave, TABLE4, False, None, gains))
        print(f"Lp2 x {scale}, Lp1 x {scale**0.5:.3g}: spectral radius N = 1: {r:.5f}, exact observer: {r_exact:.5f}")

    print("\n## plant friction stiffness (RK4 substeps of the plants)")
    for p, label in ((master, "master"), (slave, "slave")):
        Minv = np.linalg.inv(mass_matrix(p, TABLE4))
        ev = np.linalg.eigvals(-Minv @ viscous(p, True))
        lam = abs(ev).max()
        need = math.ceil(lam * H_SAMPLE / 2.78)
        print(f"{label}: max friction slope / inertia |lambda| = {lam:.4g} 1/s -> RK4 substeps >= {need} "
              f"(|lambda| h / N < 2.78)")


if __name__ == "__main__":
    main()
