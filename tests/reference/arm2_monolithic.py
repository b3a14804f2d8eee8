"""Independent monolithic simulation of the whole arm2 loop (never calls our C).

Written from ../shared/spec/robots.md (arm2: closed-form M, C, g) and equations.md §R, with the sampling
semantics the contract gives the rigid FMUs:
- master: plant (13) with friction (14) under its independent joint PID, sampled at the communication
  points t_k = k h:  tau_k = Kp e_k + Kd ed_k + Ki I_k,  e_k = q_d(t_k) - q(t_k) (measured position),
  ed_k = q_d'(t_k) - q'(t_k) (true velocity),  I_{k+1} = I_k + h e_k;  tau_k held over [t_k, t_k + h];
- at t_k the slave controller reads q_m(t_k), q_s(t_k) and outputs tau_s of (2) from its observer state
  z(t_k) = (e_hat, ed_hat, qs_hat, qsd_hat);
- over [t_k, t_k + h] the slave plant gets tau_s (zero-order hold) and the observers (4), (6) are integrated
  with the measurements held.
Every interval is integrated with classical RK4 in `substeps` steps (plain Python floats, for speed), so a
large `substeps` makes it a tight reference and substeps = 1 reproduces the FMUs' discretization.
Encoders are ideal here (arm2's default encoder_resolution is 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

G0 = 9.81


@dataclass
class Arm2Robot:
    """Planar 2-link arm of robots.md; friction (14) per joint (zero by default)."""
    m1: float
    m2: float
    l1: float
    lc1: float
    lc2: float
    I1: float
    I2: float
    Bv: tuple = (0.0, 0.0)
    Bf1: tuple = (0.0, 0.0)
    w1: tuple = (0.0, 0.0)
    Bf2: tuple = (0.0, 0.0)
    w2: tuple = (0.0, 0.0)

    def a(self):
        """a1, a2, a3 of robots.md."""
        a1 = self.m1 * self.lc1 ** 2 + self.m2 * (self.l1 ** 2 + self.lc2 ** 2) + self.I1 + self.I2
        return a1, self.m2 * self.l1 * self.lc2, self.m2 * self.lc2 ** 2 + self.I2

    def mass(self, q):
        """M(q) as (M11, M12, M22)."""
        a1, a2, a3 = self.a()
        c2 = math.cos(q[1])
        return a1 + 2 * a2 * c2, a3 + a2 * c2, a3

    def coriolis(self, q, x, y):
        """C(q, x) y with C(q, q') = a2 sin q2 [[-q2', -(q1' + q2')], [q1', 0]]."""
        s = self.a()[1] * math.sin(q[1])
        return s * (-x[1] * y[0] - (x[0] + x[1]) * y[1]), s * x[0] * y[0]

    def gravity(self, q):
        c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
        g2 = self.m2 * self.lc2 * G0 * c12
        return (self.m1 * self.lc1 + self.m2 * self.l1) * G0 * c1 + g2, g2

    def friction(self, qd):
        """(14), written as in the paper (exponent clipped: the term saturates long before e^700)."""
        out = []
        for i in range(2):
            def level(B, w):
                return B * (1.0 - 2.0 / (1.0 + math.exp(min(2.0 * w * qd[i], 700.0))))
            out.append(self.Bv[i] * qd[i] + level(self.Bf1[i], self.w1[i]) + level(self.Bf2[i], self.w2[i]))
        return out


def solve2(M, b):
    """Solves [[M11, M12], [M12, M22]] x = b."""
    m11, m12, m22 = M
    det = m11 * m22 - m12 * m12
    return (m22 * b[0] - m12 * b[1]) / det, (m11 * b[1] - m12 * b[0]) / det


def acceleration(robot: Arm2Robot, q, qd, tau):
    """q'' = M^-1 (tau - C q' - g - f)."""
    c, g, f = robot.coriolis(q, qd, qd), robot.gravity(q), robot.friction(qd)
    return solve2(robot.mass(q), [tau[i] - c[i] - g[i] - f[i] for i in range(2)])


MASTER = Arm2Robot(m1=1.5, m2=1.0, l1=0.45, lc1=0.20, lc2=0.15, I1=0.12, I2=0.05)
SLAVE = Arm2Robot(m1=1.8, m2=1.1, l1=0.45, lc1=0.22, lc2=0.16, I1=0.13, I2=0.055)


def desired(omega: float, t: float):
    """q_d(t) of robots.md and its derivative."""
    s1, c1 = math.sin(omega * t), math.cos(omega * t)
    s2, c2 = math.sin(2 * omega * t), math.cos(2 * omega * t)
    s3, c3 = math.sin(3 * omega * t), math.cos(3 * omega * t)
    q = (0.5 + 0.4 * s1 + 0.1 * s2, 0.8 + 0.3 * s1 - 0.1 * s3)
    qd = (omega * (0.4 * c1 + 0.2 * c2), omega * (0.3 * c1 - 0.3 * c3))
    return q, qd


@dataclass
class Arm2Setup:
    master: Arm2Robot = field(default_factory=lambda: MASTER)
    slave: Arm2Robot = field(default_factory=lambda: SLAVE)
    model: Arm2Robot = field(default_factory=lambda: SLAVE)          # controller's model of the slave
    pid_Kp: tuple = (400.0, 300.0)
    pid_Kd: tuple = (40.0, 30.0)
    pid_Ki: tuple = (100.0, 80.0)
    Kp: tuple = (400.0, 400.0)
    Kd: tuple = (40.0, 40.0)
    Lp1: tuple = (50.0, 50.0)
    Lp2: tuple = (2000.0, 2000.0)
    omega: float = 2 * math.pi * 0.4
    slave_offset: tuple = (0.1, -0.1)          # q_s(0) = q_m(0) + offset, at rest
    observer_offset: tuple = (0.05, 0.05)      # qs_hat(0) = q_s(0) + offset


def observer_derivative(setup: Arm2Setup, z, q_m, q_s):
    """(4), (6) with the measurements held; z = (e_hat, ed_hat, qs_hat, qsd_hat), 2 entries each."""
    r, Kp, Kd, L1, L2 = setup.model, setup.Kp, setup.Kd, setup.Lp1, setup.Lp2
    eh, edh, qsh, qsdh = z
    M = r.mass(q_s)
    ce = r.coriolis(q_s, qsdh, edh)                  # C_s(q_s, qsd_hat) ed_hat
    e = [q_s[i] - q_m[i] for i in range(2)]
    et = [e[i] - eh[i] for i in range(2)]            # e~
    eq = [q_s[i] - qsh[i] for i in range(2)]         # e~q
    a_e = solve2(M, [ce[i] + Kd[i] * edh[i] + Kp[i] * eh[i] for i in range(2)])
    a_s = solve2(M, [ce[i] + Kd[i] * edh[i] + Kp[i] * e[i] for i in range(2)])
    return ([edh[i] + L1[i] * et[i] for i in range(2)],
            [-a_e[i] + L2[i] * et[i] for i in range(2)],
            [qsdh[i] + L1[i] * eq[i] for i in range(2)],
            [-a_s[i] + L2[i] * eq[i] for i in range(2)])


def controller_outputs(setup: Arm2Setup, z, q_m, q_s):
    """(8) and (2): qmd_hat, qmdd_hat, tau_s."""
    r, Kp, Kd, L2 = setup.model, setup.Kp, setup.Kd, setup.Lp2
    eh, edh, qsh, qsdh = z
    M = r.mass(q_s)
    e = [q_s[i] - q_m[i] for i in range(2)]
    et = [e[i] - eh[i] for i in range(2)]
    eq = [q_s[i] - qsh[i] for i in range(2)]
    minv_kp_et = solve2(M, [Kp[i] * et[i] for i in range(2)])
    qmd = [qsdh[i] - edh[i] for i in range(2)]
    qmdd = [-minv_kp_et[i] - L2[i] * et[i] + L2[i] * eq[i] for i in range(2)]
    c = r.coriolis(q_s, qsdh, qmd)
    g = r.gravity(q_s)
    Mq = (M[0] * qmdd[0] + M[1] * qmdd[1], M[1] * qmdd[0] + M[2] * qmdd[1])
    tau = [Mq[i] + c[i] + g[i] - Kd[i] * edh[i] - Kp[i] * e[i] for i in range(2)]
    return qmd, qmdd, tau


def rk4(f, x, h, n):
    """n classical RK4 steps of x' = f(x) over h (x a flat list)."""
    dt = h / n
    for _ in range(n):
        k1 = f(x)
        k2 = f([x[i] + 0.5 * dt * k1[i] for i in range(len(x))])
        k3 = f([x[i] + 0.5 * dt * k2[i] for i in range(len(x))])
        k4 = f([x[i] + dt * k3[i] for i in range(len(x))])
        x = [x[i] + dt / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(len(x))]
    return x


def plant_rhs(robot: Arm2Robot, tau):
    def f(x):
        return [x[2], x[3], *acceleration(robot, x[:2], x[2:], tau)]
    return f


def observer_rhs(setup: Arm2Setup, q_m, q_s):
    def f(x):
        z = (x[0:2], x[2:4], x[4:6], x[6:8])
        return [v for part in observer_derivative(setup, z, q_m, q_s) for v in part]
    return f


RECORDED = ("master.q", "master.qd", "master.tau", "slave.q", "slave.qd", "controller.e", "controller.tau",
            "controller.e_hat", "controller.ed_hat", "controller.qs_hat", "controller.qsd_hat",
            "controller.qmd_hat", "controller.qmdd_hat")


def simulate(setup: Arm2Setup, stop: float, h: float = 5e-4, substeps: int = 1, every: int = 1):
    """The whole loop; returns {"time", "master.q[1]", ...} sampled every `every` communication points."""
    q0, _ = desired(setup.omega, 0.0)
    xm = [q0[0], q0[1], 0.0, 0.0]
    qs0 = [q0[i] + setup.slave_offset[i] for i in range(2)]
    xs = [qs0[0], qs0[1], 0.0, 0.0]
    z = [0.0, 0.0, 0.0, 0.0, qs0[0] + setup.observer_offset[0], qs0[1] + setup.observer_offset[1], 0.0, 0.0]
    integral = [0.0, 0.0]
    n = int(round(stop / h))
    rec = {"time": []}
    rec.update({f"{name}[{i + 1}]": [] for name in RECORDED for i in range(2)})
    for k in range(n + 1):
        t = k * h
        qd_ref, qdd_ref = desired(setup.omega, t)
        e_pid = [qd_ref[i] - xm[i] for i in range(2)]
        tau_m = [setup.pid_Kp[i] * e_pid[i] + setup.pid_Kd[i] * (qdd_ref[i] - xm[2 + i]) + setup.pid_Ki[i] * integral[i]
                 for i in range(2)]
        q_m, q_s = xm[:2], xs[:2]
        zs = (z[0:2], z[2:4], z[4:6], z[6:8])
        qmd, qmdd, tau_s = controller_outputs(setup, zs, q_m, q_s)
        if k % every == 0:
            values = {"master.q": q_m, "master.qd": xm[2:], "master.tau": tau_m, "slave.q": q_s, "slave.qd": xs[2:],
                      "controller.e": [q_s[i] - q_m[i] for i in range(2)], "controller.tau": tau_s,
                      "controller.e_hat": zs[0], "controller.ed_hat": zs[1], "controller.qs_hat": zs[2],
                      "controller.qsd_hat": zs[3], "controller.qmd_hat": qmd, "controller.qmdd_hat": qmdd}
            rec["time"].append(t)
            for name, v in values.items():
                for i in range(2):
                    rec[f"{name}[{i + 1}]"].append(v[i])
        if k == n:
            break
        z = rk4(observer_rhs(setup, list(q_m), list(q_s)), z, h, substeps)
        xm = rk4(plant_rhs(setup.master, tau_m), xm, h, substeps)
        xs = rk4(plant_rhs(setup.slave, tau_s), xs, h, substeps)
        integral = [integral[i] + h * e_pid[i] for i in range(2)]
    return {k: np.asarray(v) for k, v in rec.items()}
