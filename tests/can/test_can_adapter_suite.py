"""The adapter suite, run on every backend (virtual in-process; udp_multicast between two
processes). Expected counts come from the fault draws replayed here with numpy and the
injector's documented rules (faults.py), or by construction; values are checked against
the fake source computed independently."""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from can_harness import H, counts_at, section

STEPS = 600


def truth(step: int, joints: int, sec: dict) -> list[float]:
    scale = sec["route"][0]["scale"]
    return [float(c) * s for c, s in zip(counts_at(step, joints), scale)]


def bits(values):
    return None if values is None else struct.pack(f"<{len(values)}d", *values)


def rows(seed: int, n: int = STEPS) -> np.ndarray:
    return np.random.default_rng(seed).random((n, 6))


def delivered_sample(trace_values, k, joints, sec, max_back=64):
    """The sample index a delivered value belongs to (searching back from step k)."""
    for n in range(k, max(-1, k - max_back), -1):
        if bits(trace_values) == bits(truth(n, joints, sec)):
            return n
    return None


@pytest.mark.parametrize("joints,fd", [(2, False), (4, True)])
def test_zero_latency_is_bit_identical_to_direct(backend, joints, fd):
    sec = section(joints=joints, fd=fd)
    trace = backend(sec, STEPS)
    for k in range(STEPS):
        assert bits(trace.delivered[k]) == bits(truth(k, joints, sec)), k
    assert trace.stats["receiver"]["delivered"] == STEPS
    assert set(trace.fault) == {0.0}


def test_one_step_latency_equals_one_step_delay(backend):
    sec = section(latency=H)
    trace = backend(sec, STEPS)
    assert trace.delivered[0] is None and trace.held[0] is None  # destination keeps its start value
    for k in range(1, STEPS):
        assert bits(trace.held[k]) == bits(truth(k - 1, 2, sec)), k


