"""flex1 (§8 of the flexible-joint paper) through the orchestrator and the real FMUs.

Compared with tests/reference/flex1_monolithic.py, an independent monolithic
numpy/scipy simulation of the whole loop written from equations.md.
"""
from __future__ import annotations

import numpy as np
import pytest

import flex1_monolithic as ref
from orchestrator.execution import run_scenario

STATES = ["master.q[1]", "master.qd[1]", "slave.q[1]", "slave.qd[1]", "slave.theta[1]", "slave.thetad[1]",
          "controller.e[1]", "controller.e_hat[1]", "controller.q_hat[1]", "controller.qd_hat[1]",
          "controller.theta_hat[1]", "controller.thetad_hat[1]"]
FAST = ["controller.tau[1]", "controller.w1[1]", "controller.w2[1]", "controller.w3[1]", "master.tau[1]"]


def run(scenario, tmp_path, overrides=(), stop_time=None, step=None, interval=None):
    if stop_time is not None:
        scenario.stop_time = stop_time
    if step is not None:
        scenario.step = step
    scenario.record_interval = interval
    result, memory, summary = run_scenario(scenario, tmp_path, list(overrides))
    assert result.completed, result.error
    return memory, summary


def worst_relative(memory, reference, names, stride=1):
    """max |ours - reference| / max(1, max |reference|) per signal."""
    out = {}
    for name in names:
        r = reference[name][::stride]
        out[name] = float(np.max(np.abs(memory[name] - r)) / max(1.0, np.max(np.abs(r))))
    return out


def test_flex1_reproduces_the_monolithic_reference(flex1, tmp_path):
    """Whole 30 s run of §8 vs the tight reference (RK4 with 4 substeps per 0.5 ms interval,
    master by DOP853 at rtol 1e-11).  Tolerance 1e-6 (relative to max(1, |signal|)): the FMUs'
    own RK4 at h = 0.5 ms is the only expected difference (measured ~2e-7 on slave.thetad)."""
    memory, _ = run(flex1, tmp_path, interval=1e-3)
    tight = ref.simulate(ref.Flex1Setup(), 30.0, 5e-4, substeps=4)
    errors = worst_relative(memory, tight, STATES + FAST, stride=2)
    assert max(errors.values()) < 1e-6, errors
    np.testing.assert_allclose(memory.time, tight["time"][::2], rtol=0, atol=1e-12)


def test_sampling_semantics_match_exactly(flex1, tmp_path):
    """Same discretization in the reference (one RK4 step per interval): then only rounding
    differs, so the sampling semantics (zero-order hold, feedthrough order, when tau is
    computed) are identical.  Tolerance 1e-8; a one-step ordering error gives ~1e-3."""
    memory, _ = run(flex1, tmp_path, stop_time=10.0)
    same = ref.simulate(ref.Flex1Setup(), 10.0, 5e-4, substeps=1)
    errors = worst_relative(memory, same, STATES + FAST)
    assert max(errors.values()) < 1e-8, errors


def test_held_torque_variant_matches_and_is_worse(flex1, tmp_path):
    """observer_held_torque = true: matches its own reference, and its ultimate error is more than
    ten times the continuous-time design's (equations.md, 'Known sensitivity')."""
    held, held_summary = run(flex1, tmp_path / "held", ["controller.observer_held_torque=true"], stop_time=30.0)
    same = ref.simulate(ref.Flex1Setup(observer_held_torque=True), 30.0, 5e-4, substeps=1)
    errors = worst_relative(held, same, STATES + FAST)
    assert max(errors.values()) < 1e-8, errors
    continuous = ref.simulate(ref.Flex1Setup(), 30.0, 5e-4, substeps=1)
    last_half = continuous["time"] >= 15.0
    ratio = held_summary["metrics"]["joints"][0]["max_abs_error_last_half"] / \
        np.max(np.abs(continuous["controller.e[1]"][last_half]))
    assert ratio > 10.0


