"""Independent monolithic simulation of the whole flex1 loop (never calls our C).

Written from ../shared/spec/equations.md §F and the sampling semantics of the
Flex1 FMUs:
- master: plant (1)-(3) with feedback linearization (9)-(12) and tracking law
  (15) evaluated continuously on the true state; integrated with scipy's DOP853
  (rtol 1e-11) over the whole run, read at the communication points t_k;
- at t_k the slave controller reads q_m(t_k), q_s(t_k) and outputs
  tau_k = tau_s(z(t_k), q_m(t_k), q_s(t_k)) from (17)-(20);
- over [t_k, t_k + h] the slave plant gets tau_k (zero-order hold) and the
  observers z = (e_hat, w1, w2, w3, q_hat, qd_hat, theta_hat, thetad_hat) are
  integrated; a stage at time s after t_k sees q_s(t_k) + s qd_hat and
  e(t_k) + s w1 (default) or, optionally, the held samples; observer (24) sees
  tau_s recomputed from the stage's z (continuous-time design) or, optionally,
  the held tau_k.
  Plant and observers over one interval: classical RK4 with `substeps` steps
  (plain Python floats, for speed), so `substeps` large makes it a tight reference.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

G0 = 9.81


@dataclass
class FlexRobot:
    M: float
    K: float
    B: float
    m: float
    l: float
    J: float

    def N(self, q):            # N(q) = 1/2 m g0 l sin q   (1-DOF example of §8)
        return 0.5 * self.m * G0 * self.l * math.sin(q)

    def dN(self, q, qd):       # N' = 1/2 m g0 l cos(q) q'
        return 0.5 * self.m * G0 * self.l * math.cos(q) * qd

    def ddN(self, q, qd, qdd):  # N'' = 1/2 m g0 l (cos(q) q'' - sin(q) q'^2)
        return 0.5 * self.m * G0 * self.l * (math.cos(q) * qdd - math.sin(q) * qd * qd)


MASTER = FlexRobot(M=0.5, K=75.0, B=2.0, m=1.4, l=1.0, J=0.04)
SLAVE = FlexRobot(M=0.4, K=100.0, B=5.0, m=1.0, l=1.0, J=0.02)


@dataclass
class Flex1Setup:
    master: FlexRobot = field(default_factory=lambda: MASTER)
    slave: FlexRobot = field(default_factory=lambda: SLAVE)
    model: FlexRobot = field(default_factory=lambda: SLAVE)      # controller's model of the slave
    master_gains: tuple = (1.0, 3.0, 6.0, 3.0)                   # k0m..k3m
    gains: tuple = (65.0, 40.0, 10.0, 4.0)                       # k0..k3
    gammas: tuple = (40.0, 700.0, 4000.0, 1000.0)                # gamma1..gamma4
    mus: tuple = (1.0, 5.0, 1.0, 5.0)                            # mu1..mu4
    q_d_offset: float = 1.0
    q_d_amplitude: float = 0.5
    q_d_omega: float = 1.0
    master_x0: tuple = (1.0, 0.0, 1.1, 0.0)                      # q, q', theta, theta'
    slave_x0: tuple = (0.5, 0.0, 0.51, 0.0)
    z0: tuple = (-0.1, 0.0, 0.0, 0.0, 0.4, 0.0, 0.4, 0.0)        # e_hat, w1, w2, w3, q_hat, qd_hat, th_hat, thd_hat
    observer_held_torque: bool = False
    observer_held_measurements: bool = False


def desired(setup: Flex1Setup, t: float) -> tuple[float, float, float, float, float]:
    """q_d and its first four derivatives (analytic)."""
    a, w = setup.q_d_amplitude, setup.q_d_omega
    s, c = math.sin(w * t), math.cos(w * t)
    return (setup.q_d_offset + a * s, a * w * c, -a * w ** 2 * s, -a * w ** 3 * c, a * w ** 4 * s)


def master_torque(setup: Flex1Setup, t: float, x) -> float:
    """(9)-(12) with the tracking law (15), true state."""
    r = setup.master
    q, qd, th, thd = x
    qdd = -(r.N(q) + r.K * (q - th)) / r.M                       # (11)
    qddd = -(r.dN(q, qd) + r.K * (qd - thd)) / r.M               # (12), M constant
    d = desired(setup, t)
    k0, k1, k2, k3 = setup.master_gains
    v = d[4] - k3 * (qddd - d[3]) - k2 * (qdd - d[2]) - k1 * (qd - d[1]) - k0 * (q - d[0])
    alpha = r.K * qdd + r.ddN(q, qd, qdd)                        # (10), M constant
    return r.K * (th - q) + r.B * thd + r.J / r.K * (r.M * v + alpha)


def plant_rhs(r: FlexRobot, x, tau: float):
    q, qd, th, thd = x
    return (qd, -(r.N(q) + r.K * (q - th)) / r.M, thd, (tau - r.K * (th - q) - r.B * thd) / r.J)


def slave_torque(setup: Flex1Setup, z, q_m: float, q_s: float) -> float:
    """(17)-(20) from the observer state and the two measured positions."""
    r = setup.model
    e_hat, w1, w2, w3, q_hat, qd_hat, th_hat, thd_hat = z
    e_t = (q_s - q_m) - e_hat
    g1, g2, g3, _ = setup.gammas
    k0, k1, k2, k3 = setup.gains
    v = -k3 * (w3 + g3 * e_t) - k2 * (w2 + g2 * e_t) - k1 * (w1 + g1 * e_t) - k0 * e_hat       # (20)
    qdd_hat = -(r.N(q_s) + r.K * (q_hat - th_hat)) / r.M                                       # (17)
    alpha = r.K * qdd_hat + r.ddN(q_s, qd_hat, qdd_hat)
    return r.K * (th_hat - q_hat) + r.B * thd_hat + r.J / r.K * (r.M * v + alpha)


def observer_rhs(setup: Flex1Setup, z, q_m: float, q_s: float, tau: float):
    """(21) and (23)-(24) at the measurements q_m, q_s given."""
    r = setup.model
    e_hat, w1, w2, w3, q_hat, qd_hat, th_hat, thd_hat = z
    e_t = (q_s - q_m) - e_hat
    q_t = q_s - q_hat
    g1, g2, g3, g4 = setup.gammas
    m1, m2, m3, m4 = setup.mus
    return (w1 + g1 * e_t, w2 + g2 * e_t, w3 + g3 * e_t, g4 * e_t,
            qd_hat + m1 * q_t, -(r.N(q_s) + r.K * (q_hat - th_hat)) / r.M + m2 * q_t,
            thd_hat + m3 * q_t, (tau - r.K * (th_hat - q_hat) - r.B * thd_hat) / r.J + m4 * q_t)


def _interval_rhs(setup: Flex1Setup, s: float, y, q_m: float, q_s: float, tau_held: float):
    """Slave plant (4 states) + observers (8 states) at time s after the sample (q_m, q_s)."""
    x, z = y[:4], y[4:]
    if not setup.observer_held_measurements:       # q_s' ~ qd_hat (23), e' ~ w1 (21)
        e = (q_s - q_m) + s * z[1]
        q_s = q_s + s * z[5]
        q_m = q_s - e
    tau_obs = tau_held if setup.observer_held_torque else slave_torque(setup, z, q_m, q_s)
    return plant_rhs(setup.slave, x, tau_held) + observer_rhs(setup, z, q_m, q_s, tau_obs)


def rk4_interval(f, y, h: float, n: int):
    """n classical RK4 steps over [0, h] of y' = f(s, y)."""
    dt = h / n
    for i in range(n):
        s = i * dt
        k1 = f(s, y)
        k2 = f(s + 0.5 * dt, [a + 0.5 * dt * b for a, b in zip(y, k1)])
        k3 = f(s + 0.5 * dt, [a + 0.5 * dt * b for a, b in zip(y, k2)])
        k4 = f(s + dt, [a + dt * b for a, b in zip(y, k3)])
        y = [a + dt / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(y, k1, k2, k3, k4)]
    return y


