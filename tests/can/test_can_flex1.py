"""The CAN adapter on the real Flex1 FMUs, through run_scenario (scenarios/flex1_can.toml).

References are independent of the adapter: the direct connection of the same encoder-quantized
positions (with DelayChannel(1) for a one-step latency), and, for the fault counts, the fault
draws replayed here from the documented rule in faults.py (one row numpy default_rng(seed).random(6)
per frame: u[0] < drop, u[1] < duplicate, u[2] < reorder, u[3] < corrupt, u[4] * jitter).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from orchestrator.execution import run_scenario
from orchestrator.scenario import ChannelSpec, load_scenario

ROOT = Path(__file__).resolve().parents[2]
H = 0.0005
STOP = 2.0
STEPS = int(round(STOP / H))
FRAMES = STEPS + 1                    # a frame at every communication point 0..STEPS
COMPARED = ["master.q[1]", "slave.q[1]", "slave.theta[1]", "controller.q_m[1]", "controller.q_s[1]",
            "controller.tau[1]", "controller.e[1]", "controller.e_hat[1]", "controller.q_hat[1]",
            "controller.theta_hat[1]", "controller.thetad_hat[1]"]


def _fmus_present():
    for name in ("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController"):
        path = ROOT / "fmus" / "dist" / "fmi2" / f"{name}.fmu"
        if not path.is_file():
            pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make fmus` first")


def can_scenario(stop=STOP, **route_keys):
    """flex1_can.toml, every step recorded; route_keys: {route name: {key: value}}."""
    _fmus_present()
    scenario = load_scenario(ROOT / "scenarios" / "flex1_can.toml")
    scenario.stop_time, scenario.record_interval = stop, None
    scenario.write_csv = scenario.write_plots = False
    for route in scenario.extra_sections["can"]["route"]:
        route.update(route_keys.get(route["name"], {}))
    return scenario


def resolution() -> float:
    can = load_scenario(ROOT / "scenarios" / "flex1_can.toml")
    value, = can.instances["master"].parameters["encoder_resolution"]
    assert value == can.instances["slave"].parameters["encoder_resolution"][0]
    return value


def direct_scenario(delay_steps: int | None, stop=STOP):
    """flex1.toml with the same encoders, controller fed master.q / slave.q (optionally delayed)."""
    _fmus_present()
    scenario = load_scenario(ROOT / "scenarios" / "flex1.toml")
    scenario.stop_time, scenario.record_interval = stop, None
    scenario.write_csv = scenario.write_plots = False
    scenario.record = list(can_scenario().record)
    scenario.record = [r for r in scenario.record if r not in ("controller.sensor_fault", "controller.safe_mode")]
    if delay_steps is not None:
        measured = ("controller.q_m", "controller.q_s")
        scenario.connections = [c for c in scenario.connections if c.destination not in measured]
        scenario.channels += [ChannelSpec("delay", ["master.q"], ["controller.q_m"], steps=delay_steps),
                              ChannelSpec("delay", ["slave.q"], ["controller.q_s"], steps=delay_steps)]
    return scenario


def run(scenario, tmp_path, overrides=()):
    result, memory, summary = run_scenario(scenario, tmp_path, list(overrides))
    assert result.completed, result.error
    return memory, summary


def run_direct(tmp_path, delay_steps=None):
    r = resolution()
    return run(direct_scenario(delay_steps), tmp_path / "direct",
               [f"master.encoder_resolution[1]={r!r}", f"slave.encoder_resolution[1]={r!r}"])


def route_stats(summary, name):
    stats, = [c for c in summary["channels"] if c.get("route") == name]
    return stats


# ---------------------------------------------------------------- equivalence with the direct connection

def test_zero_latency_is_bit_identical_to_the_direct_quantized_connection(tmp_path):
    direct, _ = run_direct(tmp_path)
    over_can, summary = run(can_scenario(), tmp_path / "can")
    r = resolution()
    q_m = over_can["controller.q_m[1]"]
    assert np.array_equal(q_m, over_can["master.count[1]"] * r)      # (double) count * resolution
    assert len(np.unique(q_m)) > 100                                 # and the master really moves
    for name in COMPARED:
        assert np.array_equal(over_can[name], direct[name]), name
    stats = route_stats(summary, "master_encoders")["receiver"]
    assert stats["delivered"] == FRAMES and stats["age_max"] == 0.0


def test_one_step_latency_equals_a_one_step_delay_channel(tmp_path):
    delayed, _ = run_direct(tmp_path, delay_steps=1)
    late = {"latency": H}
    over_can, _ = run(can_scenario(master_encoders=late, slave_encoders=late), tmp_path / "can")
    for name in COMPARED:
        assert np.array_equal(over_can[name], delayed[name]), name
    undelayed, _ = run_direct(tmp_path / "undelayed")
    assert not np.array_equal(over_can["controller.tau[1]"], undelayed["controller.tau[1]"])


# ---------------------------------------------------------------- each fault kind, counted exactly

def draws(seed: int, frames: int = FRAMES) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.array([rng.random(6) for _ in range(frames)])


def expected_drop(u, p):
    dropped = np.flatnonzero(u[:, 0] < p)
    last_sent = max(set(range(len(u))) - set(dropped))
    return {"dropped": len(dropped), "delivered": len(u) - len(dropped),
            "missing": int(np.sum(dropped < last_sent))}


def expected_reorder(u, p):
    held, reordered = False, 0
    for row in u:
        if held:
            held = False            # sent right after this frame; this one is not reordered
        elif row[2] < p:
            held, reordered = True, reordered + 1
    still_held = int(held)
    return {"reordered": reordered, "out_of_order": reordered - still_held,
            "delivered": len(u) - reordered}


def true_samples_only(seen: np.ndarray, source: np.ndarray, start: float) -> bool:
    """Every value the controller saw is the start value or a sample the source had produced by then."""
    produced = {start}
    for k, value in enumerate(seen):
        produced.add(source[k])
        if value not in produced:
            return False
    return True


def test_dropped_frames_are_counted_as_missing(tmp_path):
    p, seed = 0.05, 11
    memory, summary = run(can_scenario(master_encoders={"drop": p, "seed": seed}), tmp_path)
    stats = route_stats(summary, "master_encoders")
    want = expected_drop(draws(seed), p)
    assert stats["sender"]["injected"]["dropped"] == want["dropped"] > 0.5 * p * FRAMES
    assert stats["receiver"]["missing"] == want["missing"]
    assert stats["receiver"]["delivered"] == want["delivered"]
    assert true_samples_only(memory["controller.q_m[1]"], memory["master.q[1]"], 0.0)


def test_corrupted_frames_are_counted_and_never_delivered(tmp_path):
    p, seed = 0.05, 12
    memory, summary = run(can_scenario(master_encoders={"corrupt": p, "seed": seed}), tmp_path)
    stats = route_stats(summary, "master_encoders")
    corrupted = int(np.sum(draws(seed)[:, 3] < p))
    assert corrupted > 0.5 * p * FRAMES
    assert stats["sender"]["injected"]["corrupted"] == corrupted
    assert stats["receiver"]["crc_errors"] == corrupted          # CRC-8 catches every single-bit error
    assert stats["receiver"]["delivered"] == FRAMES - corrupted
    assert true_samples_only(memory["controller.q_m[1]"], memory["master.q[1]"], 0.0)


def test_duplicated_frames_are_counted_and_not_delivered_twice(tmp_path):
    p, seed = 0.05, 13
    _, summary = run(can_scenario(slave_encoders={"duplicate": p, "seed": seed}), tmp_path)
    stats = route_stats(summary, "slave_encoders")["receiver"]
    duplicated = int(np.sum(draws(seed)[:, 1] < p))
    assert duplicated > 0.5 * p * FRAMES
    assert stats["duplicates"] == duplicated
    assert stats["delivered"] == FRAMES and stats["received"] == FRAMES + duplicated


def test_reordered_frames_are_counted_as_out_of_order(tmp_path):
    p, seed = 0.05, 14
    memory, summary = run(can_scenario(master_encoders={"reorder": p, "seed": seed}), tmp_path)
    stats = route_stats(summary, "master_encoders")
    want = expected_reorder(draws(seed), p)
    assert stats["sender"]["injected"]["reordered"] == want["reordered"] > 0.5 * p * FRAMES
    assert stats["receiver"]["out_of_order"] == want["out_of_order"]
    assert stats["receiver"]["missing"] == 0                     # each gap was filled by the late frame
    assert stats["receiver"]["delivered"] == want["delivered"]
    assert true_samples_only(memory["controller.q_m[1]"], memory["master.q[1]"], 0.0)


def test_late_frames_are_counted_and_stale_values_never_delivered(tmp_path):
    """Period 2 steps, latency 0.5 h + jitter u[4] h: a frame arrives 1 step after its sample when
    u[4] <= 0.5, else 2 steps (never overtaking the next frame); max_age 1.5 h makes the latter late."""
    seed, period = 15, 2 * H
    keys = {"period": period, "latency": 0.5 * H, "jitter": H, "max_age": 1.5 * H, "seed": seed}
    memory, summary = run(can_scenario(master_encoders=keys), tmp_path)
    stats = route_stats(summary, "master_encoders")["receiver"]
    frames = STEPS // 2 + 1
    u = draws(seed, frames)
    arrived = u[: frames - 1]                                     # the last sample's frame is still in flight
    late = int(np.sum(arrived[:, 4] > 0.5))
    assert 0.3 * len(arrived) < late < 0.7 * len(arrived)
    assert stats["late"] == late
    assert stats["delivered"] == len(arrived) - late
    assert stats["age_max"] <= 1.5 * H + 1e-12 and stats["out_of_order"] == 0
    assert true_samples_only(memory["controller.q_m[1]"], memory["master.q[1]"], 0.0)


# ---------------------------------------------------------------- timeout, safe behaviour, recovery

@pytest.mark.parametrize("route", ["master_encoders", "slave_encoders"])
def test_timeout_raises_the_fault_flag_safe_mode_and_recovery(tmp_path, route):
    silent_from, silent_to, timeout = 0.5, 0.9, 0.005
    memory, summary = run(can_scenario(stop=5.0, **{route: {"silent": [[silent_from, silent_to]]}}), tmp_path)
    t = memory.time
    flag = memory["controller.sensor_fault"]
    assert np.array_equal(memory[f"can.{route}.fault"], flag)        # the shared flag follows the silent route
    last_valid = silent_from - H                                     # the last frame sampled before the window
    raised = t[np.flatnonzero(flag)]
    assert last_valid + timeout < raised[0] <= last_valid + timeout + H + 1e-9   # within one timeout period
    assert raised[-1] < silent_to and np.all(flag[(t >= raised[0]) & (t < silent_to)] == 1)
    assert np.all(flag[t >= silent_to] == 0) and np.all(flag[t < raised[0]] == 0)  # recovers at the first frame
    assert np.array_equal(memory["controller.safe_mode"], flag)
    stats = route_stats(summary, route)["receiver"]
    assert stats["timeouts"] == 1 and stats["fault"] == 0
    # documented safe behaviour: observers frozen, torque ramped linearly to 1/2 m g0 l sin(q_hat)
    faulty = (t > raised[0]) & (t < silent_to)
    q_hat = memory["controller.q_hat[1]"][faulty]
    assert np.all(q_hat == q_hat[0])
    ramp = 0.1                                                       # fault_ramp_time (FMU default)
    holding = 0.5 * 1.0 * 9.81 * 1.0 * math.sin(q_hat[0])           # m = 1, g0 = 9.81, l = 1 (defaults)
    tau = memory["controller.tau[1]"]
    held = (t >= raised[0] + ramp + H) & (t < silent_to)
    np.testing.assert_allclose(tau[held], holding, rtol=1e-12, atol=1e-12)
    ramping = (t >= raised[0]) & (t < raised[0] + ramp - H)
    slope = np.diff(tau[ramping])
    np.testing.assert_allclose(slope, slope[0], rtol=1e-6, atol=1e-12)  # linear
    # after recovery the control law resumes: the error it left decays (measured 1.50 -> 0.57 rad)
    error = np.abs(memory["controller.e[1]"])
    assert np.all(np.isfinite(error))
    assert np.max(error[t >= 4.0]) < 0.5 * np.max(error[(t >= silent_to) & (t < 2.0)])


def test_all_faults_at_once_never_crash_and_only_true_samples_reach_the_controller(tmp_path):
    faults = {"drop": 0.1, "duplicate": 0.1, "reorder": 0.1, "corrupt": 0.1, "latency": H, "jitter": 3 * H,
              "max_age": 3 * H, "timeout": 0.004}
    memory, summary = run(can_scenario(master_encoders={**faults, "seed": 21},
                                       slave_encoders={**faults, "seed": 22}), tmp_path)
    for route, source, seen in (("master_encoders", "master.q[1]", "controller.q_m[1]"),
                                ("slave_encoders", "slave.q[1]", "controller.q_s[1]")):
        stats = route_stats(summary, route)["receiver"]
        for counter in ("crc_errors", "duplicates", "out_of_order", "late", "missing"):
            assert stats[counter] > 0, (route, counter)
        assert stats["age_max"] <= 3 * H + 1e-12
        start = 0.0
        assert true_samples_only(memory[seen], memory[source], start), route
    assert np.all(np.isfinite(memory["controller.tau[1]"]))


def test_the_true_sample_check_catches_a_value_the_source_never_produced():
    source = np.array([0.5, 0.6, 0.7, 0.8])
    assert true_samples_only(np.array([0.0, 0.5, 0.5, 0.7]), source, 0.0)
    assert not true_samples_only(np.array([0.0, 0.5, 0.5 + 2.0 ** -20, 0.7]), source, 0.0)   # a flipped bit
    assert not true_samples_only(np.array([0.0, 0.7, 0.7, 0.7]), source, 0.0)                # from the future
