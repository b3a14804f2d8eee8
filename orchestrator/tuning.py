"""Gain-tuning checks of §7 (flexible joint) and of the rigid controller's linearized loop.

Pure functions over gains; `orchestrator tune SCENARIO` prints them as a table.
Flexible joint (seed flexible_joint_synchronization):
- lambda(s) of (39), the characteristic polynomial of A in (30), must be Hurwitz;
- for the 1-DOF example the synchronization error obeys E(s) = -D(s)/lambda(s) q_m''''(s),
  D(s) = s^4 + g1 s^3 + g2 s^2 + g3 s + g4, so q_m'''' = a w^4 sin(w t) gives the steady amplitude
  a w^4 |D(jw)/lambda(jw)| of e;
- with the other gains fixed there is a finite stability limit in k0.
Robots from a URDF (issue 25): design_arm_gains (rigid master PID and slave controller along the master's
trajectory, to a predicted ultimate error, with step and gain margins) and design_flex_gains (§7, root placement
of lambda(s) to a predicted ultimate error, with the sampled error loop's margin and the effort limits).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from .errors import ScenarioError, ValidationError
from .robot.chainlib import ChainModel
from .robot.tables import chain_values_from_parameters
from .scenario import _build_system, apply_overrides


@dataclasses.dataclass(frozen=True)
class FlexGains:
    k: tuple[float, float, float, float]        # k0..k3 of (20)
    gamma: tuple[float, float, float, float]    # gamma1..gamma4 of (21)

    @classmethod
    def from_parameters(cls, values: dict[str, float]) -> "FlexGains":
        """From FMU parameter names k0..k3, gamma1..gamma4 (missing ones take the §8 values)."""
        paper = {"k0": 65.0, "k1": 40.0, "k2": 10.0, "k3": 4.0,
                 "gamma1": 40.0, "gamma2": 700.0, "gamma3": 4000.0, "gamma4": 1000.0}
        merged = {**paper, **values}
        return cls(k=tuple(float(merged[f"k{i}"]) for i in range(4)),
                   gamma=tuple(float(merged[f"gamma{i + 1}"]) for i in range(4)))

    def with_k0(self, k0: float) -> "FlexGains":
        return FlexGains(k=(k0, *self.k[1:]), gamma=self.gamma)


def flex_lambda(g: FlexGains) -> np.ndarray:
    """Coefficients of lambda(s) of (39), highest power first."""
    k0, k1, k2, k3 = g.k
    g1, g2, g3, g4 = g.gamma
    return np.array([1.0, g1, g2, g3, g4 + k1 * g1 + k2 * g2 + k3 * g3,
                     k0 * g1 + k1 * g2 + k2 * g3 + k3 * g4, k0 * g2 + k1 * g3 + k2 * g4,
                     k0 * g3 + k1 * g4, k0 * g4])


def flex_observer_polynomial(g: FlexGains) -> np.ndarray:
    """D(s) = s^4 + g1 s^3 + g2 s^2 + g3 s + g4."""
    return np.array([1.0, *g.gamma])


def spectral_abscissa(coefficients: Sequence[float]) -> float:
    """Largest real part of the roots (negative: Hurwitz)."""
    return float(np.max(np.roots(coefficients).real))


def flex_is_hurwitz(g: FlexGains) -> bool:
    return spectral_abscissa(flex_lambda(g)) < 0.0


def flex_ultimate_amplitude(g: FlexGains, amplitude: float = 0.5, omega: float = 1.0) -> float:
    """Steady amplitude of e for q_d = offset + amplitude sin(omega t) (q_m'''' = amplitude omega^4 sin)."""
    s = 1j * omega
    return float(amplitude * omega ** 4 * abs(np.polyval(flex_observer_polynomial(g), s)
                                              / np.polyval(flex_lambda(g), s)))


def flex_k0_stability_limit(g: FlexGains, upper: float = 1e7, tolerance: float = 1e-9) -> float | None:
    """The k0 at which lambda(s) stops being Hurwitz, searched upward from the given gains' k0
    (None if it stays Hurwitz up to `upper`). Bisection on the sign of the spectral abscissa."""
    lo = g.k[0]
    if not flex_is_hurwitz(g):
        raise ValueError(f"lambda(s) is not Hurwitz at k0 = {lo}: no stable range to extend")
    hi = lo
    while flex_is_hurwitz(g.with_k0(hi)):
        if hi >= upper:
            return None
        hi = min(upper, max(2 * hi, hi + 1.0))
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if flex_is_hurwitz(g.with_k0(mid)):
            lo = mid
        else:
            hi = mid
        if hi - lo <= tolerance * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


@dataclasses.dataclass(frozen=True)
class FlexReport:
    gains: FlexGains
    roots: np.ndarray
    hurwitz: bool
    k0_limit: float | None
    ultimate_amplitude: float | None              # the largest over the joints (n = 1: the 1-DOF figure)
    warnings: tuple[str, ...]
    ultimate_amplitudes: tuple[float | None, ...] = ()   # per joint (n joints, Assumption 4: same lambda(s))
    note: str | None = None                       # where the linear map of the 1-DOF analysis does not apply


LINEAR_MAP_NOTE_N = ("n > 1: lambda(s) is the same for every joint (gains k I, gamma I, Assumption 4), but the slave "
                     "observer (23)-(24) evaluates M and N at q_s, not at q^, so its error dynamics are not linear "
                     "and the map -D/lambda from the master's fourth derivative to e is an approximation per joint, "
                     "not a bound (flex2 defaults: measured ultimate amplitudes within 10 % of it)")


def flex_report(g: FlexGains, amplitude: float | Sequence[float] = 0.5, omega: float | Sequence[float] = 1.0,
                joints: int = 1, higher: Sequence[Sequence[float]] = ()) -> FlexReport:
    """§7 checks; amplitude, omega per joint of the master's q_d,j = offset_j + a_j sin(w_j t) (scalars: all).
    higher: per joint the amplitudes a_2, a_3, ... of sin(k w_j t) (generated masters); the ultimate amplitude is
    then the superposition bound sum_k |a_k| (k w)^4 |D(jkw) / lambda(jkw)| of the linear map."""
    amplitudes = [float(a) for a in np.broadcast_to(np.asarray(amplitude, dtype=float), (joints,))]
    omegas = [float(w) for w in np.broadcast_to(np.asarray(omega, dtype=float), (joints,))]
    higher = list(higher) or [()] * joints
    roots = np.roots(flex_lambda(g))
    hurwitz = bool(np.max(roots.real) < 0)
    warnings: list[str] = []
    limit = None
    if hurwitz:
        limit = flex_k0_stability_limit(g)
    else:
        warnings.append(f"lambda(s) of (39) is not Hurwitz: max Re(root) = {np.max(roots.real):.4g}; "
                        "the synchronization error diverges")
    if spectral_abscissa(flex_observer_polynomial(g)) >= 0:
        warnings.append("D(s) = s^4 + g1 s^3 + g2 s^2 + g3 s + g4 is not Hurwitz: observer (21) alone is unstable")
    per_joint = tuple(abs(flex_ultimate_amplitude(g, a, w))
                      + sum(abs(flex_ultimate_amplitude(g, ak, k * w)) for k, ak in enumerate(more, start=2))
                      if hurwitz else None for a, w, more in zip(amplitudes, omegas, higher))
    return FlexReport(gains=g, roots=roots, hurwitz=hurwitz, k0_limit=limit,
                      ultimate_amplitude=max(per_joint) if hurwitz else None, warnings=tuple(warnings),
                      ultimate_amplitudes=per_joint,
                      note=LINEAR_MAP_NOTE_N if joints > 1 else None)


def format_flex_report(report: FlexReport) -> str:
    g = report.gains
    lines = ["Flexible-joint slave controller (§7)",
             f"  gains      k0..k3 = {', '.join(f'{x:g}' for x in g.k)};  gamma1..4 = "
             f"{', '.join(f'{x:g}' for x in g.gamma)}",
             "  lambda(s) of (39): roots"]
    for r in sorted(report.roots, key=lambda z: (z.real, z.imag)):
        lines.append(f"    {r.real:+12.6f} {r.imag:+12.6f}j")
    lines.append(f"  Hurwitz    {'yes' if report.hurwitz else 'NO'}")
    if report.k0_limit is not None:
        lines.append(f"  stability limit in k0 (other gains fixed): k0 < {report.k0_limit:.6g}")
    if len(report.ultimate_amplitudes) > 1:
        for j, a in enumerate(report.ultimate_amplitudes, start=1):
            if a is not None:
                lines.append(f"  joint {j}: predicted ultimate amplitude of e (linear map -D/lambda): {a:.6g} rad")
    elif report.ultimate_amplitude is not None:
        lines.append(f"  predicted ultimate amplitude of e (linear map -D/lambda): {report.ultimate_amplitude:.6g} rad")
    if report.note:
        lines.append(f"  NOTE: {report.note}")
    lines += [f"  WARNING: {w}" for w in report.warnings]
    return "\n".join(lines)


# ---------------------------------------------------------------- rigid joint (seed rigid_master_slave_coordination)
#
# Linearized closed loop of plant (1) (no friction), controller (2), observers (4), (6) and estimates (8)
# around a configuration: slave at rest at q_s = q_m = q0, master at rest, the controller's model equal to
# the plant. At rest C(q, .) terms are products of two small velocities (zero to first order) and g_s
# cancels g exactly, so with M0 = M(q0) and deviations from the equilibrium, state
#     x = [dq_s, dq_s', e_hat, ed_hat, dqs_hat, qsd_hat]      (6n, joint blocks of n)
# and y = dq_s = e (q_m fixed), e~ = y - e_hat, e~q = y - qs_hat:
#     e_hat'  = ed_hat + Lp1 e~
#     ed_hat' = -M0^-1 (Kd ed_hat + Kp e_hat) + Lp2 e~
#     qs_hat' = qsd_hat + Lp1 e~q
#     qsd_hat'= -M0^-1 (Kd ed_hat + Kp y) + Lp2 e~q
#     tau     = M0 qmdd_hat - Kd ed_hat - Kp y,   qmdd_hat = -(M0^-1 Kp + Lp2) e~ + Lp2 e~q
#     M0 dq_s'' = tau
# Sampled at the communication step h (as the FMUs do): tau computed at t_n and held, plant and observers
# each advanced with RK4 (plant_substeps, controller_substeps steps), measurements held. Inside a step the
# held g_s(q_s(t_n)) no longer cancels g(q(t)): with G = dg/dq(q0) the plant there is
#     M0 dq'' = tau + G dq(t_n) - G dq(t)
# (in continuous time G cancels exactly; at 2 kHz its effect on the map is ~1e-6, but it is there).


@dataclasses.dataclass(frozen=True)
class RigidGains:
    Kp: tuple[float, ...]
    Kd: tuple[float, ...]
    Lp1: tuple[float, ...]
    Lp2: tuple[float, ...]

    @classmethod
    def from_parameters(cls, values: dict[str, float], n: int) -> "RigidGains":
        """From FMU parameter names Kp[i], Kd[i], Lp1[i], Lp2[i] (i = 1..n); every one must be there."""
        def vector(name: str) -> tuple[float, ...]:
            missing = [f"{name}[{i}]" for i in range(1, n + 1) if f"{name}[{i}]" not in values]
            if missing:
                raise KeyError(f"missing gain {missing[0]}")
            return tuple(float(values[f"{name}[{i}]"]) for i in range(1, n + 1))
        return cls(vector("Kp"), vector("Kd"), vector("Lp1"), vector("Lp2"))

    @property
    def n(self) -> int:
        return len(self.Kp)


def _controller_matrices(M0: np.ndarray, g: RigidGains):
    """The linear controller: c' = Ac c + Bc y, tau = Cc c + Dc y, c = [e_hat, ed_hat, qs_hat, qsd_hat]."""
    n = g.n
    Minv = np.linalg.inv(M0)
    Kp, Kd, L1, L2 = (np.diag(v) for v in (g.Kp, g.Kd, g.Lp1, g.Lp2))
    I, Z = np.eye(n), np.zeros((n, n))
    Ac = np.block([[-L1, I, Z, Z],
                   [-Minv @ Kp - L2, -Minv @ Kd, Z, Z],
                   [Z, Z, -L1, I],
                   [Z, -Minv @ Kd, -L2, Z]])
    Bc = np.vstack([L1, L2, L1, -Minv @ Kp + L2])
    qmdd_c = np.hstack([Minv @ Kp + L2, Z, -L2, Z])        # qmdd_hat = qmdd_c c + qmdd_y y
    qmdd_y = -(Minv @ Kp + L2) + L2
    Cc = M0 @ qmdd_c - np.hstack([Z, Kd, Z, Z])
    Dc = M0 @ qmdd_y - Kp
    return Ac, Bc, Cc, Dc


def _plant_matrices(M0: np.ndarray, G: np.ndarray | None = None):
    """x_p = [dq, dq'], x_p' = Ap x_p + Bp u (C = 0 at rest); u = tau - g + g(q0), linearized: tau_lin - G dq."""
    n = len(M0)
    I, Z = np.eye(n), np.zeros((n, n))
    Minv = np.linalg.inv(M0)
    stiffness = Z if G is None else -Minv @ G
    return np.block([[Z, I], [stiffness, Z]]), np.vstack([Z, Minv])


def rigid_loop_matrix(M0: np.ndarray, g: RigidGains) -> np.ndarray:
    """Continuous-time closed loop x' = A x, x = [dq_s, dq_s', e_hat, ed_hat, dqs_hat, qsd_hat]."""
    M0 = np.asarray(M0, dtype=float)
    Ac, Bc, Cc, Dc = _controller_matrices(M0, g)
    Ap, Bp = _plant_matrices(M0)
    n = g.n
    S = np.hstack([np.eye(n), np.zeros((n, n))])               # y = dq_s
    return np.block([[Ap + Bp @ Dc @ S, Bp @ Cc], [Bc @ S, Ac]])


def rk4_hold_matrices(A: np.ndarray, B: np.ndarray, h: float, substeps: int = 1):
    """RK4 for x' = A x + B u, u held over h, `substeps` steps: x(h) = Phi x(0) + Gamma u."""
    d = h / substeps
    Z = d * A
    I = np.eye(len(A))
    R = I + Z + Z @ Z / 2 + Z @ Z @ Z / 6 + Z @ Z @ Z @ Z / 24
    P = I + Z / 2 + Z @ Z / 6 + Z @ Z @ Z / 24
    Phi, Gamma = I, np.zeros_like(B, dtype=float)
    for _ in range(substeps):
        Phi, Gamma = R @ Phi, R @ Gamma + d * P @ B
    return Phi, Gamma


def rigid_sampled_map(M0: np.ndarray, g: RigidGains, h: float, plant_substeps: int = 1,
                      controller_substeps: int = 1, G: np.ndarray | None = None) -> np.ndarray:
    """x_{n+1} = F x_n over one communication step (tau and measurements held, RK4);
    G = dg/dq at the configuration (None: gravity ignored inside the step)."""
    M0 = np.asarray(M0, dtype=float)
    n = g.n
    G = np.zeros((n, n)) if G is None else np.asarray(G, dtype=float)
    Ac, Bc, Cc, Dc = _controller_matrices(M0, g)
    Ap, Bp = _plant_matrices(M0, G)
    S = np.hstack([np.eye(n), np.zeros((n, n))])
    Phi_p, Gamma_p = rk4_hold_matrices(Ap, Bp, h, plant_substeps)
    Phi_c, Gamma_c = rk4_hold_matrices(Ac, Bc, h, controller_substeps)
    return np.block([[Phi_p + Gamma_p @ (Dc + G) @ S, Gamma_p @ Cc], [Gamma_c @ S, Phi_c]])


def dominant_joint(vector: np.ndarray, n: int) -> int:
    """The joint (1..n) whose components (over the six state blocks) carry most of an eigenvector."""
    weights = np.abs(np.asarray(vector).reshape(-1, n)) ** 2
    return int(np.argmax(weights.sum(axis=0))) + 1


@dataclasses.dataclass(frozen=True)
class RigidReport:
    family: str
    configuration: tuple[float, ...]
    gains: RigidGains
    step: float
    eigenvalues: np.ndarray              # of the continuous loop (6n)
    joints: tuple[int, ...]              # dominant joint of each eigenvalue
    spectral_radius: float               # of the sampled map at `step`
    warnings: tuple[str, ...]

    @property
    def stable(self) -> bool:
        return not self.warnings


def rigid_report(M0: np.ndarray, g: RigidGains, h: float, configuration: Sequence[float], family: str = "rigid",
                 plant_substeps: int = 1, controller_substeps: int = 1, G: np.ndarray | None = None) -> RigidReport:
    values, vectors = np.linalg.eig(rigid_loop_matrix(M0, g))
    joints = tuple(dominant_joint(vectors[:, i], g.n) for i in range(len(values)))
    sampled = rigid_sampled_map(M0, g, h, plant_substeps, controller_substeps, G)
    rho = float(np.max(np.abs(np.linalg.eigvals(sampled))))
    warnings = []
    if np.max(values.real) >= 0:
        warnings.append(f"the linearized continuous loop is not stable: max Re(eigenvalue) = {np.max(values.real):.4g}")
    if rho > 1.0:
        warnings.append(f"the sampled loop at h = {h:g} s (RK4) is unstable: spectral radius {rho:.6g} > 1")
    return RigidReport(family, tuple(float(x) for x in configuration), g, h, values, joints, rho, tuple(warnings))


def format_rigid_report(report: RigidReport) -> str:
    g = report.gains
    lines = [f"Rigid slave controller (2), (4), (6), (8): {report.family}, linearized at rest at "
             f"q_s = q_m = [{', '.join(f'{x:g}' for x in report.configuration)}]",
             "  (master at rest, the controller's model taken as the plant, no friction)"]
    for name in ("Kp", "Kd", "Lp1", "Lp2"):
        lines.append(f"  {name:<4} = [{', '.join(f'{x:g}' for x in getattr(g, name))}]")
    lines.append("  joint        Re            Im   (continuous-time eigenvalues of the loop)")
    order = sorted(range(len(report.eigenvalues)),
                   key=lambda i: (report.joints[i], report.eigenvalues[i].real, report.eigenvalues[i].imag))
    for i in order:
        z = report.eigenvalues[i]
        lines.append(f"  {report.joints[i]:>5} {z.real:+13.6g} {z.imag:+13.6g}j")
    lines.append(f"  spectral radius of the sampled loop (h = {report.step:g} s, RK4): {report.spectral_radius:.9f}")
    lines += [f"  WARNING: {w}" for w in report.warnings]
    return "\n".join(lines)


def arm2_mass_matrix(p: dict[str, float], q: Sequence[float]) -> np.ndarray:
    """M(q) of the planar 2-link arm (robots.md), parameters m1, m2, l1, lc1, lc2, I1, I2."""
    a1 = p["m1"] * p["lc1"] ** 2 + p["m2"] * (p["l1"] ** 2 + p["lc2"] ** 2) + p["I1"] + p["I2"]
    a2 = p["m2"] * p["l1"] * p["lc2"]
    a3 = p["m2"] * p["lc2"] ** 2 + p["I2"]
    c2 = np.cos(q[1])
    return np.array([[a1 + 2 * a2 * c2, a3 + a2 * c2], [a3 + a2 * c2, a3]])


def arm2_gravity_jacobian(p: dict[str, float], q: Sequence[float]) -> np.ndarray:
    """dg/dq of the planar 2-link arm (robots.md)."""
    a = (p["m1"] * p["lc1"] + p["m2"] * p["l1"]) * p["g0"]
    b = p["m2"] * p["lc2"] * p["g0"]
    s1, s12 = np.sin(q[0]), np.sin(q[0] + q[1])
    return np.array([[-a * s1 - b * s12, -b * s12], [-b * s12, -b * s12]])


def _rotation_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotation_minus_y(a: float) -> np.ndarray:
    """Rotation by a about -y: x -> (cos a, 0, sin a) (a > 0 lifts the arm)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])


def _cft4_bodies(p: dict[str, float], q: Sequence[float]):
    """(mass, centre of mass in the world, rotation body -> world, body inertia, angular-velocity Jacobian)
    of the carriage (q1 along x), turret (q2 about z), upper arm (q4 about -y) and forearm + tool (q5)."""
    q1, q2, q4, q5 = q
    base = np.array([q1, 0.0, p["shoulder_height"]])
    r2, r4 = _rotation_z(q2), _rotation_z(q2) @ _rotation_minus_y(q4)
    r5 = r4 @ _rotation_minus_y(q5)
    m5t = p["m5"] + p["m_tool"]
    c5t = (p["m5"] * p["c5"] + p["m_tool"] * p["l5"]) / m5t
    i5t = p["I5"] + p["m5"] * (p["c5"] - c5t) ** 2 + p["m_tool"] * (p["l5"] - c5t) ** 2
    z_axis, bend_axis = np.array([0.0, 0.0, 1.0]), r2 @ np.array([0.0, -1.0, 0.0])
    none = np.zeros(3)
    elbow = base + r4 @ np.array([p["l4"], 0.0, 0.0])
    return [
        (p["m1"], np.array([q1, 0.0, 0.0]), np.eye(3), np.zeros(3), np.column_stack([none] * 4)),
        (p["m2"], base + r2 @ np.array([p["c2"], 0.0, 0.0]), r2, np.full(3, p["I2"]),
         np.column_stack([none, z_axis, none, none])),
        (p["m4"], base + r4 @ np.array([p["c4"], 0.0, 0.0]), r4, np.array([0.0, p["I4"], p["I4"]]),
         np.column_stack([none, z_axis, bend_axis, none])),
        (m5t, elbow + r5 @ np.array([c5t, 0.0, 0.0]), r5, np.array([0.0, i5t, i5t]),
         np.column_stack([none, z_axis, bend_axis, bend_axis])),
    ]


def _numerical_jacobian(function, q: Sequence[float], eps: float = 1e-6) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    columns = []
    for i in range(len(q)):
        dq = np.zeros_like(q)
        dq[i] = eps
        columns.append((np.asarray(function(q + dq)) - np.asarray(function(q - dq))) / (2 * eps))
    return np.array(columns).T


def cft4_mass_matrix(p: dict[str, float], q: Sequence[float]) -> np.ndarray:
    """M(q) of the cft4 surrogate: sum over bodies of m Jv^T Jv + Jw^T R I R^T Jw, plus the reflected
    rotor inertias motor_inertia[i] gear_ratio[i]^2 on the diagonal (velocity Jacobians by central differences)."""
    M = np.diag([p[f"motor_inertia[{i}]"] * p[f"gear_ratio[{i}]"] ** 2 for i in range(1, 5)])
    for k, (mass, _, rotation, inertia, jw) in enumerate(_cft4_bodies(p, q)):
        jv = _numerical_jacobian(lambda x, k=k: _cft4_bodies(p, x)[k][1], q)
        M += mass * jv.T @ jv + jw.T @ rotation @ np.diag(inertia) @ rotation.T @ jw
    return M


def cft4_gravity(p: dict[str, float], q: Sequence[float]) -> np.ndarray:
    """g(q) = dV/dq, V = sum of m g0 z_com."""
    return _numerical_jacobian(lambda x: [sum(m * p["g0"] * c[2] for m, c, *_ in _cft4_bodies(p, x))], q)[0]


def cft4_gravity_jacobian(p: dict[str, float], q: Sequence[float]) -> np.ndarray:
    return _numerical_jacobian(lambda x: cft4_gravity(p, x), q, eps=1e-5)


# model identifier of a rigid slave controller -> (joints, M(q), dg/dq(q)) from its parameters
RIGID_CONTROLLERS = {"Arm2SlaveController": (2, arm2_mass_matrix, arm2_gravity_jacobian),
                     "Cft4SlaveController": (4, cft4_mass_matrix, cft4_gravity_jacobian)}
FLEX_CONTROLLERS = ("Flex1SlaveController", "Flex2SlaveController", "Cft4FlexSlaveController")


# ---------------------------------------------------------------- from a scenario (`orchestrator tune`)

@dataclasses.dataclass(frozen=True)
class TunedInstance:
    instance: str
    model: str
    report: FlexReport | RigidReport
    prediction: str | None = None    # generated robots: predicted ultimate |e| per joint and the loop's margin
    substeps: int | None = None      # --propose for a generated robot: the controller's n_substeps that goes with it

    @property
    def stable(self) -> bool:
        return self.report.hurwitz if isinstance(self.report, FlexReport) else self.report.stable

    def format(self) -> str:
        body = format_flex_report(self.report) if isinstance(self.report, FlexReport) \
            else format_rigid_report(self.report)
        return f"[{self.instance}] {self.model}\n{body}" + (f"\n{self.prediction}" if self.prediction else "")


def merged_parameters(instance) -> dict[str, object]:
    """The FMU's start values of its parameters, overwritten by the scenario's values."""
    values = {v.name: v.start for v in instance.description.variables.values()
              if v.causality == "parameter" and v.start is not None}
    values.update(instance.parameters)
    return values


def tune_scenario(scenario, overrides: Sequence[str] = (), propose: bool = False) -> list[TunedInstance]:
    """Every slave controller of the scenario (found by FMU model name) checked with its merged parameters;
    propose: rigid controllers get proposed gains (propose_rigid_gains) instead of their own, checked alike."""
    scenario = apply_overrides(scenario, list(overrides))    # a copy: the scenario given is not changed
    system, problems = _build_system(scenario)
    if problems:
        raise ValidationError(problems)
    step = scenario.step
    tuned = []
    for inst in system.instances.values():
        model = inst.description.model_identifier
        if model in FLEX_CONTROLLERS or (_is_chain_controller(inst) and "gamma1" in inst.description.variables):
            report = _flex_instance_report(system, inst)
            if propose and _chain_trajectory(system, inst) is not None:    # generated robot: the designed gains
                report = _flex_instance_report(system, inst, _flex_chain_design(system, inst, step).gains)
            tuned.append(TunedInstance(inst.name, model, report, _flex_chain_prediction(system, inst, report, step)))
        elif model in RIGID_CONTROLLERS or _is_chain_controller(inst):
            report = _rigid_instance_report(system, inst, step, scenario.file, propose)
            substeps = None
            if propose and _chain_trajectory(system, inst) is not None:    # generated robot: designed gains
                design = _chain_design(system, inst, step)
                substeps = design.controller_substeps
                model_q = _chain_model(inst)
                report = rigid_report(model_q.mass_matrix(report.configuration), design.slave, step,
                                      report.configuration, report.family,
                                      plant_rk4_steps(merged_parameters(_driver_instance(
                                          system, f"{inst.name}.q_s[1]")), step), substeps,
                                      model_q.gravity_jacobian(report.configuration))
            tuned.append(TunedInstance(inst.name, model, report, _chain_prediction(system, inst, report, step,
                                                                                   substeps), substeps))
    if not tuned:
        known = ", ".join([*FLEX_CONTROLLERS, *RIGID_CONTROLLERS])
        raise ScenarioError(str(scenario.file), "instances", f"no slave controller to tune (looked for FMUs {known})")
    return tuned


def _is_chain_controller(inst) -> bool:
    """A slave controller generated from a URDF (`orchestrator robot build`): it carries the chain parameters."""
    return inst.description.model_identifier.endswith("SlaveController") and "joint_type[1]" in {
        v.name for v in inst.description.variables.values()}


def _chain_functions(values: dict[str, object]):
    """(n, M(params, q), dg/dq(params, q)) of a generated controller's own model, from the C chain numerics."""
    chain = chain_values_from_parameters(values)
    n = len(chain["mass"])

    def model_of(p):
        return ChainModel(chain_values_from_parameters(p), float(p.get("g0", 9.81)))
    return n, lambda p, q: model_of(p).mass_matrix(q), lambda p, q: model_of(p).gravity_jacobian(q)


def _driver_instance(system, destination: str):
    source = system.drivers().get(destination)
    return system.instances[source.partition(".")[0]] if source else None


def _joint_value(values: dict, name: str, j: int, default: float) -> float:
    """Element j (1-based) of a vector parameter: FMI 2 scalar name `name[j]`, a scenario list, or a scalar."""
    if f"{name}[{j}]" in values:
        return float(values[f"{name}[{j}]"])
    value = values.get(name, default)
    return float(value[j - 1]) if isinstance(value, (list, tuple)) else float(value)


def _joint_count(inst) -> int:
    """Joints of a slave controller: its FMI 2 scalar inputs q_m[i], or the length of an FMI 3 array start."""
    variables = inst.description.variables
    count = sum(1 for name in variables if name.startswith("q_m["))
    if count:
        return count
    start = getattr(variables.get("q_hat0"), "start", None)
    return len(start) if isinstance(start, (list, tuple)) else 1


def _flex_instance_report(system, inst, gains: FlexGains | None = None) -> FlexReport:
    """§7 checks of a flexible controller with its merged parameters (or the given gains)."""
    values = merged_parameters(inst)
    gains = gains or FlexGains.from_parameters({k: float(values[k]) for k in (*(f"k{i}" for i in range(4)),
                                                                              *(f"gamma{i}" for i in range(1, 5)))
                                                if k in values})
    joints = _joint_count(inst)
    master = _driver_instance(system, f"{inst.name}.q_m[1]")
    amplitudes, omegas, higher = [0.5] * joints, [1.0] * joints, []
    if master is not None:
        master_values = merged_parameters(master)
        if "traj_omega" in master_values:   # generated master: offset + sum_k a_k sin(k w t)
            amplitudes = [_joint_value(master_values, "traj_a1", j, 0.0) for j in range(1, joints + 1)]
            omegas = [float(master_values["traj_omega"])] * joints
            higher = [[_joint_value(master_values, f"traj_a{k}", j, 0.0) for k in (2, 3)]
                      for j in range(1, joints + 1)]
        else:
            amplitudes = [_joint_value(master_values, "q_d_amplitude", j, 0.5) for j in range(1, joints + 1)]
            omegas = [_joint_value(master_values, "q_d_omega", j, 1.0) for j in range(1, joints + 1)]
    return flex_report(gains, amplitudes, omegas, joints, higher)


def _rigid_instance_report(system, inst, step: float, file, propose: bool = False) -> RigidReport:
    values = merged_parameters(inst)
    n, mass_matrix, gravity_jacobian = RIGID_CONTROLLERS.get(inst.description.model_identifier) \
        or _chain_functions(values)
    try:
        gains = RigidGains.from_parameters(values, n)
    except KeyError as e:
        raise ScenarioError(str(file), f"instances.{inst.name}", f"cannot tune: {e.args[0]}") from None
    plant = _driver_instance(system, f"{inst.name}.q_s[1]")
    if plant is None:
        raise ScenarioError(str(file), f"instances.{inst.name}",
                            "cannot tune: no plant drives q_s (the configuration q0 is the plant's)")
    plant_values = merged_parameters(plant)
    q0 = [float(plant_values[f"q0[{i}]"]) for i in range(1, n + 1)]
    model = {k: float(v) for k, v in values.items() if not isinstance(v, bool)}
    if propose:   # the proposal's own report, linearized at the same configuration
        plant_substeps = plant_rk4_steps(plant_values, step)
        gains, _ = propose_rigid_gains(mass_matrix(model, q0), step, gravity_jacobian(model, q0),
                                       plant_substeps=plant_substeps)
    return rigid_report(mass_matrix(model, q0), gains, step, q0, inst.description.model_identifier,
                        plant_rk4_steps(plant_values, step), int(values.get("n_substeps", 1)),
                        gravity_jacobian(model, q0))


def _chain_model(inst) -> ChainModel:
    cv = merged_parameters(inst)
    return ChainModel(chain_values_from_parameters(cv), float(cv.get("g0", 9.81)))


def _chain_trajectory(system, inst):
    """(traj dict, omega, configurations, amplitudes) of the harmonic master driving a generated controller, or None."""
    if not _is_chain_controller(inst):
        return None
    master = _driver_instance(system, f"{inst.name}.q_m[1]")
    if master is None or _driver_instance(system, f"{inst.name}.q_s[1]") is None or \
            "traj_omega" not in merged_parameters(master):
        return None
    mv = merged_parameters(master)
    n = _joint_count(inst)
    traj = {k: [_joint_value(mv, k, j, 0.0) for j in range(1, n + 1)]
            for k in ("traj_offset", "traj_a1", "traj_a2", "traj_a3")}
    omega = float(mv["traj_omega"])
    period = 2 * math.pi / max(omega, 1e-9)
    configurations = [np.asarray(traj["traj_offset"]) + sum(np.asarray(traj[f"traj_a{k}"]) * math.sin(k * omega * x)
                                                            for k in (1, 2, 3)) for x in np.arange(6) * period / 6]
    tt = np.linspace(0, period, 720, endpoint=False)
    amp = [max(abs(sum(traj[f"traj_a{k}"][j] * math.sin(k * omega * x) for k in (1, 2, 3))) for x in tt) or 1e-12
           for j in range(n)]
    return traj, omega, configurations, amp


def _chain_design(system, inst, step: float) -> ArmDesign:
    """design_arm_gains for a generated controller: its own model along the master's trajectory, the plant's
    friction."""
    traj, omega, configurations, amp = _chain_trajectory(system, inst)
    pv = merged_parameters(_driver_instance(system, f"{inst.name}.q_s[1]"))
    n = len(amp)
    model = _chain_model(inst)
    lin = [(model.mass_matrix(q), model.gravity_jacobian(q)) for q in configurations]
    bv = [_joint_value(pv, "Bv", j, 0.0) for j in range(1, n + 1)]
    bf = [_joint_value(pv, "Bf1", j, 0.0) for j in range(1, n + 1)]
    return design_arm_gains(lin, lin, step, 5e-4, omega, [traj[f"traj_a{k}"] for k in (1, 2, 3)], amp, bv, bf,
                            plant_substeps=plant_rk4_steps(pv, step))


def _chain_prediction(system, inst, report: RigidReport, step: float, substeps: int | None = None) -> str | None:
    """For a generated controller driven by a harmonic master (traj_omega): the predicted ultimate |e| per joint of
    the report's gains (predict_rigid along the master's trajectory, the controller's model, the plant's Bv, Bf1)
    and the sampled loop's step margin; None for other controllers."""
    found = _chain_trajectory(system, inst)
    if found is None:
        return None
    traj, omega, configurations, amp = found
    pv, cv = merged_parameters(_driver_instance(system, f"{inst.name}.q_s[1]")), merged_parameters(inst)
    n = report.gains.n
    model = _chain_model(inst)
    bv = [_joint_value(pv, "Bv", j, 0.0) for j in range(1, n + 1)]
    bf = [_joint_value(pv, "Bf1", j, 0.0) for j in range(1, n + 1)]
    p = predict_rigid([(model.mass_matrix(q), model.gravity_jacobian(q)) for q in configurations], report.gains, step,
                      omega, [traj[f"traj_a{k}"] for k in (1, 2, 3)], bv, bf, plant_rk4_steps(pv, step),
                      substeps or int(cv.get("n_substeps", 1)))
    lines = ["  predicted ultimate |e| along the master's trajectory (linear, sampled; motion + Coulomb friction):"]
    lines += [f"    joint {j + 1}: {p.ultimate[j]:.4g} rad = {100 * p.ultimate[j] / amp[j]:.2f} % of its amplitude "
              f"{amp[j]:.4g}" for j in range(n)]
    lines.append(f"  sampled loop stable up to h = {p.stable_step:.3g} s (margin x{p.stable_step / step:.2f} of the "
                 f"step {step:g} s)")
    return "\n".join(lines)


def _flex_chain_design(system, inst, step: float) -> "FlexDesign":
    """design_flex_gains for a generated flexible controller: its own model (M(q) along the master's trajectory, K,
    J, B), tau_max as the effort limits, the slave's start offset (q_hat0 - the trajectory's offset); the trajectory's
    own torque is not known here (0)."""
    traj, omega, configurations, amp = _chain_trajectory(system, inst)
    cv = merged_parameters(inst)
    n = len(amp)
    model = _chain_model(inst)

    def vector(name: str, default: float = 0.0) -> list[float]:
        return [_joint_value(cv, name, j, default) for j in range(1, n + 1)]
    return design_flex_gains(amp, omega, step, [model.mass_matrix(q) for q in configurations], vector("K", 1.0),
                             vector("J", 1.0), vector("B"), vector("tau_max"),
                             np.subtract(vector("q_hat0"), traj["traj_offset"]))


def _flex_chain_prediction(system, inst, report: FlexReport, step: float) -> str | None:
    """For a generated flexible controller driven by a harmonic master: the predicted ultimate |e| per joint as a
    share of its amplitude and the sampled error loop's step margin (flex_sampled_radius, the FMU's n_substeps)."""
    found = _chain_trajectory(system, inst)
    if found is None or not report.hurwitz:
        return None
    amp = found[3]
    substeps = max(1, int(merged_parameters(inst).get("n_substeps", 1)))
    stable = largest_stable(lambda s: flex_sampled_radius(report.gains, s, substeps), step)
    lines = ["  predicted ultimate |e| along the master's trajectory (linear map -D/lambda):"]
    lines += [f"    joint {j + 1}: {u:.4g} rad = {100 * u / amp[j]:.2f} % of its amplitude {amp[j]:.4g}"
              for j, u in enumerate(report.ultimate_amplitudes)]
    lines.append(f"  sampled error loop (20)-(21) stable up to h = {stable:.3g} s (margin x{stable / step:.2f} of the "
                 f"step {step:g} s)")
    return "\n".join(lines)


def plant_rk4_steps(plant_values: dict, step: float) -> int:
    """RK4 steps of a plant per communication step: ceil(step / max_step) internal steps (the FMUs' internal
    rate, none when the plant has no max_step) of n_substeps each."""
    internal = 1
    max_step = plant_values.get("max_step")
    if isinstance(max_step, (int, float)) and max_step > 0:
        internal = max(1, math.ceil(step / float(max_step) * (1 - 1e-9)))
    return internal * int(plant_values.get("n_substeps", 1))


# ---------------------------------------------------------------- proposed gains (hand-written rigid controllers)

def propose_rigid_gains(M0: np.ndarray, h: float, G: np.ndarray | None = None, omega: float = 20.0,
                        observer_ratio: float = 2.0, plant_substeps: int = 1) -> tuple[RigidGains, RigidReport]:
    """Gains (2), (4), (6) for a robot with mass matrix M0 (and dg/dq G) at rest, per joint from the diagonal:
    Kp = M_ii omega^2, Kd = 2 M_ii omega (critically damped joint), observers Lp1 = 2 w_o, Lp2 = w_o^2 with
    w_o = observer_ratio * omega. omega is halved until the sampled linearized loop at step h (RK4) has spectral
    radius < 1 and the continuous loop is stable; the report of the accepted gains is returned with them."""
    M0 = np.asarray(M0, dtype=float)
    diag = np.diag(M0)
    q0 = tuple(0.0 for _ in diag)
    for _ in range(30):
        w_o = observer_ratio * omega
        gains = RigidGains(tuple(float(x) for x in diag * omega ** 2), tuple(float(x) for x in 2 * diag * omega),
                           tuple(2 * w_o for _ in diag), tuple(w_o ** 2 for _ in diag))
        report = rigid_report(M0, gains, h, q0, "proposed", plant_substeps, 1, G)
        if report.stable:
            return gains, report
        omega /= 2
    raise ValueError("no stable gains found (the mass matrix may be badly conditioned)")


# ---------------------------------------------------------------- gains for any arm (issue 25)
#
# Designed on the robot's linearization at several configurations along the master's trajectory (full M(q) and
# dg/dq, the URDF viscous friction Bv in the plant, the sampled loops at their real periods), per joint:
#   slave (2), (4), (6): Kp = m w^2, Kd = 2 m w, observers Lp1 = 2 w_o, Lp2 = w_o^2,
#                        w_o = min(OBSERVER_RATIO w, OBSERVER_STEP / h);
#   master PID:          Kp = 2 m w^2, Kd = 2.5 m w, Ki = 0.5 m w^3 (poles -w, -w, -w/2 of m s^3 + Kd s^2 + ...);
# m = the largest M_jj along the trajectory, w from the bandwidth floor, raised to the minimum stiffness that holds
# the joint's Coulomb friction Bf1 to FRICTION_SHARE of the target (Kp >= Bf1 / (share target A_j)), then raised
# per joint until the predicted ultimate |e_j| <= target A_j, as long as both sampled loops keep the step margin
# (still stable at STEP_MARGIN x their period) and the slave's the gain margin (stable with GAIN_MARGIN x Kp).
# The predicted ultimate |e| of the slave (linear, superposition):
#   sum_k |H(e^{i k w h}) a_k|_j  (master harmonics a_k sin(k w t), H: q_m -> e of the sampled loop)
#   + sum_l ||h_jl||_1 Bf1_l      (Coulomb friction as a bounded torque disturbance, h: impulse response d -> e)
# maximized over the configurations.

TARGET = 0.03             # predicted ultimate |e_j| <= 3 % of the joint's amplitude
FRICTION_SHARE = 0.5      # share of that budget the Coulomb friction may take
STEP_MARGIN = 1.5         # the sampled loops stay stable at 1.5 x their period
GAIN_MARGIN = 2.0         # and the slave's with every Kp doubled (the paper's claim: a higher Kp, a smaller e)
OBSERVER_RATIO = 2.0
OBSERVER_STEP = 0.25      # observer bandwidth w_o <= 0.25 / h (sampled measurements; the controller's own RK4)
SLAVE_OMEGA = 20.0        # bandwidth floor [rad/s] of the slave controller
MASTER_OMEGA = 30.0       # and of the master's PID
RAISE = 1.3               # bandwidth factor per design iteration


def _controller_io_matrices(M0: np.ndarray, g: RigidGains):
    """The controller of _controller_matrices with its two inputs apart: c' = Ac c + Be e + Bq q_s,
    tau = Cc c + De e + Dq q_s (e = q_s - q_m)."""
    n = g.n
    Minv = np.linalg.inv(M0)
    Kp, Kd, L1, L2 = (np.diag(v) for v in (g.Kp, g.Kd, g.Lp1, g.Lp2))
    Z = np.zeros((n, n))
    Ac, _, Cc, _ = _controller_matrices(M0, g)
    Be = np.vstack([L1, L2, Z, -Minv @ Kp])
    Bq = np.vstack([Z, Z, L1, L2])
    De = -2 * Kp - M0 @ L2
    Dq = M0 @ L2
    return Ac, Be, Bq, Cc, De, Dq


def rigid_io_map(M0: np.ndarray, g: RigidGains, h: float, plant_substeps: int = 1, controller_substeps: int = 1,
                 G: np.ndarray | None = None, Bv: Sequence[float] | None = None):
    """The sampled loop with the master's position w = dq_m and a torque disturbance d on the plant as inputs:
    x+ = F x + Bw w + Bd d, e = Ce x - w (x = [dq_s, dq_s', e_hat, ed_hat, qs_hat, qsd_hat], inputs held over h).
    Bv: viscous friction of the plant (not in the controller's model)."""
    M0 = np.asarray(M0, dtype=float)
    n = g.n
    G = np.zeros((n, n)) if G is None else np.asarray(G, dtype=float)
    Ac, Be, Bq, Cc, De, Dq = _controller_io_matrices(M0, g)
    Ap, Bp = _plant_matrices(M0, G)
    if Bv is not None:
        Ap[n:, n:] -= np.linalg.inv(M0) @ np.diag(np.asarray(Bv, dtype=float))
    S = np.hstack([np.eye(n), np.zeros((n, n))])
    Phi_p, Gamma_p = rk4_hold_matrices(Ap, Bp, h, plant_substeps)
    Phi_c, Gamma_c = rk4_hold_matrices(Ac, np.hstack([Be, Bq]), h, controller_substeps)
    Ge, Gq = Gamma_c[:, :n], Gamma_c[:, n:]
    F = np.block([[Phi_p + Gamma_p @ (De + Dq + G) @ S, Gamma_p @ Cc], [(Ge + Gq) @ S, Phi_c]])
    Bw = np.vstack([-Gamma_p @ De, -Ge])
    Bd = np.vstack([Gamma_p, np.zeros((4 * n, n))])
    Ce = np.hstack([np.eye(n), np.zeros((n, 5 * n))])
    return F, Bw, Bd, Ce


def _spectral_radius(F: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(F))))


def impulse_l1(F: np.ndarray, B: np.ndarray, C: np.ndarray, tolerance: float = 1e-5, limit: int = 200000,
               chunk: int = 32) -> np.ndarray:
    """sum_k |C F^k B| elementwise (the l1 norm of the impulse response of x+ = F x + B u, y = C x): the largest
    |y_i| a disturbance |u_l| <= 1 can cause. In chunks: W = [C; C F; ...; C F^(chunk-1)] times F^(chunk j) B."""
    p = C.shape[0]
    rows, power = [C], np.eye(len(F))
    for _ in range(chunk - 1):
        power = power @ F
        rows.append(C @ power)
    W, step = np.vstack(rows), power @ F
    X = B.copy()
    total = np.zeros((p, B.shape[1]))
    first = float(np.max(np.abs(X))) or 1.0
    for _ in range(0, limit, chunk):
        total += np.abs(W @ X).reshape(chunk, p, -1).sum(axis=0)
        X = step @ X
        if float(np.max(np.abs(X))) <= tolerance * first:
            break
    return total


def harmonic_response(F, Bw, Ce, h: float, omega: float, harmonics: Sequence[Sequence[float]]) -> np.ndarray:
    """sum_k |e_j| of the sampled loop driven by w = a_k sin(k omega t) (k = 1, 2, ...; a_k per joint)."""
    out = np.zeros(Ce.shape[0])
    eye = np.eye(len(F))
    for k, a in enumerate(harmonics, start=1):
        a = np.asarray(a, dtype=float)
        if not np.any(a):
            continue
        z = np.exp(1j * k * omega * h)
        out += np.abs(Ce @ np.linalg.solve(z * eye - F, Bw @ a) - a)
    return out


@dataclasses.dataclass(frozen=True)
class RigidPrediction:
    ultimate: np.ndarray            # predicted ultimate |e| per joint (max over the configurations)
    harmonic: np.ndarray            # of which the master's motion
    friction: np.ndarray            # and the Coulomb friction
    spectral_radius: float          # largest over the configurations, at h
    stable_step: float              # smallest over the configurations: the first step where the radius reaches 1


def largest_stable(radius, h: float, upper: float = 64.0) -> float:
    """The smallest step s >= h of radius(s) >= 1 (bisection to 1 %), upper x h when none below; 0 if unstable at h."""
    if radius(h) >= 1.0:
        return 0.0
    lo, hi = h, h
    while radius(hi) < 1.0:
        lo, hi = hi, 2 * hi
        if hi > upper * h:
            return upper * h
    while hi - lo > 0.01 * lo:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if radius(mid) < 1.0 else (lo, mid)
    return lo


def predict_rigid(models: Sequence[tuple[np.ndarray, np.ndarray]], g: RigidGains, h: float, omega: float,
                  harmonics: Sequence[Sequence[float]], Bv=None, Bf1=None, plant_substeps: int = 1,
                  controller_substeps: int = 1, margin: bool = True) -> RigidPrediction:
    """The slave loop's predicted ultimate |e| per joint and its sampled stability over the configurations
    (M0, G) of `models`."""
    n = g.n
    Bf1 = np.zeros(n) if Bf1 is None else np.asarray(Bf1, dtype=float)
    harm, fric = np.zeros(n), np.zeros(n)
    rho, step = 0.0, math.inf
    for M0, G in models:
        F, Bw, Bd, Ce = rigid_io_map(M0, g, h, plant_substeps, controller_substeps, G, Bv)
        r = _spectral_radius(F)
        rho = max(rho, r)
        if r >= 1.0:
            return RigidPrediction(np.full(n, math.inf), np.full(n, math.inf), np.full(n, math.inf), r, 0.0)
        harm = np.maximum(harm, harmonic_response(F, Bw, Ce, h, omega, harmonics))
        if np.any(Bf1):
            fric = np.maximum(fric, impulse_l1(F, Bd, Ce) @ Bf1)
        if margin:
            def radius(s, M0=M0, G=G):
                return _spectral_radius(rigid_io_map(M0, g, s, max(1, math.ceil(plant_substeps * s / h - 1e-9)),
                                                     controller_substeps, G, Bv)[0])
            step = min(step, largest_stable(radius, h))
    return RigidPrediction(harm + fric, harm, fric, rho, step)


def pid_sampled_map(M0: np.ndarray, Kp, Kd, Ki, T: float, plant_substeps: int = 1, G=None, Bv=None) -> np.ndarray:
    """The master's sampled PID loop about a held q_d: x = [dq, dq', I], tau = -Kp dq - Kd dq' + Ki I held over T,
    I+ = I - T dq (src_c/rigid/pid.c), plant M0 dq'' = tau - G dq - Bv dq' by RK4."""
    M0 = np.asarray(M0, dtype=float)
    n = len(M0)
    G = np.zeros((n, n)) if G is None else np.asarray(G, dtype=float)
    Ap, Bp = _plant_matrices(M0, G)
    if Bv is not None:
        Ap[n:, n:] -= np.linalg.inv(M0) @ np.diag(np.asarray(Bv, dtype=float))
    Phi, Gamma = rk4_hold_matrices(Ap, Bp, T, plant_substeps)
    K = np.hstack([np.diag(Kp), np.diag(Kd)])
    S = np.hstack([np.eye(n), np.zeros((n, n))])
    return np.block([[Phi - Gamma @ K, Gamma @ np.diag(Ki)], [-T * S, np.eye(n)]])


def pid_stable_step(models, Kp, Kd, Ki, T: float, plant_substeps: int = 1, Bv=None) -> tuple[float, float]:
    """(largest spectral radius at T, smallest first unstable period) of the master's sampled PID loop."""
    rho, step = 0.0, math.inf
    for M0, G in models:
        rho = max(rho, _spectral_radius(pid_sampled_map(M0, Kp, Kd, Ki, T, plant_substeps, G, Bv)))
        step = min(step, largest_stable(lambda s, M0=M0, G=G: _spectral_radius(pid_sampled_map(
            M0, Kp, Kd, Ki, s, max(1, math.ceil(plant_substeps * s / T - 1e-9)), G, Bv)), T))
    return rho, step


def rk4_substeps(models, Bv, h: float, limit: float = 1.0) -> int:
    """RK4 steps per internal step h so that the plant's own fastest mode (M^-1 Bv, M^-1 dg/dq) has |lambda| dt <=
    limit (RK4 is stable to 2.78; a stiff viscous wrist of 1e-4 kg m^2 and 2 N m s/rad has 2e4 1/s)."""
    fastest = 0.0
    for M0, G in models:
        n = len(M0)
        Ap, _ = _plant_matrices(M0, G)
        Ap[n:, n:] -= np.linalg.inv(M0) @ np.diag(np.asarray(Bv, dtype=float))
        fastest = max(fastest, float(np.max(np.abs(np.linalg.eigvals(Ap)))))
    return max(1, math.ceil(fastest * h / limit))


@dataclasses.dataclass(frozen=True)
class ArmDesign:
    slave: RigidGains
    pid: dict[str, tuple[float, ...]]
    prediction: RigidPrediction
    amplitude: np.ndarray
    target: float
    pid_radius: float
    pid_stable_step: float
    plant_substeps: int
    master_substeps: int
    warnings: tuple[str, ...]
    controller_substeps: int = 1


def controller_rk4_steps(models, g: RigidGains, h: float, limit: float = 1.0, most: int = 8) -> int:
    """RK4 steps per communication step of the slave controller's observers (4), (6) so that their fastest mode
    (the continuous controller matrix Ac with the full M^-1) has |lambda| dt <= limit; at most `most`."""
    fastest = max(float(np.max(np.abs(np.linalg.eigvals(_controller_matrices(M0, g)[0])))) for M0, _ in models)
    return int(min(most, max(1, math.ceil(fastest * h / limit))))


def _slave_gains(m: np.ndarray, w: np.ndarray, h: float) -> RigidGains:
    wo = np.minimum(OBSERVER_RATIO * w, OBSERVER_STEP / h)
    return RigidGains(tuple(float(x) for x in m * w ** 2), tuple(float(x) for x in 2 * m * w),
                      tuple(float(x) for x in 2 * wo), tuple(float(x) for x in wo ** 2))


def _pid_gains(m: np.ndarray, w: np.ndarray) -> dict[str, tuple[float, ...]]:
    return {"Kp": tuple(float(x) for x in 2 * m * w ** 2), "Kd": tuple(float(x) for x in 2.5 * m * w),
            "Ki": tuple(float(x) for x in 0.5 * m * w ** 3)}


def design_arm_gains(slave_models, master_models, h: float, servo_period: float, omega: float,
                     harmonics: Sequence[Sequence[float]], amplitude: Sequence[float], Bv, Bf1,
                     names: Sequence[str] | None = None, target: float = TARGET,
                     plant_substeps: int = 1, master_substeps: int = 1) -> ArmDesign:
    """Slave and master gains of a generated robot (see the text above); models: (M0, G) at configurations along
    the trajectory. The best gains found are returned with warnings naming the joints that miss the target.
    The torque limits are left to the trajectory (it needs at most a share of them, posture.py) and to the
    controllers' clamp: a large initial error saturates the slave's torque for a moment, which the observers,
    given the clamped torque (fmus/shared/torque_limit.md), ride out."""
    amplitude = np.asarray(amplitude, dtype=float)
    Bv, Bf1 = np.asarray(Bv, dtype=float), np.asarray(Bf1, dtype=float)
    n = len(amplitude)
    names = list(names or [str(i + 1) for i in range(n)])
    goal = target * amplitude
    # slave
    m = np.max([np.diag(M0) for M0, _ in slave_models], axis=0)
    w = np.full(n, SLAVE_OMEGA)
    friction_w = np.sqrt(Bf1 / np.maximum(FRICTION_SHARE * goal, 1e-12) / m)
    w = np.maximum(w, friction_w)
    best, capped, single = None, np.zeros(n, dtype=bool), False
    for _ in range(60):
        g = _slave_gains(m, w, h)
        cs = controller_rk4_steps(slave_models, g, h)
        p = predict_rigid(slave_models, g, h, omega, harmonics, Bv, Bf1, plant_substeps, cs, margin=False)
        doubled = dataclasses.replace(g, Kp=tuple(GAIN_MARGIN * k for k in g.Kp))
        stable = p.spectral_radius < 1.0 and all(
            _spectral_radius(rigid_io_map(M0, g, STEP_MARGIN * h, math.ceil(STEP_MARGIN * plant_substeps), cs, G,
                                          Bv)[0]) < 1.0 and
            _spectral_radius(rigid_io_map(M0, doubled, h, plant_substeps, cs, G, Bv)[0]) < 1.0
            for M0, G in slave_models)
        if not stable:
            if best is None:       # even the floor is unstable: lower every bandwidth
                w = w / RAISE
                continue
            if single:             # raising the worst joint alone fails: it stays where it was
                capped[worst] = True
            single = True
            w = best[1].copy()
            p = best[2]
        else:
            best = (g, w.copy(), p)
        miss = (p.ultimate > goal) & ~capped
        if not np.any(miss):
            break
        if single:
            worst = int(np.argmax(np.where(miss, p.ultimate / goal, 0.0)))
            w[worst] *= RAISE
        else:
            w = np.where(miss, w * RAISE, w)
    if best is None:
        raise ValueError("no stable slave gains found (the mass matrix may be badly conditioned)")
    g, w, _ = best
    cs = controller_rk4_steps(slave_models, g, h)
    p = predict_rigid(slave_models, g, h, omega, harmonics, Bv, Bf1, plant_substeps, cs)
    warnings = []
    for i in np.flatnonzero(p.ultimate > goal):
        reason = ("the Coulomb friction" if p.friction[i] > p.harmonic[i] else "the master's motion")
        warnings.append(f"joint '{names[i]}': predicted ultimate |e| {p.ultimate[i]:.3g} above {target:.0%} of its "
                        f"amplitude {amplitude[i]:.3g} (mostly {reason}); a higher bandwidth would make the sampled "
                        f"loop at h = {h:g} s lose its stability margin (x{STEP_MARGIN:g} of the step, "
                        f"x{GAIN_MARGIN:g} of Kp)")
    # master PID
    mm = np.max([np.diag(M0) for M0, _ in master_models], axis=0)
    wm = np.maximum(np.full(n, MASTER_OMEGA), np.sqrt(Bf1 / np.maximum(FRICTION_SHARE * goal, 1e-12) / (2 * mm)))
    for _ in range(60):
        pid = _pid_gains(mm, wm)
        ok = all(_spectral_radius(pid_sampled_map(M0, pid["Kp"], pid["Kd"], pid["Ki"], STEP_MARGIN * servo_period,
                                                  master_substeps, G, Bv)) < 1.0 for M0, G in master_models)
        if ok:
            break
        wm = wm / 1.1
    else:
        raise ValueError("no stable master PID gains found")
    rho_m, step_m = pid_stable_step(master_models, pid["Kp"], pid["Kd"], pid["Ki"], servo_period, master_substeps, Bv)
    return ArmDesign(g, pid, p, amplitude, target, rho_m, step_m, plant_substeps, master_substeps, tuple(warnings),
                     cs)


def format_arm_design(d: ArmDesign, names: Sequence[str], h: float, servo_period: float) -> str:
    lines = [f"gains designed along the trajectory (target: predicted ultimate |e| <= {d.target:.0%} of each joint's "
             "amplitude):",
             "  joint                 amplitude   predicted |e|  (motion, friction)      %     Kp slave    Kp master"]
    for i, name in enumerate(names):
        p = d.prediction
        lines.append(f"  {name:<20} {d.amplitude[i]:10.4g} {p.ultimate[i]:14.4g}  ({p.harmonic[i]:.3g}, "
                     f"{p.friction[i]:.3g}) {100 * p.ultimate[i] / d.amplitude[i]:9.2f} {d.slave.Kp[i]:12.5g} "
                     f"{d.pid['Kp'][i]:12.5g}")
    lines.append(f"  slave loop (2), (4), (6) sampled at h = {h:g} s: spectral radius "
                 f"{d.prediction.spectral_radius:.6f}, stable up to h = {d.prediction.stable_step:.3g} s (margin "
                 f"x{d.prediction.stable_step / h:.2f}; RK4 steps: controller {d.controller_substeps}, plant "
                 f"{d.plant_substeps} per step; stable with Kp x{GAIN_MARGIN:g})")
    lines.append(f"  master PID sampled at {servo_period:g} s: spectral radius {d.pid_radius:.6f}, stable up to "
                 f"{d.pid_stable_step:.3g} s (margin x{d.pid_stable_step / servo_period:.2f})")
    lines += [f"  WARNING: {w}" for w in d.warnings]
    return "\n".join(lines)


FLEX_TARGET = 0.03        # flexible family: predicted ultimate |e_j| <= 3 % of the joint's amplitude
FLEX_BANDWIDTH = 2.0      # and the closed loop's slowest root at least 2 1/s (the start settles in the first period)
FLEX_ROOTS = (1.0, 1.3, 1.6, 1.9, 3.0, 3.5, 4.0, 4.5)   # roots of lambda(s) at -w x these: distinct (a repeated
# root splits by the perturbation's 4th root under sampling), the last four (the observer's) 3 x faster
FLEX_ROOT_STEP = 0.2      # |fastest root of lambda(s)| x h <= 0.2 (the sampled controller, RK4)


def place_flex_gains(coefficients: Sequence[float]) -> FlexGains:
    """k0..k3, gamma1..gamma4 whose lambda(s) of (39) is the given monic degree-8 polynomial (highest power first).
    gamma1..3 are its s^7..s^5 coefficients; given gamma4 the s^3..s^0 ones fix k0..k3 one by one, and the s^4 one
    leaves a scalar equation in gamma4 (bisection over its sign changes; the first solution with every gain
    positive is taken). ValueError when there is none."""
    c = np.asarray(coefficients, dtype=float)
    if c.shape != (9,) or c[0] != 1.0:
        raise ValueError("place_flex_gains: a monic polynomial of degree 8 expected")
    g1, g2, g3 = (float(x) for x in c[1:4])

    def ks(g4: float) -> tuple[float, float, float, float]:
        k0 = c[8] / g4
        k1 = (c[7] - k0 * g3) / g4
        k2 = (c[6] - k0 * g2 - k1 * g3) / g4
        return float(k0), float(k1), float(k2), float((c[5] - k0 * g1 - k1 * g2 - k2 * g3) / g4)

    def residual(g4: float) -> float:
        _, k1, k2, k3 = ks(g4)
        return g4 + k1 * g1 + k2 * g2 + k3 * g3 - c[4]
    grid = np.logspace(-6, 16, 2000) * max(1.0, abs(c[8]) ** 0.5)
    values = np.array([residual(x) for x in grid])
    for i in np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:])):
        lo, hi = float(grid[i]), float(grid[i + 1])
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if np.sign(residual(mid)) == np.sign(residual(lo)) else (lo, mid)
        g = FlexGains(k=ks(0.5 * (lo + hi)), gamma=(g1, g2, g3, 0.5 * (lo + hi)))
        if min(g.k) > 0 and min(g.gamma) > 0:
            return g
    raise ValueError("no positive k0..k3, gamma1..gamma4 give this lambda(s)")


def flex_error_matrices(g: FlexGains):
    """The linear synchronization-error loop of one joint under the exact linearization (q_s'''' = v by (17), the
    link/rotor observers (23)-(24) converged): x = [e, e', e'', e''', e^, w1, w2, w3], v = a x of (20) with the
    observer (21); x' = A x + Bw q_m''''. Its characteristic polynomial is lambda(s) of (39)."""
    k0, k1, k2, k3 = g.k
    g1, g2, g3, g4 = g.gamma
    through = k3 * g3 + k2 * g2 + k1 * g1        # the e~ = e - e^ terms of (20)
    a = np.array([-through, 0.0, 0.0, 0.0, through - k0, -k1, -k2, -k3])
    A = np.zeros((8, 8))
    A[0, 1] = A[1, 2] = A[2, 3] = 1.0
    A[3] = a
    for r, gain in enumerate((g1, g2, g3, g4)):
        A[4 + r, 0], A[4 + r, 4] = gain, -gain
        if r < 3:
            A[4 + r, 5 + r] = 1.0
    Bw = np.zeros(8)
    Bw[3] = -1.0
    return A, Bw, a


def _hold(A: np.ndarray, B: np.ndarray, h: float):
    """Exact discretization of x' = A x + B u, u held over h."""
    from scipy.linalg import expm
    m = B.shape[1]
    big = expm(np.block([[A, B], [np.zeros((m, len(A) + m))]]) * h)
    return big[:len(A), :len(A)], big[:len(A), len(A):]


def flex_sampled_radius(g: FlexGains, h: float, substeps: int = 8) -> float:
    """Spectral radius of the error loop sampled at h as the FMU runs it: v from the samples, held over the step
    (as the torque is); the observer (21) integrated over the step (RK4, `substeps`) seeing e(t_k) + s w1(s) at s
    into the step (flex_slave_step extrapolates the sample with the observer's own estimate of e')."""
    A, _, a = flex_error_matrices(g)
    phi_p, gam_p = _hold(np.eye(4, k=1), np.eye(4)[:, 3:4], h)     # e..e''' integrators, v enters e''''
    Ao, Bo = A[4:, 4:], A[4:, 0]

    def rate(s: float) -> np.ndarray:                 # d/ds [x_c, e_k] with e seen = e_k + s w1
        out = np.zeros((5, 5))
        out[:4, :4] = Ao
        out[:4, 1] += s * Bo
        out[:4, 4] = Bo
        return out
    d, X = h / substeps, np.eye(5)
    for i in range(substeps):
        s0 = i * d
        k1 = rate(s0) @ X
        k2 = rate(s0 + d / 2) @ (X + d / 2 * k1)
        k3 = rate(s0 + d / 2) @ (X + d / 2 * k2)
        k4 = rate(s0 + d) @ (X + d * k3)
        X = X + d / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    F = np.zeros((8, 8))
    F[:4, :4] = phi_p
    F[:4] += gam_p @ a[None, :]
    F[4:, 4:] = X[:4, :4]
    F[4:, 0] = X[:4, 4]
    return _spectral_radius(F)


def flex_transient_peaks(g: FlexGains) -> np.ndarray:
    """max |e'|, |e''|, |e''''| of the error loop from e(0) = 1 (the slave's start offset), the rest 0 (modal
    solution on a grid of a tenth of the fastest time constant over 12 slowest ones; distinct roots)."""
    A, _, _ = flex_error_matrices(g)
    roots, vectors = np.linalg.eig(A)
    span = 12.0 / float(np.min(np.abs(roots.real)))
    t = np.arange(0.0, span, min(0.1 / float(np.max(np.abs(roots))), span / 400))
    x = ((vectors * np.exp(np.outer(t, roots))[:, None, :]) @ np.linalg.solve(vectors, np.eye(8)[0])).real
    return np.max(np.abs(np.column_stack([x[:, 1], x[:, 2], x @ A[3]])), axis=0)


def flex_peak_torque(g: FlexGains, masses: Sequence[np.ndarray], K, J, B, offset, need) -> np.ndarray:
    """Per joint: need (the trajectory's own torque) + the start transient of the linearized slave,
    tau ~ (M + J) e'' + J K^-1 M e'''' + B e' (tau = K (theta - q) + B theta' + J theta'' of (2) with
    K (theta - q) = M q'' + N of (1)), e_k(t) = offset_k phi(t) of the error loop, M(q) over the configurations."""
    p1, p2, p4 = flex_transient_peaks(g)
    K, J, B, offset = (np.asarray(x, dtype=float) for x in (K, J, B, offset))
    out = np.zeros(len(K))
    for M in masses:
        m = np.abs(np.asarray(M)) @ np.abs(offset)
        out = np.maximum(out, (m + J * np.abs(offset)) * p2 + J / K * m * p4 + B * np.abs(offset) * p1)
    return np.asarray(need, dtype=float) + out


@dataclasses.dataclass(frozen=True)
class FlexDesign:
    gains: FlexGains
    report: FlexReport
    bandwidth: float                # w: the slowest root of lambda(s) is -w
    amplitude: np.ndarray
    target: float
    torque: np.ndarray              # predicted peak |tau_j| (the trajectory's + the start's transient)
    effort: np.ndarray
    spectral_radius: float          # of the sampled error loop at h
    stable_step: float
    warnings: tuple[str, ...]
    placed: bool = True             # False: given gains (--flex-gains paper), bandwidth = |slowest root|


def flex_root_gains(w: float) -> FlexGains:
    """The gains of lambda(s) = prod (s + r w), r in FLEX_ROOTS."""
    return place_flex_gains(np.poly(-w * np.asarray(FLEX_ROOTS)))


def design_flex_gains(amplitude: Sequence[float], omega: float, h: float, masses: Sequence[np.ndarray], K, J, B,
                      effort, offset, need=None, names: Sequence[str] | None = None,
                      target: float = FLEX_TARGET, fixed: FlexGains | None = None) -> FlexDesign:
    """§7 tuning of a generated robot by root placement, lambda(s) = prod (s + r w) (flex_root_gains): w
    raised from FLEX_BANDWIDTH in steps of 5 % until every joint's predicted ultimate |e_j| (the linear map
    -D/lambda) is at most target x its amplitude, while the sampled loop keeps its margin (fastest root x h <=
    FLEX_ROOT_STEP, stable at STEP_MARGIN x h) and every joint's predicted peak torque (flex_peak_torque: M(q)
    along the trajectory, the joint's K, J, B, the slave's start offset) stays within its effort limit. Gains are
    the same for every joint (Assumption 4), so the most demanding joint sets w and the most limited one caps it;
    warnings name the joints that miss. fixed: those gains instead (no search), predicted and checked alike."""
    amplitude = np.asarray(amplitude, dtype=float)
    n = len(amplitude)
    names = list(names or [str(i + 1) for i in range(n)])
    effort = np.asarray([e if e and e > 0 else math.inf for e in effort], dtype=float)
    if fixed is not None:
        return _flex_fixed_design(fixed, amplitude, omega, h, masses, K, J, B, effort, offset, need, names, target)
    need = np.zeros(n) if need is None else np.asarray(need, dtype=float)

    def limit(w: float) -> str | None:
        g = flex_root_gains(w)
        if max(FLEX_ROOTS) * w * h > FLEX_ROOT_STEP or flex_sampled_radius(g, STEP_MARGIN * h) >= 1.0:
            return (f"the sampled loop's margin at h = {h:g} s (fastest root x h <= {FLEX_ROOT_STEP:g}, stable at "
                    f"x{STEP_MARGIN:g} of the step)")
        over = np.flatnonzero(flex_peak_torque(g, masses, K, J, B, offset, need) > effort)
        return f"the effort limit of joint '{names[over[0]]}' ({effort[over[0]]:g})" if len(over) else None
    w, reason = FLEX_BANDWIDTH, limit(FLEX_BANDWIDTH)
    floor_fails = reason
    while reason is not None and w > 1e-3 * FLEX_BANDWIDTH:     # even the floor is too fast: lower w
        w /= 1.05
        reason = limit(w)
    while reason is None:
        report = flex_report(flex_root_gains(w), amplitude, omega, n)
        if np.all(np.asarray(report.ultimate_amplitudes) <= target * amplitude):
            break
        reason = limit(w * 1.05)
        if reason is None:
            w *= 1.05
    g = flex_root_gains(w)
    report = flex_report(g, amplitude, omega, n)
    warnings = [f"joint '{names[i]}': predicted ultimate |e| {u:.3g} above {target:.0%} of its amplitude "
                f"{amplitude[i]:.3g}: a faster lambda(s) would exceed {reason}"
                for i, u in enumerate(report.ultimate_amplitudes) if u is not None and u > target * amplitude[i]]
    if floor_fails:
        warnings.append(f"the bandwidth floor w = {FLEX_BANDWIDTH:g} 1/s exceeds {floor_fails}: w lowered to "
                        f"{w:.4g} 1/s (the start settles more slowly)")
    return FlexDesign(g, report, w, amplitude, target, flex_peak_torque(g, masses, K, J, B, offset, need), effort,
                      flex_sampled_radius(g, h), largest_stable(lambda s: flex_sampled_radius(g, s), h),
                      tuple(warnings))


def _flex_fixed_design(g: FlexGains, amplitude, omega, h, masses, K, J, B, effort, offset, need, names,
                       target) -> FlexDesign:
    n = len(amplitude)
    need = np.zeros(n) if need is None else np.asarray(need, dtype=float)
    report = flex_report(g, amplitude, omega, n)
    warnings = list(report.warnings)
    if not report.hurwitz:
        return FlexDesign(g, report, math.nan, amplitude, target, np.full(n, math.inf), effort, math.inf, 0.0,
                          tuple(warnings), placed=False)
    torque = flex_peak_torque(g, masses, K, J, B, offset, need)
    warnings += [f"joint '{names[i]}': predicted ultimate |e| {u:.3g} above {target:.0%} of its amplitude "
                 f"{amplitude[i]:.3g}" for i, u in enumerate(report.ultimate_amplitudes) if u > target * amplitude[i]]
    warnings += [f"joint '{names[i]}': predicted peak torque {torque[i]:.3g} above its effort limit {effort[i]:g}"
                 for i in np.flatnonzero(torque > effort)]
    slowest = float(np.min(np.abs(report.roots.real)))
    return FlexDesign(g, report, slowest, amplitude, target, torque, effort, flex_sampled_radius(g, h),
                      largest_stable(lambda s: flex_sampled_radius(g, s), h), tuple(warnings), placed=False)


def format_flex_design(d: FlexDesign, names: Sequence[str], h: float) -> str:
    head = (f"flexible gains by root placement: roots of lambda(s) at -w x ({', '.join(f'{r:g}' for r in FLEX_ROOTS)}"
            f"), w = {d.bandwidth:.4g} 1/s (target: predicted ultimate |e| <= {d.target:.0%} of each joint's "
            f"amplitude, w >= {FLEX_BANDWIDTH:g} 1/s)" if d.placed else
            f"flexible gains as given: slowest root of lambda(s) {-d.bandwidth:.4g} 1/s (target: predicted ultimate "
            f"|e| <= {d.target:.0%} of each joint's amplitude)")
    lines = [head,
             "  joint                 amplitude   predicted |e|       %   predicted peak |tau|   effort"]
    for i, name in enumerate(names):
        u = d.report.ultimate_amplitudes[i]
        lines.append(f"  {name:<20} {d.amplitude[i]:10.4g} {u:14.4g} {100 * u / d.amplitude[i]:7.2f} "
                     f"{d.torque[i]:22.4g} {d.effort[i]:8g}")
    lines.append(f"  error loop (20)-(21) sampled at h = {h:g} s (v held): spectral radius {d.spectral_radius:.6f}, "
                 f"stable up to h = {d.stable_step:.3g} s (margin x{d.stable_step / h:.2f})")
    lines += [f"  WARNING: {w}" for w in d.warnings]
    return "\n".join(lines)
