"""Independent monolithic simulation of the whole flex2 loop (never calls our C).

Dynamics from sympy: the closed forms of the two-link arm of ../shared/spec/robots.md (arm2 M, C, g), each joint
flexible (reduced model (1)-(3)); the total time derivatives M', M'', N', N'' by symbolic differentiation along
the motion; the feedback-linearization terms (11), (12), (10) as one lambdified function with the 2x2 inverse
written out. Sampling semantics as the Flex2 FMUs (the same as tests/reference/flex1_monolithic.py):
- master: plant + (9)-(12) + (15) evaluated continuously; scipy DOP853 (rtol 1e-11) over the whole run;
- at t_k the slave controller reads q_m(t_k), q_s(t_k), outputs tau_k of (17)-(20);
- over [t_k, t_k + h] the slave plant gets tau_k (held); the observers (21), (23)-(24) are integrated, a stage at
  time s after t_k seeing q_s(t_k) + s qd_hat and e(t_k) + s w1, observer (24) seeing tau_s recomputed from each
  stage (continuous-time design); classical RK4 with `substeps` steps.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from tests.reference.flex1_monolithic import rk4_interval

G0 = 9.81


@dataclass(frozen=True)
class Flex2Robot:
    m1: float
    m2: float
    l1: float
    lc1: float
    lc2: float
    I1: float
    I2: float
    K: tuple[float, float]
    B: tuple[float, float]
    J: tuple[float, float]


MASTER = Flex2Robot(1.5, 1.0, 0.45, 0.20, 0.15, 0.12, 0.05, (75.0, 50.0), (2.0, 1.0), (0.04, 0.02))
SLAVE = Flex2Robot(1.8, 1.1, 0.45, 0.22, 0.16, 0.13, 0.055, (100.0, 70.0), (5.0, 3.0), (0.02, 0.015))


@functools.lru_cache(maxsize=None)
def dynamics(robot: Flex2Robot):
    """Lambdified (M, N, g) and feedback(q, qd, spring, spring_rate) -> (qdd, qddd, alpha, M) for one robot."""
    q = sp.symbols("q1 q2")
    qd = sp.symbols("qd1 qd2")
    s = sp.symbols("s1 s2")          # spring deflection q - theta
    r = sp.symbols("r1 r2")          # its rate q' - theta'
    Q, QD = sp.Matrix(q), sp.Matrix(qd)
    a1 = robot.m1 * robot.lc1**2 + robot.m2 * (robot.l1**2 + robot.lc2**2) + robot.I1 + robot.I2
    a2 = robot.m2 * robot.l1 * robot.lc2
    a3 = robot.m2 * robot.lc2**2 + robot.I2
    c2 = sp.cos(q[1])
    M = sp.Matrix([[a1 + 2 * a2 * c2, a3 + a2 * c2], [a3 + a2 * c2, a3]])
    C = a2 * sp.sin(q[1]) * sp.Matrix([[-qd[1], -(qd[0] + qd[1])], [qd[0], 0]])
    g = sp.Matrix([(robot.m1 * robot.lc1 + robot.m2 * robot.l1) * G0 * sp.cos(q[0])
                   + robot.m2 * robot.lc2 * G0 * sp.cos(q[0] + q[1]),
                   robot.m2 * robot.lc2 * G0 * sp.cos(q[0] + q[1])])
    N = C * QD + g
    K = sp.diag(*robot.K)
    Minv = M.inv()
    qdd_sym, qddd_sym = sp.Matrix(sp.symbols("a1 a2")), sp.Matrix(sp.symbols("j1 j2"))

    def ddt(expr):       # total derivative along q' = qd, qd' = qdd, qdd' = qddd
        return sum((sp.diff(expr, x) * y for x, y in zip([*Q, *QD, *qdd_sym], [*QD, *qdd_sym, *qddd_sym])),
                   sp.S.Zero)

    Md, Nd = M.applyfunc(ddt), N.applyfunc(ddt)
    Mdd, Ndd = Md.applyfunc(ddt), Nd.applyfunc(ddt)
    qdd = -Minv * (N + K * sp.Matrix(s))                                          # (11)
    qddd = -Minv * (Md * qdd_sym + Nd + K * sp.Matrix(r))                         # (12)
    alpha = 2 * Md * qddd_sym + (Mdd + K) * qdd_sym + Ndd                         # (10)
    sub1 = dict(zip(qdd_sym, qdd))
    qddd = qddd.subs(sub1)
    sub2 = {**sub1, **dict(zip(qddd_sym, qddd))}
    alpha = alpha.subs(sub2)
    args = (*q, *qd, *s, *r)
    feedback = sp.lambdify(args, [*qdd, *qddd, *alpha, M[0, 0], M[0, 1], M[1, 1]], "math", cse=True)
    accel = sp.lambdify((*q, *qd, *s), [*qdd], "math", cse=True)
    gravity = sp.lambdify(q, [*g], "math")
    return feedback, accel, gravity


@dataclass
class Flex2Setup:
    master: Flex2Robot = MASTER
    slave: Flex2Robot = SLAVE
    model: Flex2Robot = SLAVE                                   # controller's model of the slave
    master_gains: tuple = (1.0, 3.0, 6.0, 3.0)                  # k0m..k3m
    gains: tuple = (65.0, 40.0, 10.0, 4.0)                      # k0..k3, every joint
    gammas: tuple = (40.0, 700.0, 4000.0, 1000.0)
    mus: tuple = (1.0, 5.0, 1.0, 5.0)
    offset: tuple = (0.5, 0.8)
    amplitude: tuple = (0.4, 0.3)
    omega: tuple = (1.0, 0.7)
    master_q0: tuple = (0.5, 0.8)
    slave_q0: tuple = (0.3, 1.0)
    e_hat0: tuple = (-0.1, 0.1)
    q_hat0: tuple = (0.25, 1.05)


def rest_state(robot: Flex2Robot, q0) -> list[float]:
    """(q, q', theta, theta') at rest with the springs holding gravity: theta = q + K^-1 g(q)."""
    g = dynamics(robot)[2](*q0)
    return [q0[0], q0[1], 0.0, 0.0, q0[0] + g[0] / robot.K[0], q0[1] + g[1] / robot.K[1], 0.0, 0.0]


def desired(setup: Flex2Setup, j: int, t: float) -> tuple[float, ...]:
    a, w = setup.amplitude[j], setup.omega[j]
    s, c = math.sin(w * t), math.cos(w * t)
    return (setup.offset[j] + a * s, a * w * c, -a * w**2 * s, -a * w**3 * c, a * w**4 * s)


def linearizing_torque(robot: Flex2Robot, q, qd, spring, rate, thetad, v) -> list[float]:
    """(9): K (theta - q) + B theta' + J K^-1 [M v + alpha]; also returns q'' and q'''."""
    f = dynamics(robot)[0](q[0], q[1], qd[0], qd[1], spring[0], spring[1], rate[0], rate[1])
    qdd, qddd, alpha, (m11, m12, m22) = f[0:2], f[2:4], f[4:6], f[6:9]
    Mv = (m11 * v[0] + m12 * v[1], m12 * v[0] + m22 * v[1])
    tau = [-robot.K[j] * spring[j] + robot.B[j] * thetad[j] + robot.J[j] / robot.K[j] * (Mv[j] + alpha[j])
           for j in range(2)]
    return tau, qdd, qddd


def master_torque(setup: Flex2Setup, t: float, x) -> list[float]:
    r = setup.master
    q, qd, th, thd = x[0:2], x[2:4], x[4:6], x[6:8]
    spring = (q[0] - th[0], q[1] - th[1])
    rate = (qd[0] - thd[0], qd[1] - thd[1])
    f = dynamics(r)[0](q[0], q[1], qd[0], qd[1], spring[0], spring[1], rate[0], rate[1])
    qdd, qddd = f[0:2], f[2:4]
    k0, k1, k2, k3 = setup.master_gains
    v = []
    for j in range(2):
        d = desired(setup, j, t)
        v.append(d[4] - k3 * (qddd[j] - d[3]) - k2 * (qdd[j] - d[2]) - k1 * (qd[j] - d[1]) - k0 * (q[j] - d[0]))
    return linearizing_torque(r, q, qd, spring, rate, thd, v)[0]


def plant_rhs(robot: Flex2Robot, x, tau) -> list[float]:
    q, qd, th, thd = x[0:2], x[2:4], x[4:6], x[6:8]
    qdd = dynamics(robot)[1](q[0], q[1], qd[0], qd[1], q[0] - th[0], q[1] - th[1])
    thdd = [(tau[j] - robot.K[j] * (th[j] - q[j]) - robot.B[j] * thd[j]) / robot.J[j] for j in range(2)]
    return [qd[0], qd[1], qdd[0], qdd[1], thd[0], thd[1], thdd[0], thdd[1]]


def slave_torque(setup: Flex2Setup, z, q_m, q_s) -> list[float]:
    """(17)-(20) per joint; z = e_hat(2), w1(2), w2(2), w3(2), q_hat(2), qd_hat(2), theta_hat(2), thetad_hat(2)."""
    g1, g2, g3, _ = setup.gammas
    k0, k1, k2, k3 = setup.gains
    v = []
    for j in range(2):
        e_t = (q_s[j] - q_m[j]) - z[j]
        v.append(-k3 * (z[6 + j] + g3 * e_t) - k2 * (z[4 + j] + g2 * e_t) - k1 * (z[2 + j] + g1 * e_t)
                 - k0 * z[j])                                                    # (20)
    q_hat, qd_hat, th_hat, thd_hat = z[8:10], z[10:12], z[12:14], z[14:16]
    spring = (q_hat[0] - th_hat[0], q_hat[1] - th_hat[1])
    rate = (qd_hat[0] - thd_hat[0], qd_hat[1] - thd_hat[1])
    return linearizing_torque(setup.model, q_s, qd_hat, spring, rate, thd_hat, v)[0]   # (17)-(18)


def observer_rhs(setup: Flex2Setup, z, q_m, q_s, tau) -> list[float]:
    r = setup.model
    g1, g2, g3, g4 = setup.gammas
    m1, m2, m3, m4 = setup.mus
    q_hat, qd_hat, th_hat, thd_hat = z[8:10], z[10:12], z[12:14], z[14:16]
    qdd = dynamics(r)[1](q_s[0], q_s[1], qd_hat[0], qd_hat[1], q_hat[0] - th_hat[0], q_hat[1] - th_hat[1])
    out = [0.0] * 16
    for j in range(2):
        e_t = (q_s[j] - q_m[j]) - z[j]
        q_t = q_s[j] - q_hat[j]
        out[j] = z[2 + j] + g1 * e_t                                              # (21)
        out[2 + j] = z[4 + j] + g2 * e_t
        out[4 + j] = z[6 + j] + g3 * e_t
        out[6 + j] = g4 * e_t
        out[8 + j] = qd_hat[j] + m1 * q_t                                         # (23)
        out[10 + j] = qdd[j] + m2 * q_t
        out[12 + j] = thd_hat[j] + m3 * q_t                                       # (24)
        out[14 + j] = (tau[j] - r.K[j] * (th_hat[j] - q_hat[j]) - r.B[j] * thd_hat[j]) / r.J[j] + m4 * q_t
    return out


def simulate(setup: Flex2Setup, stop_time: float, step: float, substeps: int = 2) -> dict[str, np.ndarray]:
    """The whole loop; master.q, slave.q, controller.e, controller.tau at every communication point."""
    count = int(round(stop_time / step))
    times = np.arange(count + 1) * step
    sol = solve_ivp(lambda t, x: plant_rhs(setup.master, x, master_torque(setup, t, x)), (0.0, times[-1]),
                    rest_state(setup.master, setup.master_q0), method="DOP853",
                    t_eval=times, rtol=1e-11, atol=1e-12)
    if not sol.success:
        raise RuntimeError(sol.message)
    master = sol.y.T
    x = rest_state(setup.slave, setup.slave_q0)
    z = [*setup.e_hat0, 0, 0, 0, 0, 0, 0, *setup.q_hat0, 0, 0, *setup.q_hat0, 0, 0]
    rows = np.empty((count + 1, 8))
    for k in range(count + 1):
        q_m, q_s = master[k, 0:2], x[0:2]
        tau = slave_torque(setup, z, q_m, q_s)
        rows[k] = [q_m[0], q_m[1], q_s[0], q_s[1], q_s[0] - q_m[0], q_s[1] - q_m[1], tau[0], tau[1]]
        if k == count:
            break

        def interval(s, y, q_m=tuple(q_m), q_s=tuple(q_s), tau=tau):
            xs, zs = y[:8], y[8:]
            e = [q_s[j] - q_m[j] + s * zs[2 + j] for j in range(2)]      # e' ~ w1 (21)
            q_s = [q_s[j] + s * zs[10 + j] for j in range(2)]            # q_s' ~ qd_hat (23)
            q_m = [q_s[j] - e[j] for j in range(2)]
            return plant_rhs(setup.slave, xs, tau) + observer_rhs(setup, zs, q_m, q_s,
                                                                  slave_torque(setup, zs, q_m, q_s))
        y = rk4_interval(interval, x + z, step, substeps)
        x, z = y[:8], y[8:]
    names = ["master.q[1]", "master.q[2]", "slave.q[1]", "slave.q[2]", "controller.e[1]", "controller.e[2]",
             "controller.tau[1]", "controller.tau[2]"]
    return {"time": times, **{n: rows[:, i] for i, n in enumerate(names)}}
