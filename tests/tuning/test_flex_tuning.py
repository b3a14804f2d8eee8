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


# ---------------------------------------------------------------- root placement (generated robots, issue 25)

def test_root_placement_recovers_the_paper_gains_from_their_lambda():
    """(39) solved back for k0..k3, gamma1..gamma4 from the §8 gains' own lambda(s): the §8 values."""
    from orchestrator.tuning import place_flex_gains
    g = place_flex_gains(flex_lambda(PAPER))
    assert np.allclose(g.k, PAPER.k, rtol=1e-9) and np.allclose(g.gamma, PAPER.gamma, rtol=1e-9)


def test_placed_gains_have_the_asked_roots_and_bad_input_is_refused():
    from orchestrator.tuning import FLEX_ROOTS, flex_root_gains, place_flex_gains
    for w in (0.5, 2.0, 7.0, 40.0):
        roots = np.sort(np.roots(flex_lambda(flex_root_gains(w))).real)
        assert np.allclose(roots, np.sort(-w * np.asarray(FLEX_ROOTS)), rtol=1e-6)
    with pytest.raises(ValueError, match="monic"):
        place_flex_gains([2.0, 1, 1, 1, 1, 1, 1, 1, 1])
    with pytest.raises(ValueError, match="no positive"):
        place_flex_gains(np.poly([1.0, -1, -2, -3, -4, -5, -6, -7]))   # a root in the right half-plane


def test_error_loop_is_lambda_with_the_map_minus_D_over_lambda():
    """The 8-state error loop used by the design: det(sI - A) = lambda(s) of (39), and its transfer from q_m'''' to
    e is -D(s)/lambda(s) of §7 (scipy's ss2tf)."""
    from scipy import signal

    from orchestrator.tuning import flex_error_matrices, flex_observer_polynomial, flex_root_gains
    for g in (PAPER, flex_root_gains(3.0)):
        A, Bw, _ = flex_error_matrices(g)
        num, den = signal.ss2tf(A, Bw[:, None], np.eye(8)[:1], np.zeros((1, 1)))
        assert np.allclose(den, flex_lambda(g), rtol=1e-7)
        assert np.allclose(num[0][-5:] / -flex_observer_polynomial(g), 1.0, rtol=1e-6)
        assert np.allclose(num[0][:-5], 0.0, atol=1e-6 * np.max(np.abs(num)))


def test_sampled_error_loop_tends_to_the_continuous_one():
    """As h -> 0 the sampled loop's radius tends to exp(h max Re lambda) (its first-order error is O(h^2))."""
    from orchestrator.tuning import flex_root_gains, flex_sampled_radius
    g = flex_root_gains(3.0)
    for h in (1e-6, 1e-5):
        assert flex_sampled_radius(g, h) == pytest.approx(np.exp(-3.0 * h), abs=50 * (3e3 * h) ** 2 * 1e-3)
    assert flex_sampled_radius(g, 0.1) > 1.0       # a tenth of a second: the observer's 13.5 1/s x h > 1


def test_design_meets_the_target_with_the_smallest_bandwidth_and_names_the_torque_limit():
    """On a 2-joint toy (diagonal M): every predicted ultimate |e| within 3 % of the amplitude and 5 % less bandwidth
    misses it; an effort limit below the start transient's torque caps w and is named."""
    from orchestrator.tuning import FLEX_TARGET, design_flex_gains, flex_root_gains
    args = dict(amplitude=[0.2, 0.1], omega=2 * np.pi * 0.2, h=5e-4, masses=[np.diag([2.0, 0.5])], K=[5e3, 5e3],
                J=[0.1, 0.1], B=[1.0, 1.0], offset=[0.05, 0.05], names=["a", "b"])
    d = design_flex_gains(effort=[100.0, 100.0], **args)
    assert not d.warnings and d.stable_step >= 1.5 * 5e-4
    assert all(u <= FLEX_TARGET * a for u, a in zip(d.report.ultimate_amplitudes, d.amplitude))
    slower = flex_report(flex_root_gains(d.bandwidth / 1.05), d.amplitude, args["omega"], 2)
    assert any(u > FLEX_TARGET * a for u, a in zip(slower.ultimate_amplitudes, d.amplitude))
    capped = design_flex_gains(effort=[100.0, 0.9 * d.torque[1]], **args)
    assert capped.bandwidth < d.bandwidth and np.all(capped.torque <= capped.effort)
    assert any("effort limit of joint 'b'" in w for w in capped.warnings), capped.warnings


def test_design_lowers_the_bandwidth_below_the_floor_when_the_torque_needs_it():
    from orchestrator.tuning import FLEX_BANDWIDTH, design_flex_gains
    d = design_flex_gains([0.2], 2 * np.pi * 0.2, 5e-4, [np.array([[50.0]])], [5e3], [0.1], [1.0], [30.0], [0.05])
    assert d.bandwidth < FLEX_BANDWIDTH and d.torque[0] <= 30.0
    assert any("w lowered to" in w for w in d.warnings), d.warnings