def simulate_master(setup: Flex1Setup, times: np.ndarray) -> np.ndarray:
    """Master states (q, q', theta, theta') at `times`, from one tight DOP853 integration."""
    def rhs(t, x):
        return plant_rhs(setup.master, x, master_torque(setup, t, x))
    sol = solve_ivp(rhs, (times[0], times[-1]), list(setup.master_x0), method="DOP853",
                    t_eval=times, rtol=1e-11, atol=1e-12)
    if not sol.success:
        raise RuntimeError(sol.message)
    return sol.y.T


def simulate(setup: Flex1Setup, stop_time: float, step: float, substeps: int = 8) -> dict[str, np.ndarray]:
    """The whole loop at communication step `step`; values at every communication point."""
    count = int(round(stop_time / step))
    times = np.arange(count + 1) * step
    master = simulate_master(setup, times)
    x, z = list(setup.slave_x0), list(setup.z0)
    rows = np.empty((count + 1, 16))
    for k in range(count + 1):
        q_m, q_s = master[k, 0], x[0]
        tau = slave_torque(setup, z, q_m, q_s)
        rows[k, :4] = x
        rows[k, 4:12] = z
        rows[k, 12], rows[k, 13], rows[k, 14] = tau, q_s - q_m, master_torque(setup, times[k], master[k])
        rows[k, 15] = desired(setup, times[k])[0]
        if k == count:
            break
        y = rk4_interval(lambda s, y: _interval_rhs(setup, s, y, q_m, q_s, tau), x + z, step, substeps)
        x, z = y[:4], y[4:]
    names = ["slave.q[1]", "slave.qd[1]", "slave.theta[1]", "slave.thetad[1]",
             "controller.e_hat[1]", "controller.w1[1]", "controller.w2[1]", "controller.w3[1]",
             "controller.q_hat[1]", "controller.qd_hat[1]", "controller.theta_hat[1]",
             "controller.thetad_hat[1]", "controller.tau[1]", "controller.e[1]", "master.tau[1]",
             "master.q_ref[1]"]
    result = {"time": times, **{n: rows[:, i] for i, n in enumerate(names)}}
    for i, n in enumerate(["master.q[1]", "master.qd[1]", "master.theta[1]", "master.thetad[1]"]):
        result[n] = master[:, i]
    return result