def test_held_measurements_variant_matches_and_is_further_from_the_continuous_limit(flex1, tmp_path):
    """observer_held_measurements = true (q_m, q_s held inside the step instead of extrapolated with q^d, w1):
    matches its own reference; the default's ultimate error is nearer the continuous-time §7 prediction
    0.5 |E(j)| (measured excess 4.7e-5 against 8.7e-5 rad held)."""
    _, default_summary = run(flex1, tmp_path / "default", stop_time=30.0)
    held, held_summary = run(flex1, tmp_path / "held", ["controller.observer_held_measurements=true"],
                             stop_time=30.0)
    same = ref.simulate(ref.Flex1Setup(observer_held_measurements=True), 30.0, 5e-4, substeps=1)
    errors = worst_relative(held, same, STATES + FAST)
    assert max(errors.values()) < 1e-8, errors
    predicted = 0.5 * abs(ref.error_transfer(ref.Flex1Setup(), 1j))
    excess = [summary["metrics"]["joints"][0]["max_abs_error_last_half"] - predicted
              for summary in (default_summary, held_summary)]
    assert 0.0 < excess[0] < 0.75 * excess[1], excess


def test_claims_bounded_error_and_corollary_10(flex1, tmp_path):
    """§8 claims. (1) Sinusoidal master: e stays bounded after the transient, with the amplitude
    of the linear error map E(s)/Q_m''''(s) (built in the reference from (20)-(21)) at w = 1:
    0.5 |G(j)| = 0.00759 rad, within 5%.  (2) Corollary 10: constant q_d -> e -> 0 exponentially."""
    memory, summary = run(flex1, tmp_path / "sine")
    joint = summary["metrics"]["joints"][0]
    predicted = 0.5 * abs(ref.error_transfer(ref.Flex1Setup(), 1j))
    assert joint["max_abs_error_last_half"] == pytest.approx(predicted, rel=0.05)
    assert joint["rms_error_last_half"] == pytest.approx(predicted / np.sqrt(2), rel=0.05)
    assert joint["max_abs_error"] == pytest.approx(0.5, rel=0.1)     # e(0) = q_s(0) - q_m(0) = -0.5

    flex1.record_interval = None
    set_point, _ = run(flex1, tmp_path / "set-point", ["master.q_d_amplitude=0"])
    t, e = set_point.time, np.abs(set_point["controller.e[1]"])
    windows = [np.max(e[(t >= a) & (t < a + 3.0)]) for a in np.arange(6.0, 30.0, 3.0)]
    assert all(later < earlier for earlier, later in zip(windows, windows[1:])), windows
    assert windows[-1] < 1e-5
    rate = -np.polyfit(np.arange(len(windows)) * 3.0, np.log(windows), 1)[0]
    assert rate > 0.2                  # at least one e-fold per 5 s
    # with the sinusoid the error does not vanish: the set-point run ends 100x smaller
    assert windows[-1] < joint["max_abs_error_last_half"] / 100


def test_halving_the_step_converges_at_first_order(flex1, tmp_path):
    """h = 2, 1, 0.5, 0.25 ms over 10 s (common 4 ms grid).  The controller's zero-order hold makes
    the scheme first order: each halving must halve the change (ratio 1.7..2.3), and halving
    0.5 ms changes e by less than 2e-3 rad (the 2 kHz result is within ~1.5e-3 rad of the limit)."""
    runs = {}
    for h in (2e-3, 1e-3, 5e-4, 2.5e-4):
        scenario = flex1 if h == 2e-3 else type(flex1)(**{**flex1.__dict__})
        runs[h], _ = run(scenario, tmp_path / f"h{h}", stop_time=10.0, step=h, interval=4e-3)
    steps = sorted(runs, reverse=True)
    changes = [np.max(np.abs(runs[a]["controller.e[1]"] - runs[b]["controller.e[1]"]))
               for a, b in zip(steps, steps[1:])]
    ratios = [a / b for a, b in zip(changes, changes[1:])]
    assert all(1.7 < r < 2.3 for r in ratios), (changes, ratios)
    assert changes[-1] < 2e-3


def test_multi_rate_plant_at_0_1_ms_inside_the_0_5_ms_controller_period(flex1, tmp_path):
    """Base step 0.1 ms, controller step_multiple 5: the controller still samples at 2 kHz and
    holds tau over 0.5 ms, the plants integrate five times finer.  The same tight reference must
    agree to 1e-6, the same bound as the single-rate run."""
    flex1.step = 1e-4
    flex1.instances["controller"].step_multiple = 5
    memory, summary = run(flex1, tmp_path, stop_time=10.0, step=1e-4, interval=5e-4)
    assert summary["fmus"][2]["step_multiple"] == 5
    tight = ref.simulate(ref.Flex1Setup(), 10.0, 5e-4, substeps=4)
    errors = worst_relative(memory, tight, STATES + FAST)
    assert max(errors.values()) < 1e-6, errors
