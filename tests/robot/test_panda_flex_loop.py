"""The generated elastic-joint Panda (scenarios/panda_flex.toml: K from the URDF, J, B of robots/panda.flex.toml,
slave masses x 1.15, the §8 gains on every joint) synchronizes under the flexible controller (17)-(24), and
doubling k0 (32.5 -> 65, the §8 value) reduces the ultimate error on every joint, as §7 predicts.
20 s at 2 kHz (about 6 s of CPU per run). Judged on 10...20 s (the observers start off, the slowest root of
lambda(s) is -0.26 1/s and the §8 master gains are slow): no growth (max |e| over 15...20 s <= 1.1 x over
10...15 s) and small (max |e| over 15...20 s <= 10 % of the master's range of motion there).

Measured max |e| over 15...20 s (joints 1..7), against the §7 prediction a w^4 |D(jw)/lambda(jw)| for q_m = q_d:
  k0 = 32.5: 0.0113, 0.0096, 0.0129, 0.0085, 0.0109, 0.0109, 0.0111 rad (1.03, 1.00, 1.18, 1.03, 0.99, 1.06, 1.01 x)
  k0 = 65:   0.0105, 0.0067, 0.0095, 0.0057, 0.0082, 0.0076, 0.0079 rad (1.37, 0.99, 1.25, 1.00, 1.07, 1.06, 1.04 x)
  ratios 0.93, 0.69, 0.74, 0.68, 0.76, 0.70, 0.72 (predicted 0.70 on every joint; from k0 = 40: 0.99, 0.74, 0.82,
  0.74, 0.79, 0.75, 0.77).

The sampled observers (observer_held_measurements, test_held_measurements_break_the_claim_on_joints_1_and_3):
the controller gets q_m, q_s at t_k only. Holding them over the step inside M(q_s), N(q_s, q^d) of (17)-(18),
(23) and in e~, q~ is an O(h) model error, quadratic in the motion, which the continuous-time §7 analysis does
not have; on the Panda it excites the q1 - q3 mode (joints 1 and 3 are nearly collinear around q2 = 0, where the
trajectory moves; excess over the §7 map anti-correlated, corr -0.99, at 3 w) and raising k0 then made joints 1
and 3 worse (k0 = 32.5 -> 65: 0.018 -> 0.029 and 0.018 -> 0.028 rad). The default design extrapolates the
samples inside the step with the observers' own velocity estimates (q_s + s q^d, e + s w1): the excess over
the §7 map on joints 1 and 3 falls 4.1 x and 4.4 x at k0 = 65 (0.024 -> 0.0058 rad). What is left on joints 1
and 3 is still first order in h (0.0058 -> 0.0029 rad at h = 0.25 ms: the torque is held over the step, as it
is for every sampled controller; test_the_remaining_excess_is_first_order_in_the_step)."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from orchestrator.tuning import FlexGains, flex_report
from tests.robot.conftest import run_generated

ROOT = Path(__file__).resolve().parents[2]
JOINTS = 7
LATE = 15.0        # ultimate = max |e| over 15...20 s (the trajectory's period is 5 s)


PAPER_K0 = 65.0    # §8
HALF_K0 = 32.5
HELD = "controller.observer_held_measurements=true"


def _run(tmp_path_factory, name: str, *overrides: str):
    memory, _ = run_generated("PandaFlex", "panda_flex", tmp_path_factory.mktemp(name), list(overrides))
    return memory


@pytest.fixture(scope="module")
def paper_gains_run(tmp_path_factory):
    return _run(tmp_path_factory, "panda_flex")


@pytest.fixture(scope="module")
def half_k0_run(tmp_path_factory):
    return _run(tmp_path_factory, "panda_flex_half", f"controller.k0={HALF_K0!r}")


@pytest.fixture(scope="module")
def held_runs(tmp_path_factory):
    """observer_held_measurements = true at k0 = 32.5 and 65."""
    return (_run(tmp_path_factory, "panda_flex_held_half", f"controller.k0={HALF_K0!r}", HELD),
            _run(tmp_path_factory, "panda_flex_held", HELD))


def linear_map_excess(memory, k0: float, joint: int) -> np.ndarray:
    """e - (the §7 map -s^4 D(s)/lambda(s) applied to the recorded q_m) over 15...20 s."""
    from scipy import signal

    from orchestrator.tuning import flex_lambda, flex_observer_polynomial
    gains = FlexGains.from_parameters({"k0": k0})
    numerator = -np.polymul([1.0, 0.0, 0.0, 0.0, 0.0], flex_observer_polynomial(gains))
    q_m = np.asarray(memory[f"master.q[{joint}]"])
    _, mapped, _ = signal.lsim((numerator, flex_lambda(gains)), q_m - q_m[0], memory.time)
    return (np.asarray(memory[f"controller.e[{joint}]"]) - mapped)[memory.time >= LATE]


def ultimate(memory) -> list[float]:
    late = memory.time >= LATE
    return [float(np.abs(memory[f"controller.e[{i}]"][late]).max()) for i in range(1, JOINTS + 1)]


def master_trajectory() -> tuple[list[float], list[float]]:
    table = tomllib.loads((ROOT / "build" / "robots" / "PandaFlex" / "PandaFlexMasterRobot" / "variables.toml")
                          .read_text())
    start = {v["name"]: v.get("start") for v in table["variable"]}
    assert not any(start["traj_a2"]) and not any(start["traj_a3"])   # the single sine of §8
    return start["traj_a1"], start["traj_omega"]


def test_elastic_panda_synchronizes(paper_gains_run):
    memory = paper_gains_run
    t = memory.time
    early, late = (t >= 10.0) & (t < LATE), t >= LATE
    for i in range(1, JOINTS + 1):
        e = np.abs(memory[f"controller.e[{i}]"])
        assert np.all(np.isfinite(e))
        motion = np.ptp(memory[f"master.q[{i}]"][late])
        assert e[late].max() <= 1.1 * e[early].max(), i
        assert e[late].max() <= 0.1 * motion, (i, e[late].max(), motion)


def predicted(k0: float) -> list[float]:
    amplitude, omega = master_trajectory()
    report = flex_report(FlexGains.from_parameters({"k0": k0}), amplitude, omega, JOINTS)
    assert report.hurwitz
    return report.ultimate_amplitudes


def test_doubling_k0_reduces_the_ultimate_error_on_every_joint(paper_gains_run, half_k0_run):
    """§7: with the other gains fixed, the ultimate amplitude a w^4 |D(jw)/lambda(jw)| falls as k0 rises inside
    the Hurwitz range (k0 < 85.5 here): k0 32.5 -> 65 predicts 0.70 x on every joint (the same lambda(s) for every
    joint, Assumption 4). Measured: it falls on every joint (ratio < 1); at k0 = 32.5 every joint is within
    1.3 x of the prediction (measured 0.99...1.18 x); the joints within 1.15 x of it at both gains (2, 4, 5, 6, 7)
    fall by the predicted ratio within 0.1 (measured 0.68...0.76). Joints 1 and 3 fall less (0.93, 0.74): the
    first-order sampling excess of the module note, which grows with k0."""
    half, paper = ultimate(half_k0_run), ultimate(paper_gains_run)
    expected_half, expected_paper = predicted(HALF_K0), predicted(PAPER_K0)
    print("PandaFlex ultimate max |e| [rad] k0=32.5:", [f"{x:.3g}" for x in half], "k0=65:",
          [f"{x:.3g}" for x in paper], "ratios:", [f"{p / h:.2f}" for p, h in zip(paper, half)])
    late = half_k0_run.time >= LATE
    for j in range(JOINTS):
        assert np.isfinite(half[j]) and half[j] <= 0.1 * np.ptp(half_k0_run[f"master.q[{j + 1}]"][late]), j + 1
        assert paper[j] < half[j], (j + 1, half[j], paper[j])
        assert half[j] <= 1.3 * expected_half[j], (j + 1, half[j] / expected_half[j])
    close = [j for j in range(JOINTS)
             if half[j] <= 1.15 * expected_half[j] and paper[j] <= 1.15 * expected_paper[j]]
    assert len(close) >= 5, close
    for j in close:
        assert abs(paper[j] / half[j] - expected_paper[j] / expected_half[j]) < 0.1, (j + 1, paper[j] / half[j])


def test_held_measurements_break_the_claim_on_joints_1_and_3(paper_gains_run, half_k0_run, held_runs):
    """observer_held_measurements = true (the samples held over the step inside the observers and (17)-(18)):
    the excess over the §7 map on joints 1 and 3 is anti-correlated (the q1 - q3 mode, corr < -0.9) and at
    least 3 x the default design's at k0 = 65 (measured 4.1, 4.4); doubling k0 then raises the error of joint 1
    instead of reducing it (measured 0.018 -> 0.029 rad), which the default design avoids."""
    held_half, held_paper = held_runs
    excess_1, excess_3 = linear_map_excess(held_paper, PAPER_K0, 1), linear_map_excess(held_paper, PAPER_K0, 3)
    assert np.corrcoef(excess_1, excess_3)[0, 1] < -0.9
    for joint, held in ((1, excess_1), (3, excess_3)):
        default = np.abs(linear_map_excess(paper_gains_run, PAPER_K0, joint)).max()
        print(f"PandaFlex joint {joint}: excess over the §7 map at k0 = 65 {np.abs(held).max():.3g} rad with held "
              f"measurements, {default:.3g} rad extrapolated")
        assert np.abs(held).max() >= 3.0 * default, joint
    assert ultimate(held_paper)[0] > ultimate(held_half)[0]
    assert ultimate(paper_gains_run)[0] < ultimate(half_k0_run)[0]


def test_the_remaining_excess_is_first_order_in_the_step(paper_gains_run, tmp_path):
    """k0 = 65 at h = 0.5 ms and 0.25 ms (module note): what is left over the §7 map on joints 1 and 3 is
    anti-correlated (corr < -0.9) and halves with h (ratio 0.5 +- 0.1; measured 0.50, 0.50), so it belongs to
    the sampled implementation (the torque held over the step), not to the paper's continuous-time map."""
    fine, _ = run_generated("PandaFlex", "panda_flex", tmp_path, ["algorithm.step=0.00025"])
    coarse_1, coarse_3 = (linear_map_excess(paper_gains_run, PAPER_K0, 1),
                          linear_map_excess(paper_gains_run, PAPER_K0, 3))
    assert np.corrcoef(coarse_1, coarse_3)[0, 1] < -0.9
    for joint, coarse in ((1, coarse_1), (3, coarse_3)):
        ratio = np.abs(linear_map_excess(fine, PAPER_K0, joint)).max() / np.abs(coarse).max()
        print(f"PandaFlex joint {joint}: excess over the §7 map {np.abs(coarse).max():.3g} rad at h = 0.5 ms, "
              f"x {ratio:.2f} at 0.25 ms")
        assert abs(ratio - 0.5) < 0.1, (joint, ratio)
