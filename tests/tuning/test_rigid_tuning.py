"""The rigid part of `tune`: linearized loop of (2), (4), (6), (8) with the plant, against an independent
numerical Jacobian of a small nonlinear implementation written here from equations.md §R and robots.md
(2-link arm: M, C, g in closed form), both in continuous time and over one sampled communication step."""
from __future__ import annotations

import numpy as np
import pytest

from orchestrator.tuning import (RigidGains, arm2_gravity_jacobian, arm2_mass_matrix, rigid_loop_matrix, rigid_report,
                                 rigid_sampled_map)

SLAVE = dict(m1=1.8, m2=1.1, l1=0.45, lc1=0.22, lc2=0.16, I1=0.13, I2=0.055, g0=9.81)
ROBOTS_MD_GAINS = RigidGains(Kp=(400.0, 400.0), Kd=(40.0, 40.0), Lp1=(50.0, 50.0), Lp2=(2000.0, 2000.0))
UNEQUAL_GAINS = RigidGains(Kp=(300.0, 650.0), Kd=(30.0, 55.0), Lp1=(40.0, 90.0), Lp2=(1500.0, 4000.0))
H = 5e-4


class Arm2:
    """M(q), C(q, v) (Christoffel form of robots.md) and g(q) of the planar 2-link arm."""

    def __init__(self, p):
        self.a1 = p["m1"] * p["lc1"] ** 2 + p["m2"] * (p["l1"] ** 2 + p["lc2"] ** 2) + p["I1"] + p["I2"]
        self.a2 = p["m2"] * p["l1"] * p["lc2"]
        self.a3 = p["m2"] * p["lc2"] ** 2 + p["I2"]
        self.p = p

    def M(self, q):
        c = np.cos(q[1])
        return np.array([[self.a1 + 2 * self.a2 * c, self.a3 + self.a2 * c], [self.a3 + self.a2 * c, self.a3]])

    def C(self, q, v):
        s = self.a2 * np.sin(q[1])
        return s * np.array([[-v[1], -(v[0] + v[1])], [v[0], 0.0]])

    def g(self, q):
        p = self.p
        return np.array([(p["m1"] * p["lc1"] + p["m2"] * p["l1"]) * p["g0"] * np.cos(q[0])
                         + p["m2"] * p["lc2"] * p["g0"] * np.cos(q[0] + q[1]),
                         p["m2"] * p["lc2"] * p["g0"] * np.cos(q[0] + q[1])])


def observer_rhs(robot, gains, c, q_m, q_s):
    """(4), (6) with the measurements q_m, q_s: c = [e_hat, ed_hat, qs_hat, qsd_hat]."""
    Kp, Kd, L1, L2 = (np.array(v) for v in (gains.Kp, gains.Kd, gains.Lp1, gains.Lp2))
    e_hat, ed_hat, qs_hat, qsd_hat = c[0:2], c[2:4], c[4:6], c[6:8]
    e = q_s - q_m
    e_t, eq_t = e - e_hat, q_s - qs_hat
    Minv = np.linalg.inv(robot.M(q_s))
    common = robot.C(q_s, qsd_hat) @ ed_hat + Kd * ed_hat
    return np.concatenate([ed_hat + L1 * e_t, -Minv @ (common + Kp * e_hat) + L2 * e_t,
                           qsd_hat + L1 * eq_t, -Minv @ (common + Kp * e) + L2 * eq_t])


def control_torque(robot, gains, c, q_m, q_s):
    """(2) with the estimates (8)."""
    Kp, Kd, L2 = (np.array(v) for v in (gains.Kp, gains.Kd, gains.Lp2))
    e_hat, ed_hat, qs_hat, qsd_hat = c[0:2], c[2:4], c[4:6], c[6:8]
    e = q_s - q_m
    e_t, eq_t = e - e_hat, q_s - qs_hat
    M = robot.M(q_s)
    qmd_hat = qsd_hat - ed_hat
    qmdd_hat = -(np.linalg.inv(M) @ (Kp * e_t) + L2 * e_t) + L2 * eq_t
    return M @ qmdd_hat + robot.C(q_s, qsd_hat) @ qmd_hat + robot.g(q_s) - Kd * ed_hat - Kp * e


def plant_rhs(robot, x, tau):
    q, qd = x[:2], x[2:]
    return np.concatenate([qd, np.linalg.solve(robot.M(q), tau - robot.C(q, qd) @ qd - robot.g(q))])


def closed_loop(robot, gains, q_m):
    def f(z):
        x, c = z[:4], z[4:]
        tau = control_torque(robot, gains, c, q_m, x[:2])
        return np.concatenate([plant_rhs(robot, x, tau), observer_rhs(robot, gains, c, q_m, x[:2])])
    return f


def rk4(f, x, h):
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def sampled_step(robot, gains, q_m, h):
    """One communication step as the FMUs do it: tau from the measurements at t_n, held; plant and
    observers each one RK4 step over h with their inputs held."""
    def F(z):
        x, c = z[:4], z[4:]
        q_s = x[:2].copy()
        tau = control_torque(robot, gains, c, q_m, q_s)
        return np.concatenate([rk4(lambda xx: plant_rhs(robot, xx, tau), x, h),
                               rk4(lambda cc: observer_rhs(robot, gains, cc, q_m, q_s), c, h)])
    return F


