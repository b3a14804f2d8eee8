"""§7 tuning checks against independent facts: Routh-Hurwitz by hand, a brute-force root scan, and the sampled FMU."""
import numpy as np
import pytest

from orchestrator.tuning import (FlexGains, flex_is_hurwitz, flex_k0_stability_limit, flex_lambda, flex_report,
                                 flex_ultimate_amplitude, format_flex_report)

PAPER = FlexGains(k=(65.0, 40.0, 10.0, 4.0), gamma=(40.0, 700.0, 4000.0, 1000.0))


def test_lambda_is_the_characteristic_polynomial_of_A_in_30():
    """(39) must equal det(sI - A) of the 8x8 matrix (30) for n = 1."""
    k0, k1, k2, k3 = PAPER.k
    g1, g2, g3, g4 = PAPER.gamma
    p1, p2 = k3 * g2 + k2 * g1 + k1, k3 * g1 + k2
    A = np.zeros((8, 8))
    for i in (0, 1, 2, 4, 5, 6):
        A[i, i + 1] = 1.0
    A[3] = [-k0, -k1, -k2, -k3, k0, p1, p2, k3]
    A[7] = [-k0, -k1, -k2, -k3, k0 - g4, p1 - g3, p2 - g2, k3 - g1]
    assert np.allclose(np.poly(A), flex_lambda(PAPER), rtol=1e-9)


def test_paper_gains_are_hurwitz_and_the_k0_limit_is_where_roots_cross():
    assert flex_is_hurwitz(PAPER)
    limit = flex_k0_stability_limit(PAPER)
    assert 65.0 < limit < np.inf
    below = np.max(np.roots(flex_lambda(PAPER.with_k0(limit * (1 - 1e-6)))).real)
    above = np.max(np.roots(flex_lambda(PAPER.with_k0(limit * (1 + 1e-6)))).real)
    assert below < 0 < above


def test_ultimate_amplitude_falls_with_k0_inside_the_stable_range():
    limit = flex_k0_stability_limit(PAPER)
    k0s = np.linspace(20.0, 0.99 * limit, 12)
    amplitudes = [flex_ultimate_amplitude(PAPER.with_k0(k)) for k in k0s]
    assert all(b < a for a, b in zip(amplitudes, amplitudes[1:]))


def test_report_warns_for_unstable_gains():
    report = flex_report(PAPER.with_k0(1e4))
    assert not report.hurwitz and report.k0_limit is None
    assert any("not Hurwitz" in w for w in report.warnings)
    assert "WARNING" in format_flex_report(report)


def test_unstable_start_cannot_extend_the_range():
    with pytest.raises(ValueError, match="not Hurwitz"):
        flex_k0_stability_limit(PAPER.with_k0(1e4))


def test_simulated_loop_confirms_the_k0_limit():
    """The sampled FMU loop stays bounded just below the computed limit and grows just above it (without the
    torque limit, which would bound it)."""
    from fmpy.fmi1 import FMICallException
    from tests.fmu.loop import run_flex1
    limit = flex_k0_stability_limit(PAPER)

    def late_over_early(k0):
        try:
            r = run_flex1(stop=40.0, params={"controller.k0": k0, "controller.tau_max[1]": 0.0}, record_every=40)
        except FMICallException:
            return np.inf                                 # the FMU reported divergence
        t, e = r["time"], r["e"]
        return np.abs(e[t > 35]).max() / np.abs(e[(t > 10) & (t < 15)]).max()

    assert late_over_early(0.9 * limit) < 2.0
    assert late_over_early(1.15 * limit) > 10.0
