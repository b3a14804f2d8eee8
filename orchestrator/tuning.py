"""Gain-tuning checks of §7 (flexible joint) and of the rigid controller's linearized loop.

Pure functions over gains; `orchestrator tune SCENARIO` prints them as a table.
Flexible joint (seed flexible_joint_synchronization):
- lambda(s) of (39), the characteristic polynomial of A in (30), must be Hurwitz;
- for the 1-DOF example the synchronization error obeys E(s) = -D(s)/lambda(s) q_m''''(s),
  D(s) = s^4 + g1 s^3 + g2 s^2 + g3 s + g4, so q_m'''' = a w^4 sin(w t) gives the steady amplitude
  a w^4 |D(jw)/lambda(jw)| of e;
- with the other gains fixed there is a finite stability limit in k0.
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

    @property
    def stable(self) -> bool:
        return self.report.hurwitz if isinstance(self.report, FlexReport) else self.report.stable

    def format(self) -> str:
        body = format_flex_report(self.report) if isinstance(self.report, FlexReport) \
            else format_rigid_report(self.report)
        return f"[{self.instance}] {self.model}\n{body}"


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
            tuned.append(TunedInstance(inst.name, model, _flex_instance_report(system, inst)))
        elif model in RIGID_CONTROLLERS or _is_chain_controller(inst):
            tuned.append(TunedInstance(inst.name, model, _rigid_instance_report(system, inst, step, scenario.file,
                                                                                propose)))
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


def _flex_instance_report(system, inst) -> FlexReport:
    values = merged_parameters(inst)
    gains = FlexGains.from_parameters({k: float(values[k]) for k in (*(f"k{i}" for i in range(4)),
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


def plant_rk4_steps(plant_values: dict, step: float) -> int:
    """RK4 steps of a plant per communication step: ceil(step / max_step) internal steps (the FMUs' internal
    rate, none when the plant has no max_step) of n_substeps each."""
    internal = 1
    max_step = plant_values.get("max_step")
    if isinstance(max_step, (int, float)) and max_step > 0:
        internal = max(1, math.ceil(step / float(max_step) * (1 - 1e-9)))
    return internal * int(plant_values.get("n_substeps", 1))


# ---------------------------------------------------------------- proposed gains (generated robots)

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


def propose_pid_gains(M0: np.ndarray, omega: float = 30.0) -> dict[str, tuple[float, ...]]:
    """Master joint PID per joint placing the poles of M_ii s^3 + Kd s^2 + Kp s + Ki at -omega, -omega,
    -omega/2: Kd = 2.5 M_ii omega, Kp = 2 M_ii omega^2, Ki = 0.5 M_ii omega^3."""
    diag = np.diag(np.asarray(M0, dtype=float))
    return {"Kp": tuple(float(x) for x in 2 * diag * omega ** 2), "Kd": tuple(float(x) for x in 2.5 * diag * omega),
            "Ki": tuple(float(x) for x in 0.5 * diag * omega ** 3)}