def jacobian(f, z0, eps=1e-6):
    columns = []
    for i in range(len(z0)):
        dz = np.zeros_like(z0)
        dz[i] = eps
        columns.append((f(z0 + dz) - f(z0 - dz)) / (2 * eps))
    return np.array(columns).T


def equilibrium(q0):
    """[q_s, q_s', e_hat, ed_hat, qs_hat, qsd_hat] at rest at q_s = q_m = q0."""
    q0 = np.asarray(q0, dtype=float)
    return np.concatenate([q0, np.zeros(2), np.zeros(2), np.zeros(2), q0, np.zeros(2)])


@pytest.mark.parametrize("gains", [ROBOTS_MD_GAINS, UNEQUAL_GAINS])
@pytest.mark.parametrize("q0", [(0.6, 0.7), (-0.4, 1.9)])
def test_continuous_loop_is_the_jacobian_of_the_nonlinear_loop(gains, q0):
    robot = Arm2(SLAVE)
    f = closed_loop(robot, gains, np.array(q0))
    z0 = equilibrium(q0)
    assert np.max(np.abs(f(z0))) < 1e-12                      # an equilibrium indeed (gravity cancelled)
    J = jacobian(f, z0)
    A = rigid_loop_matrix(arm2_mass_matrix(SLAVE, q0), gains)
    np.testing.assert_allclose(A, J, rtol=1e-6, atol=1e-7 * np.max(np.abs(J)))
    theirs = list(np.linalg.eigvals(J))
    for z in np.linalg.eigvals(A):                       # every eigenvalue has its twin (matched by distance)
        nearest = min(theirs, key=lambda w: abs(w - z))
        assert abs(nearest - z) < 1e-5 * max(1.0, abs(z)), (z, nearest)
        theirs.remove(nearest)


@pytest.mark.parametrize("gains", [ROBOTS_MD_GAINS, UNEQUAL_GAINS])
def test_sampled_map_is_the_jacobian_of_one_communication_step(gains):
    q0 = (0.6, 0.7)
    robot = Arm2(SLAVE)
    J = jacobian(sampled_step(robot, gains, np.array(q0), H), equilibrium(q0))
    G = arm2_gravity_jacobian(SLAVE, q0)
    np.testing.assert_allclose(G, jacobian(robot.g, np.array(q0)), rtol=1e-8, atol=1e-8)
    F = rigid_sampled_map(arm2_mass_matrix(SLAVE, q0), gains, H, G=G)
    np.testing.assert_allclose(F, J, rtol=1e-7, atol=1e-9)
    without_gravity = rigid_sampled_map(arm2_mass_matrix(SLAVE, q0), gains, H)
    assert np.max(np.abs(without_gravity - J)) > 1e-7      # the held g_s inside the step is visible
    rho_theirs = np.max(np.abs(np.linalg.eigvals(J)))
    report = rigid_report(arm2_mass_matrix(SLAVE, q0), gains, H, q0, "arm2", G=G)
    assert report.spectral_radius == pytest.approx(rho_theirs, abs=1e-7)
    assert report.spectral_radius < 1 and report.stable and not report.warnings


def test_sampled_radius_approaches_the_continuous_eigenvalues():
    """exp(h * lambda) of the continuous loop vs the sampled map: for h -> 0 the spectral radius of the
    sampled loop tends to max |exp(h lambda)| (the sampling delay is O(h))."""
    M0 = arm2_mass_matrix(SLAVE, (0.6, 0.7))
    slowest = np.max(np.linalg.eigvals(rigid_loop_matrix(M0, ROBOTS_MD_GAINS)).real)
    h = 1e-6
    rho = np.max(np.abs(np.linalg.eigvals(rigid_sampled_map(M0, ROBOTS_MD_GAINS, h))))
    assert abs(np.log(rho) / h - slowest) < 1e-2 * abs(slowest)


def test_an_observer_gain_too_high_for_the_step_is_flagged():
    """Lp1 = 6000/s at h = 0.5 ms puts h*Lp1 = 3 outside RK4's real stability interval (-2.785, 0): the
    continuous loop is stable but the sampled one is not; the independent step Jacobian agrees."""
    gains = RigidGains(Kp=(400.0, 400.0), Kd=(40.0, 40.0), Lp1=(6000.0, 50.0), Lp2=(2000.0, 2000.0))
    q0 = (0.6, 0.7)
    report = rigid_report(arm2_mass_matrix(SLAVE, q0), gains, H, q0, "arm2")
    assert np.max(report.eigenvalues.real) < 0
    assert report.spectral_radius > 1 and any("sampled loop" in w for w in report.warnings)
    J = jacobian(sampled_step(Arm2(SLAVE), gains, np.array(q0), H), equilibrium(q0))
    assert np.max(np.abs(np.linalg.eigvals(J))) > 1


def test_negative_stiffness_is_flagged_in_continuous_time():
    gains = RigidGains(Kp=(-50.0, 400.0), Kd=(40.0, 40.0), Lp1=(50.0, 50.0), Lp2=(2000.0, 2000.0))
    q0 = (0.6, 0.7)
    report = rigid_report(arm2_mass_matrix(SLAVE, q0), gains, H, q0, "arm2")
    J = jacobian(closed_loop(Arm2(SLAVE), gains, np.array(q0)), equilibrium(q0))
    assert np.max(np.linalg.eigvals(J).real) > 0
    assert any("continuous loop is not stable" in w for w in report.warnings) and not report.stable
