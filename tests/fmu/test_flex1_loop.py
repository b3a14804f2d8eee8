"""The three Flex1 FMUs in a minimal loop reproduce §8 of the flexible-joint paper (claims, not copied numbers)."""
import numpy as np
import pytest

from tests.fmu.loop import run_flex1

GAINS = dict(k=(65.0, 40.0, 10.0, 4.0), gamma=(40.0, 700.0, 4000.0, 1000.0))


def window(r, a, b):
    m = (r["time"] >= a) & (r["time"] <= b)
    return {key: value[m] for key, value in r.items()}


def linear_amplitude(k, g, amplitude=0.5, omega=1.0):
    """0.5 |D(j)/lambda(j)| of equations.md: E(s) = -D(s)/lambda(s) q_m''''(s), q_m'''' = 0.5 sin t."""
    k0, k1, k2, k3 = k
    g1, g2, g3, g4 = g
    lam = [1, g1, g2, g3, g4 + k1 * g1 + k2 * g2 + k3 * g3, k0 * g1 + k1 * g2 + k2 * g3 + k3 * g4,
           k0 * g2 + k1 * g3 + k2 * g4, k0 * g3 + k1 * g4, k0 * g4]
    d = [1, g1, g2, g3, g4]
    s = 1j * omega
    return amplitude * omega ** 4 * abs(np.polyval(d, s) / np.polyval(lam, s))


@pytest.fixture(scope="module")
def paper_run():
    return run_flex1(stop=40.0, record_every=10)


@pytest.mark.parametrize("fmi", [2, 3])
def test_bounded_synchronization_error(fmi):
    r = run_flex1(stop=30.0, fmi=fmi, record_every=20)
    initial = abs(r["e"][0])
    late = window(r, 20, 30)
    assert initial == pytest.approx(0.5, abs=1e-12)       # q_s(0) - q_m(0) = 0.5 - 1
    assert np.all(np.isfinite(r["e"]))
    assert abs(late["e"]).max() < 0.05 * initial            # bounded, small, after the transient


def test_ultimate_amplitude_matches_linear_prediction(paper_run):
    late = window(paper_run, 20, 40)
    amplitude = (late["e"].max() - late["e"].min()) / 2
    predicted = linear_amplitude(GAINS["k"], GAINS["gamma"])
    assert amplitude == pytest.approx(predicted, rel=0.05)


def test_estimation_errors_converge_to_a_sampling_bound():
    """q~, theta~ fall by more than 2 orders of magnitude; the residual is a sampling effect: O(h)."""
    residual = {}
    for h in (5e-4, 2.5e-4):
        r = run_flex1(stop=30.0, h=h, record_every=int(round(0.01 / h)))
        early, late = window(r, 0, 0.01), window(r, 20, 30)
        q_err0 = abs(early["q_s"] - early["q_hat"]).max()
        th_err0 = abs(early["theta_s"] - early["theta_hat"]).max()
        residual[h] = abs(late["q_s"] - late["q_hat"]).max()
        assert residual[h] < 0.01 * q_err0
        assert abs(late["theta_s"] - late["theta_hat"]).max() < 0.01 * th_err0
    assert residual[2.5e-4] == pytest.approx(residual[5e-4] / 2, rel=0.25)


def test_corollary_10_exponential_convergence_for_constant_setpoint():
    r = run_flex1(stop=30.0, params={"master.q_d_amplitude": 0.0}, record_every=20)
    peaks = [abs(window(r, a, a + 5)["e"]).max() for a in (10, 15, 20, 25)]
    for earlier, later in zip(peaks, peaks[1:]):
        assert later < 0.3 * earlier      # geometric decay, no ultimate bound
    late = window(r, 25, 30)
    assert abs(late["q_s"] - late["q_hat"]).max() < 1e-5


def test_held_torque_observer_variant_gives_a_larger_ultimate_error(paper_run):
    """equations.md: feeding observer (24) the held torque instead of the continuous-time law degrades e >10x."""
    held = run_flex1(stop=30.0, params={"controller.observer_held_torque": True}, record_every=20)
    e_cont = abs(window(paper_run, 20, 30)["e"]).max()
    e_held = abs(window(held, 20, 30)["e"]).max()
    assert np.isfinite(e_held)
    assert e_held > 10 * e_cont