def error_transfer(setup: Flex1Setup, s: complex) -> complex:
    """E(s)/U(s), U = q_m'''' , for the linear error loop (slave link q_s'''' = v exactly).

    States (e, e', e'', e''', e_hat, w1, w2, w3); built directly from (20)-(21),
    so the test does not rely on the closed form -D(s)/lambda(s).
    """
    g1, g2, g3, g4 = setup.gammas
    k0, k1, k2, k3 = setup.gains
    A = np.zeros((8, 8))
    A[0, 1] = A[1, 2] = A[2, 3] = 1.0
    # e_tilde = e - e_hat; v = -k3(w3 + g3 et) - k2(w2 + g2 et) - k1(w1 + g1 et) - k0 e_hat
    c_et = -(k3 * g3 + k2 * g2 + k1 * g1)
    A[3, 0] = c_et
    A[3, 4] = -c_et - k0
    A[3, 5], A[3, 6], A[3, 7] = -k1, -k2, -k3
    for row, (g, nxt) in enumerate(((g1, 5), (g2, 6), (g3, 7), (g4, None)), start=4):
        A[row, 0] += g
        A[row, 4] -= g
        if nxt is not None:
            A[row, nxt] += 1.0
    b = np.zeros(8)
    b[3] = -1.0                                   # e'''' = v - q_m''''
    x = np.linalg.solve(s * np.eye(8) - A, b)
    return complex(x[0])