def test_period_is_a_zero_order_hold(backend):
    sec = section(period=4 * H, timeout=20 * H)
    trace = backend(sec, STEPS)
    for k in range(STEPS):
        assert bits(trace.held[k]) == bits(truth(4 * (k // 4), 2, sec)), k
        assert (trace.delivered[k] is None) == (k % 4 != 0)


def test_drops_are_counted_exactly(backend):
    p, seed = 0.15, 11
    sec = section(drop=p, seed=seed, timeout=1.0)
    trace = backend(sec, STEPS)
    dropped = rows(seed)[:, 0] < p
    last_kept = max(np.flatnonzero(~dropped))
    rx = trace.stats["receiver"]
    assert rx["missing"] == int(dropped[:last_kept].sum())
    assert rx["delivered"] == int((~dropped).sum())
    assert trace.stats["sender"]["injected"]["dropped"] == int(dropped.sum())
    for k in range(STEPS):
        expected = None if dropped[k] else truth(k, 2, sec)
        assert bits(trace.delivered[k]) == bits(expected), k


def test_duplicates_are_counted_and_never_delivered_twice(backend):
    p, seed = 0.2, 12
    sec = section(duplicate=p, seed=seed)
    trace = backend(sec, STEPS)
    rx = trace.stats["receiver"]
    assert rx["duplicates"] == int((rows(seed)[:, 1] < p).sum())
    assert rx["delivered"] == STEPS
    assert rx["received"] == STEPS + rx["duplicates"]


def test_corrupted_frames_never_reach_the_controller(backend):
    p, seed = 0.2, 13
    sec = section(corrupt=p, seed=seed, timeout=1.0)
    trace = backend(sec, STEPS)
    corrupted = rows(seed)[:, 3] < p
    last_ok = max(np.flatnonzero(~corrupted))
    rx = trace.stats["receiver"]
    assert rx["crc_errors"] == int(corrupted.sum())
    assert rx["missing"] == int(corrupted[:last_ok].sum())
    for k in range(STEPS):  # every input the controller got is the true sample of its step
        expected = None if corrupted[k] else truth(k, 2, sec)
        assert bits(trace.delivered[k]) == bits(expected), k


def test_reordered_frames_are_counted_and_stale_ones_dropped(backend):
    p, seed = 0.1, 14
    sec = section(reorder=p, seed=seed)
    trace = backend(sec, STEPS)
    # replay the rule of faults.py: a chosen frame is held until the next frame; no reorder while holding
    held, reordered, never_sent = False, 0, 0
    for u in rows(seed):
        if held:
            held = False
        elif u[2] < p:
            held, reordered = True, reordered + 1
    never_sent = int(held)  # a frame still held at the end
    rx = trace.stats["receiver"]
    assert rx["out_of_order"] == reordered - never_sent
    assert rx["missing"] == 0
    assert rx["delivered"] == STEPS - reordered
    last = -1
    for k, value in enumerate(trace.delivered):  # delivered samples only move forward
        if value is not None:
            n = delivered_sample(value, k, 2, sec)
            assert n is not None and n > last
            last = n


def test_jitter_reorders_and_late_frames_are_refused(backend):
    seed, latency, jitter, max_age = 15, H, 3 * H, 2.5 * H
    sec = section(latency=latency, jitter=jitter, max_age=max_age, seed=seed, timeout=0.1)
    trace = backend(sec, STEPS)
    u = rows(seed)
    due = np.arange(STEPS) * H + latency + u[:, 4] * jitter
    arrival_step = np.ceil(due / H - 1e-6).astype(int)     # first communication point at or after due
    order = sorted(range(STEPS), key=lambda i: (arrival_step[i], due[i], i))
    newest, out_of_order, late, delivered = -1, 0, 0, 0
    for i in order:
        if arrival_step[i] >= STEPS:
            continue
        if i < newest:
            out_of_order += 1
            continue
        newest = i
        if arrival_step[i] * H - i * H > max_age + 1e-9:
            late += 1
        else:
            delivered += 1
    rx = trace.stats["receiver"]
    assert (rx["out_of_order"], rx["late"], rx["delivered"]) == (out_of_order, late, delivered)
    assert out_of_order > 0 and late > 0  # the draws exercise both
    assert rx["age_max"] <= max_age + 1e-9


def test_timeout_raises_within_one_period_and_clears_on_recovery(backend):
    timeout, start, end = 10 * H, 200 * H, 300 * H
    sec = section(timeout=timeout, silent=[[start, end]])
    trace = backend(sec, STEPS)
    last_before = math.ceil(start / H - 1e-9) - 1       # last sample sent before the silence
    first_after = math.ceil(end / H - 1e-9)             # first sample sent after it
    raised = [k for k in range(STEPS) if trace.fault[k] == 1.0]
    assert raised, "the fault flag was never raised"
    assert raised[0] * H - last_before * H > timeout            # not before the timeout ...
    assert (raised[0] - 1) * H - last_before * H <= timeout + 1e-12  # ... and at the first point after it
    assert raised[0] * H - last_before * H <= timeout + H
    assert raised == list(range(raised[0], first_after))        # held until valid frames return
    assert trace.fault[first_after] == 0.0
    rx = trace.stats["receiver"]
    assert rx["timeouts"] == 1
    silenced = first_after - last_before - 1
    assert trace.stats["sender"]["injected"]["silenced"] == silenced
    assert rx["missing"] == silenced  # the counter kept running: every silent sample is a gap
    assert math.isclose(rx["fault_time"], (first_after - raised[0]) * H, rel_tol=1e-9)


def test_recovery_needs_the_configured_number_of_frames(backend):
    timeout, start, end = 10 * H, 100 * H, 150 * H
    sec = section(timeout=timeout, silent=[[start, end]], recovery_frames=3)
    trace = backend(sec, 300)
    first_after = math.ceil(end / H - 1e-9)
    assert trace.fault[first_after] == 1.0 and trace.fault[first_after + 1] == 1.0
    assert trace.fault[first_after + 2] == 0.0


def test_out_of_range_counts_are_saturated_and_never_delivered(backend):
    amplitude = 9_000_000  # above the 24-bit range of classic frames at some steps
    sec = section(timeout=1.0)
    trace = backend(sec, STEPS, amplitude=amplitude)
    limit = 2**23 - 1
    bad = [any(abs(c) > limit for c in counts_at(k, 2, amplitude)) for k in range(STEPS)]
    assert any(bad)
    rx = trace.stats["receiver"]
    assert rx["saturated"] == sum(bad)
    assert trace.stats["sender"]["saturated"] == sum(abs(c) > limit for k in range(STEPS)
                                                     for c in counts_at(k, 2, amplitude))
    for k in range(STEPS):
        if bad[k]:
            assert trace.delivered[k] is None
        else:
            expected = [float(c) * s for c, s in zip(counts_at(k, 2, amplitude), sec["route"][0]["scale"])]
            assert bits(trace.delivered[k]) == bits(expected)


def test_all_faults_at_once_never_crash_nor_deliver_wrong_values(backend):
    sec = section(latency=H, jitter=2 * H, drop=0.05, duplicate=0.05, reorder=0.05, corrupt=0.05, seed=99,
                  timeout=4 * H, silent=[[0.1, 0.13]])
    trace = backend(sec, STEPS)
    rx = trace.stats["receiver"]
    judged = ("delivered", "length_errors", "crc_errors", "saturated", "duplicates", "out_of_order", "late")
    assert rx["received"] == sum(rx[key] for key in judged)
    assert rx["timeouts"] >= 1
    last = -1
    for k, value in enumerate(trace.delivered):
        if value is not None:
            n = delivered_sample(value, k, 2, sec)
            assert n is not None and n > last and (k - n) * H <= 4 * H + 1e-9
            last = n
