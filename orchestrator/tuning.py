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
from collections.abc import Sequence

import numpy as np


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
    ultimate_amplitude: float | None
    warnings: tuple[str, ...]


def flex_report(g: FlexGains, amplitude: float = 0.5, omega: float = 1.0) -> FlexReport:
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
    return FlexReport(gains=g, roots=roots, hurwitz=hurwitz, k0_limit=limit,
                      ultimate_amplitude=flex_ultimate_amplitude(g, amplitude, omega) if hurwitz else None,
                      warnings=tuple(warnings))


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
    if report.ultimate_amplitude is not None:
        lines.append(f"  predicted ultimate amplitude of e (linear map -D/lambda): {report.ultimate_amplitude:.6g} rad")
    lines += [f"  WARNING: {w}" for w in report.warnings]
    return "\n".join(lines)
