"""The Flex2 FMUs (two-link flexible-joint arm, robots.md flex2) against the n-joint theory of the seed
flexible_joint_synchronization and an independent monolithic reference (tests/reference/flex2_monolithic.py:
sympy closed forms, scipy). Claims, not copied numbers: q'''' = v, the linear error ODE of (15), Corollary 10,
the linear prediction of the ultimate error, the k0 stability limit of lambda(s)."""
from __future__ import annotations

import pathlib
import re
import tempfile

import numpy as np
import pytest
from scipy.linalg import expm

from orchestrator.tuning import FlexGains, flex_k0_stability_limit, flex_ultimate_amplitude
from tests.fmu import fmus
from tests.fmu.loop import Fmu
from tests.reference import flex2_monolithic as ref
from tests.rigid.helpers import load, run

PAPER = FlexGains(k=(65.0, 40.0, 10.0, 4.0), gamma=(40.0, 700.0, 4000.0, 1000.0))
H = 5e-4


def window(memory, name: str, start: float, stop: float) -> np.ndarray:
    t = memory.time
    return np.asarray(memory[name])[(t >= start) & (t <= stop)]


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    return run("flex2", tmp_path_factory.mktemp("flex2"))


def test_master_tracking_error_follows_the_linear_error_ode():
    """With (9)-(12) every joint obeys q'''' = v exactly, so e = q - q_d obeys e'''' = -k3 e''' - k2 e'' - k1 e'
    - k0 e whatever M(q): e(t) = expm(A t) e(0) with e(0) = (0, -a w, 0, a w^3) (start at rest at q_d(0), the
    springs holding gravity). Faster gains than the default so the nonlinear arm moves far (0.5 rad)."""
    k = (16.0, 32.0, 24.0, 8.0)                       # (s + 2)^4
    a, w = (0.4, 0.3), (1.0, 0.7)
    A = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [-k[0], -k[1], -k[2], -k[3]]])
    with tempfile.TemporaryDirectory() as tmp:
        f = Fmu(fmus.archive("Flex2MasterRobot", 2), "master", pathlib.Path(tmp))
        for i, value in enumerate(k):
            f.set(f"k{i}m", value)
        f.enter_init()
        f.slave.exitInitializationMode()
        worst = 0.0
        for step in range(1, 8001):                   # 4 s
            f.slave.doStep(currentCommunicationPoint=(step - 1) * H, communicationStepSize=H)
            if step % 200 == 0:
                t = step * H
                for j in range(2):
                    e0 = np.array([0.0, -a[j] * w[j], 0.0, a[j] * w[j] ** 3])
                    predicted = (expm(A * t) @ e0)[0]
                    got = f.get(f"q[{j + 1}]") - f.get(f"q_ref[{j + 1}]")
                    worst = max(worst, abs(got - predicted))
        f.free()
    assert worst < 1e-8, worst


def test_loop_matches_the_independent_monolithic_reference(tmp_path):
    """First 2 s (the large transient, observers far off, |e| up to 2 rad): FMUs (RK4, one step per 0.5 ms)
    against the reference (DOP853 master, RK4 with 2 substeps for plant and observers). Tolerance 1e-7 rad on
    q and e, 1e-5 N.m on tau: integration-error level; measured differences 7e-9 rad, 1e-7 N.m."""
    memory, _ = run("flex2", tmp_path, stop_time=2.0)
    want = ref.simulate(ref.Flex2Setup(), 2.0, H)
    assert np.allclose(memory.time, want["time"])
    for name in ("master.q[1]", "master.q[2]", "slave.q[1]", "slave.q[2]", "controller.e[1]", "controller.e[2]"):
        assert np.max(np.abs(np.asarray(memory[name]) - want[name])) < 1e-7, name
    for name in ("controller.tau[1]", "controller.tau[2]"):
        assert np.max(np.abs(np.asarray(memory[name]) - want[name])) < 1e-5, name
    assert np.max(np.abs(want["controller.e[1]"])) > 0.5          # the comparison covers a large motion


def test_ultimate_error_per_joint_matches_the_linear_prediction(paper_run):
    """Last third: amplitude of e_j close to a_j w_j^4 |D(j w_j) / lambda(j w_j)| (equations.md §7), the map of
    the 1-DOF analysis; for n = 2 it is approximate (the slave observer (23)-(24) evaluates M, N at q_s, not q^),
    measured within 0.4 % (joint 1) and 5 % (joint 2)."""
    memory, summary = paper_run
    for j, (a, w) in enumerate(((0.4, 1.0), (0.3, 0.7))):
        e = window(memory, f"controller.e[{j + 1}]", 20.0, 30.0)
        amplitude = (e.max() - e.min()) / 2
        assert amplitude == pytest.approx(flex_ultimate_amplitude(PAPER, a, w), rel=0.15), j
        assert summary["metrics"]["joints"][j]["max_abs_error"] > 100 * np.max(np.abs(e))   # transient >> ultimate


def test_set_point_master_gives_exponential_synchronization(tmp_path):
    """Corollary 10 for n = 2: q_d constant, the master rests at q_d(0) and the synchronization error decays
    exponentially: the envelope falls by more than 10x per 5 s late in the run (measured 15x, 20x on joint 1)
    and ends below 1e-4 rad."""
    memory, _ = run("flex2", tmp_path, ["master.q_d_amplitude[1]=0", "master.q_d_amplitude[2]=0"], stop_time=25.0)
    for j in (1, 2):
        early = np.max(np.abs(window(memory, f"controller.e[{j}]", 10.0, 15.0)))
        mid = np.max(np.abs(window(memory, f"controller.e[{j}]", 15.0, 20.0)))
        late = np.max(np.abs(window(memory, f"controller.e[{j}]", 20.0, 25.0)))
        assert mid < early / 10 and late < mid / 10 and late < 1e-4, (j, early, mid, late)


def test_k0_beyond_the_stability_limit_diverges_and_is_reported(tmp_path):
    """lambda(s) of (39) loses Hurwitz at k0 = 85.5 (the §8 gains otherwise; the paper gives no limit): at
    1.05 x the limit the loop diverges (measured: the slave plant's thetad[1] passes the divergence bound 1e4 rad/s
    at t = 9.79 s, fmus/shared/divergence.h) and the orchestrator reports the failing FMU and variable instead of
    writing garbage; at 0.9 x the limit it runs the full 20 s, finite, slowly decaying.
    The divergence is shown without the torque limit (tau_max = 0): with its default the torque saturates instead
    (t = 9.04 s) and the loop stays finite."""
    from orchestrator.execution import run_scenario
    limit = flex_k0_stability_limit(PAPER)
    assert limit == pytest.approx(85.51, abs=0.01)
    scenario = load("flex2")
    scenario.stop_time = 20.0
    no_limit = ["controller.tau_max[1]=0", "controller.tau_max[2]=0", "controller.stuck_timeout=0"]
    result, _, _ = run_scenario(scenario, tmp_path / "beyond", [f"controller.k0={1.05 * limit}", *no_limit])
    assert not result.completed and result.time_reached < 20.0
    named = r"the solution diverged: \w+\[\d\] = [^\s,]+(, beyond| is not finite)"
    assert re.search(named, str(result.error)), result.error
    memory, _ = run("flex2", tmp_path / "below", [f"controller.k0={0.9 * limit}"], stop_time=20.0)
    e = np.asarray(memory["controller.e[1]"])
    assert np.all(np.isfinite(e))
    assert np.max(np.abs(window(memory, "controller.e[1]", 15.0, 20.0))) < np.max(np.abs(window(memory, "controller.e[1]", 5.0, 10.0)))
