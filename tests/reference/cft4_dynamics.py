"""Independent model of the cft4 surrogate robot (never calls our C, does not import docs/cft4_surrogate.py).

Written from docs/cft4_surrogate.md §1, §3-§5:
- joints q = (q1, q2, q4, q5): q1 prismatic along the base x axis, q2 revolute about the vertical z axis,
  q4 shoulder and q5 elbow revolute about -y of the turret frame (q4 > 0 raises the arm);
- bodies: carriage m1 (translates only); turret m2 with its COM c2 along the arm's horizontal direction and
  inertia I2 about its vertical COM axis; upper arm m4 (COM c4 from the shoulder, inertia I4 about both
  bending axes, 0 about its own axis); forearm m5 (c5 from the elbow, I5); tool m_tool, a point mass at the
  forearm end;
- drives: rotor inertia J_m reflected through the gear ratio N, J_m N^2 on M's diagonal;
- gravity (0, 0, -g0).

M(q) = sum over bodies of m Jv^T Jv + Jw^T I Jw with the geometric body Jacobians written by hand;
C(q, q') from Christoffel symbols of central finite differences of M; g(q) from central finite
differences of the potential energy; q'' = M^-1 (tau - C q' - g - f(q')) with friction (14).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.integrate import solve_ivp

EPS = 1e-5            # finite-difference step: truncation ~EPS^2 * |M'''| ~ 1e-10, rounding ~1e-16 / EPS


@dataclass
class Cft4Robot:
    l4: float = 0.3659346637019769
    l5: float = 0.1788790392285648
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
    motor_inertia: tuple = (1e-4, 1e-4, 1e-4, 1e-4)
    gear_ratio: tuple = (100.0, 30.0, 50.0, 50.0)
    g0: float = 9.81
    Bv: tuple = (350.0, 10.0, 5.0, 3.0)
    Bf1: tuple = (20.0, 2.0, 3.0, 2.0)
    w1: tuple = (100.0, 50.0, 50.0, 50.0)
    Bf2: tuple = (10.0, 1.0, 1.5, 1.0)
    w2: tuple = (10.0, 5.0, 5.0, 5.0)


MASTER = Cft4Robot()


def slave_of(master: Cft4Robot) -> Cft4Robot:
    """§5: every mass, inertia, rotor inertia and Bv +15 %, Bf1, Bf2 -15 %, geometry unchanged."""
    up, down = 1.15, 0.85
    return replace(master, m1=master.m1 * up, m2=master.m2 * up, I2=master.I2 * up, m4=master.m4 * up,
                   I4=master.I4 * up, m5=master.m5 * up, I5=master.I5 * up, m_tool=master.m_tool * up,
                   motor_inertia=tuple(j * up for j in master.motor_inertia),
                   Bv=tuple(b * up for b in master.Bv), Bf1=tuple(b * down for b in master.Bf1),
                   Bf2=tuple(b * down for b in master.Bf2))


SLAVE = slave_of(MASTER)
TABLE4 = (-0.095, -0.4, -0.9615, 2.1473)      # master initial pose
TABLE5 = (-0.079, 0.0, -1.0355, 2.1165)       # slave initial pose


def frames(Q):
    """World-frame directions of the chain for a batch of configurations Q (K x 4), each K x 3."""
    q1, q2, q4, q5 = Q.T
    zero, one = np.zeros_like(q1), np.ones_like(q1)
    radial = np.stack([np.cos(q2), np.sin(q2), zero], axis=1)              # the arm's horizontal direction
    axis = np.stack([np.sin(q2), -np.cos(q2), zero], axis=1)               # -y of the turret frame
    up = np.stack([zero, zero, one], axis=1)
    u4 = np.cos(q4)[:, None] * radial + np.sin(q4)[:, None] * up           # upper arm direction
    u5 = np.cos(q4 + q5)[:, None] * radial + np.sin(q4 + q5)[:, None] * up  # forearm direction
    shoulder = np.stack([q1, zero, zero], axis=1)                          # shoulder height left out
    return radial, axis, up, u4, u5, shoulder


def bodies(robot: Cft4Robot, Q):
    """(mass, COM positions K x 3, Jv K x 3 x 4, Jw K x 3 x 4, inertia about the COM K x 3 x 3) per body."""
    radial, axis, up, u4, u5, shoulder = frames(Q)
    elbow = shoulder + robot.l4 * u4
    K = len(Q)

    def jacobians(p, moved_by):
        """Columns: q1 translates along x; q2 rotates about the vertical through the shoulder; q4 about
        `axis` through the shoulder; q5 about `axis` through the elbow. moved_by: which revolute joints."""
        Jv, Jw = np.zeros((K, 3, 4)), np.zeros((K, 3, 4))
        Jv[:, 0, 0] = 1.0
        if "q2" in moved_by:
            Jv[:, :, 1], Jw[:, :, 1] = np.cross(up, p - shoulder), up
        if "q4" in moved_by:
            Jv[:, :, 2], Jw[:, :, 2] = np.cross(axis, p - shoulder), axis
        if "q5" in moved_by:
            Jv[:, :, 3], Jw[:, :, 3] = np.cross(axis, p - elbow), axis
        return Jv, Jw

    def rod(inertia, u):          # slender rod: inertia about both bending axes, none about its own axis
        return inertia * (np.eye(3)[None] - u[:, :, None] * u[:, None, :])

    none = np.zeros((K, 3, 3))
    turret = robot.I2 * up[:, :, None] * up[:, None, :]     # only its vertical axis ever rotates
    layout = [(robot.m1, shoulder, (), none),
              (robot.m2, shoulder + robot.c2 * radial, ("q2",), turret),
              (robot.m4, shoulder + robot.c4 * u4, ("q2", "q4"), rod(robot.I4, u4)),
              (robot.m5, elbow + robot.c5 * u5, ("q2", "q4", "q5"), rod(robot.I5, u5)),
              (robot.m_tool, elbow + robot.l5 * u5, ("q2", "q4", "q5"), none)]
    return [(m, p) + jacobians(p, moved) + (inertia,) for m, p, moved, inertia in layout]


def energies(robot: Cft4Robot, Q):
    """Mass matrices (K x 4 x 4) and potential energies (K) at every configuration of Q (K x 4)."""
    Q = np.atleast_2d(np.asarray(Q, float))
    M = np.repeat(np.diag([j * n * n for j, n in zip(robot.motor_inertia, robot.gear_ratio)])[None], len(Q), 0)
    V = np.zeros(len(Q))
    for m, p, Jv, Jw, inertia in bodies(robot, Q):
        M = M + m * np.einsum("kai,kaj->kij", Jv, Jv) + np.einsum("kai,kab,kbj->kij", Jw, inertia, Jw)
        V = V + robot.g0 * m * p[:, 2]
    return M, V


def mass_matrix(robot: Cft4Robot, q) -> np.ndarray:
    return energies(robot, q)[0][0]


def model_terms(robot: Cft4Robot, q):
    """M(q), dM[k] = dM/dq_k and g = dV/dq, the derivatives by central differences (one batched pass)."""
    q = np.asarray(q, float)
    M, V = energies(robot, np.concatenate([q[None], q + EPS * np.eye(4), q - EPS * np.eye(4)]))
    return M[0], (M[1:5] - M[5:]) / (2 * EPS), (V[1:5] - V[5:]) / (2 * EPS)


def gravity(robot: Cft4Robot, q) -> np.ndarray:
    return model_terms(robot, q)[2]


def christoffel_matrix(dM: np.ndarray, qd) -> np.ndarray:
    """C_ij = sum_k c_ijk qd_k, c_ijk = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i); dM[k, i, j] = dM_ij/dq_k."""
    christoffel = 0.5 * (np.einsum("kij->ijk", dM) + np.einsum("jik->ijk", dM) - np.einsum("ijk->ijk", dM))
    return christoffel @ np.asarray(qd, float)


def coriolis_matrix(robot: Cft4Robot, q, qd) -> np.ndarray:
    return christoffel_matrix(model_terms(robot, q)[1], qd)


def friction(robot: Cft4Robot, qd) -> np.ndarray:
    """(14) as written in the paper (exponent clipped: the term saturates long before e^700)."""
    qd = np.asarray(qd, float)

    def level(B, w):
        return np.asarray(B) * (1.0 - 2.0 / (1.0 + np.exp(np.minimum(2.0 * np.asarray(w) * qd, 700.0))))
    return np.asarray(robot.Bv) * qd + level(robot.Bf1, robot.w1) + level(robot.Bf2, robot.w2)


def acceleration(robot: Cft4Robot, q, qd, tau) -> np.ndarray:
    M, dM, g = model_terms(robot, q)
    rhs = np.asarray(tau, float) - christoffel_matrix(dM, qd) @ qd - g - friction(robot, qd)
    return np.linalg.solve(M, rhs)


def simulate(robot: Cft4Robot, q0, qd0, tau, t_eval, rtol=1e-10, atol=1e-12):
    """q(t), q'(t) (arrays len(t_eval) x 4) under a constant tau, DOP853."""
    def f(t, x):
        return np.concatenate([x[4:], acceleration(robot, x[:4], x[4:], tau)])
    sol = solve_ivp(f, (t_eval[0], t_eval[-1]), np.concatenate([q0, qd0]), method="DOP853", t_eval=t_eval,
                    rtol=rtol, atol=atol)
    assert sol.success, sol.message
    return sol.y[:4].T, sol.y[4:].T


def without_friction(robot: Cft4Robot) -> Cft4Robot:
    zero = (0.0, 0.0, 0.0, 0.0)
    return replace(robot, Bv=zero, Bf1=zero, Bf2=zero)
