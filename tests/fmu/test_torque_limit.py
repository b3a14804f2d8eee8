"""The slave controllers' torque limit and stuck-measurement monitor in a closed loop (fmus/shared/torque_guard.h).

A master / plant / controller loop over fmpy's classes (tests/fmu/loop.py, FMI 2, h = 0.5 ms, the FMUs' defaults =
the papers' scenarios). A frozen encoder is the plant's position held at its value of t = 5 s on its way to the
controller (what a frozen gateway that keeps sending its last frame delivers)."""
from __future__ import annotations

import numpy as np
import pytest

from tests.fmu import fmus
from tests.fmu.loop import Fmu, fmu_path

H = 5e-4
FAMILIES = ("Flex1", "Flex2", "Arm2", "Cft4")
NO_GUARD = {"stuck_timeout": 0.0}     # with tau_max[j] = 1e300 (set per joint below)


def loop(tmp_path, family: str, stop: float, freeze_at: float | None = None, params: dict | None = None,
         master_params: dict | None = None, plant_params: dict | None = None):
    """Returns (time, tau, e, e_hat, q_s, safe_mode, controller messages); tau etc. n columns."""
    n = fmus.joints(f"{family}SlaveController")
    master = Fmu(fmu_path(f"{family}MasterRobot"), "master", tmp_path)
    plant = Fmu(fmu_path(f"{family}SlavePlant"), "slave", tmp_path)
    ctrl = Fmu(fmu_path(f"{family}SlaveController"), "controller", tmp_path)
    every = (master, plant, ctrl)
    for fmu, values in ((ctrl, params), (master, master_params), (plant, plant_params)):
        for key, value in (values or {}).items():
            fmu.set(key, value)
    for f in every:
        f.enter_init()

    def exchange(frozen):   # whole vectors per get/set call (tests/fmu/loop.py get_vector, set_vector)
        q_s = frozen if frozen is not None else plant.get_vector("q", n)
        ctrl.set_vector("q_m", master.get_vector("q", n))
        ctrl.set_vector("q_s", q_s)
        tau = ctrl.get_vector("tau", n)
        plant.set_vector("tau", tau)
        return q_s, tau

    exchange(None)
    for f in every:
        f.slave.exitInitializationMode()
    steps = int(round(stop / H))
    rec = {k: [] for k in ("time", "tau", "e", "e_hat", "q_s", "safe")}
    frozen = None
    for k in range(steps + 1):
        t = k * H
        if freeze_at is not None and frozen is None and t >= freeze_at - 1e-12:
            frozen = plant.get_vector("q", n)
        q_s, tau = exchange(frozen)
        rec["time"].append(t)
        rec["tau"].append(tau)
        rec["q_s"].append(q_s)
        rec["e"].append(ctrl.get_vector("e", n))
        rec["e_hat"].append(ctrl.get_vector("e_hat", n))
        rec["safe"].append(ctrl.get("safe_mode"))
        if k == steps:
            break
        for f in every:
            assert f.slave.doStep(currentCommunicationPoint=t, communicationStepSize=H) in (None, 0)
    messages = [m for _, m in ctrl.messages]
    for f in every:
        f.free()
    return {k: np.asarray(v, dtype=float) for k, v in rec.items()}, messages


def _limits(family: str) -> np.ndarray:
    start = next(v for v in fmus.variables(f"{family}SlaveController") if v["name"] == "tau_max")["start"]
    return np.asarray(start, dtype=float)


def _timeout(family: str) -> float:
    return float(next(v for v in fmus.variables(f"{family}SlaveController") if v["name"] == "stuck_timeout")["start"])


def _trigger_time(rec, tau_max, timeout, since):
    """The monitor's rule recomputed: first time t_k at which some joint has spent stuck_timeout at its limit
    (intervals with the limit at both ends) since its frozen sample last changed (the freeze)."""
    t, at = rec["time"], np.abs(rec["tau"]) == tau_max
    acc = np.zeros(at.shape[1])
    for k in range(1, len(t)):
        if t[k - 1] < since - 1e-12:
            continue
        acc += (t[k] - t[k - 1]) * (at[k] & at[k - 1])
        if np.any(acc >= timeout - 1e-12):
            return t[k]
    return None


RIGID = ("Arm2", "Cft4")
FREEZE_STOP = {"Flex1": 9.0, "Flex2": 7.0, "Arm2": 5.5, "Cft4": 5.5}
RESIDUAL_MESSAGE = "off the model's static balance"


def _arm2_static(q, p):
    """M(q), g(q) of arm2 (spec robots.md: the textbook planar 2-link formulas, not the chain code)."""
    a1 = p["m1"] * p["lc1"] ** 2 + p["m2"] * (p["l1"] ** 2 + p["lc2"] ** 2) + p["I1"] + p["I2"]
    a2, a3 = p["m2"] * p["l1"] * p["lc2"], p["m2"] * p["lc2"] ** 2 + p["I2"]
    c2, c12 = np.cos(q[1]), np.cos(q[0] + q[1])
    M = np.array([[a1 + 2 * a2 * c2, a3 + a2 * c2], [a3 + a2 * c2, a3]])
    g = p["g0"] * np.array([(p["m1"] * p["lc1"] + p["m2"] * p["l1"]) * np.cos(q[0]) + p["m2"] * p["lc2"] * c12,
                            p["m2"] * p["lc2"] * c12])
    return M, g


def _tent_mean(time, tau, a, m, b):
    """K-weighted mean of the zero-order-held torque over [a, b], K the tent 0 -> 1 (at m) -> 0."""
    def prim(x):   # integral of K from a to x
        x = np.clip(x, a, b)
        return np.where(x <= m, (x - a) ** 2 / (2 * (m - a)),
                        (m - a) / 2 + (b - m) / 2 - (b - x) ** 2 / (2 * (b - m)))
    w = prim(time[1:]) - prim(time[:-1])
    return (w[:, None] * tau[:-1]).sum(axis=0) / ((b - a) / 2)


def _arm2_rule_fires(rec, freeze, timeout):
    """The residual rule of fmus/shared/stuck_residual.h recomputed with the spec's M, g: at the end of the first
    window [freeze, freeze + stuck_timeout] of still q_s, does the tent mean of tau - g(q_s) exceed its bound?"""
    defaults = {v["name"]: v["start"] for v in fmus.variables("Arm2SlaveController") if "start" in v}
    params = {k: float(defaults[k]) for k in ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2", "g0")}
    stuck_torque = np.asarray(defaults["stuck_torque"], dtype=float)
    t, q = rec["time"], rec["q_s"]
    before = t < freeze
    dq = np.abs(np.diff(q[before], axis=0))
    quantum = np.array([dq[:, j][dq[:, j] > 0].min() for j in range(2)])
    a, b = freeze, freeze + timeout
    m = t[np.argmax(t >= a + timeout / 2 - 1e-12)]
    M, g = _arm2_static(q[np.argmax(t >= a - 1e-12)], params)
    r = _tent_mean(t, rec["tau"], a, m, b) - g
    acc = 2 * quantum * (1 / (m - a) + 1 / (b - m)) / (b - a)
    bound = stuck_torque + 0.5 * np.abs(g) + 1.5 * np.abs(M) @ acc
    return np.abs(r) / bound


@pytest.mark.parametrize("family", FAMILIES)
def test_frozen_encoder_ends_in_safe_mode(family, tmp_path):
    rec, messages = loop(tmp_path, family, FREEZE_STOP[family], freeze_at=5.0)
    tau_max, timeout = _limits(family), _timeout(family)
    assert np.all(np.isfinite(rec["tau"])) and np.all(np.abs(rec["tau"]) <= tau_max)
    before = rec["time"] < 5.0
    assert not rec["safe"][before].any()
    first_safe = rec["time"][np.argmax(rec["safe"] > 0)]
    assert rec["safe"][-1] == 1
    if family in RIGID:
        # (2) is static in e and the observers: the torque stays far below the limit (Arm2 < 100 N m), so the limit
        # rule cannot act; the residual test does, at the end of the first window of still q_s
        assert _trigger_time(rec, tau_max, timeout, 5.0) is None
        assert 5.0 + timeout <= first_safe <= 5.0 + timeout + H + 1e-9
        assert any("measurement stuck, entering safe mode" in m and RESIDUAL_MESSAGE in m for m in messages)
        if family == "Arm2":
            ratio = _arm2_rule_fires(rec, 5.0, timeout)
            print(f"Arm2: tent-mean residual / bound at the window's end = {ratio}")
            assert ratio.max() > 1.0
    else:
        trigger = _trigger_time(rec, tau_max, timeout, 5.0)
        assert trigger <= first_safe <= trigger + H + 1e-12
        assert any("measurement stuck, entering safe mode" in m and "q_s (slave position)" in m for m in messages)
    print(f"{family}: freeze at 5 s, safe mode at {first_safe:.4f} s ({first_safe - 5.0:.4f} s after the freeze)")


@pytest.mark.skipif("PandaSlaveController" not in fmus.TABLES or not fmu_path("PandaSlaveController").is_file(),
                    reason="the generated Panda is not built (make robots)")
def test_frozen_encoder_generated_rigid_robot(tmp_path):
    """The Panda's generated rigid controller (the Arm2 table on the chain family): the same residual test.
    Frozen at 3 s; safe mode stuck_timeout plus one step later (measured: also at 5 s; frozen at 1 s, while the
    master has hardly moved, the first window's mean residual stays below its bound and the second decides, at
    1.4005 s)."""
    rec, messages = loop(tmp_path, "Panda", 3.25, freeze_at=3.0)
    timeout = _timeout("Panda")
    assert np.all(np.isfinite(rec["tau"])) and np.all(np.abs(rec["tau"]) <= _limits("Panda"))
    assert not rec["safe"][rec["time"] < 3.0].any() and rec["safe"][-1] == 1
    first_safe = rec["time"][np.argmax(rec["safe"] > 0)]
    assert 3.0 + timeout <= first_safe <= 3.0 + timeout + H + 1e-9
    assert any(RESIDUAL_MESSAGE in m for m in messages)
    print(f"Panda: freeze at 3 s, safe mode at {first_safe:.4f} s ({first_safe - 3.0:.4f} s after the freeze)")


def test_held_posture_with_still_encoder_is_not_stuck(tmp_path):
    """The residual test's false-positive case: a healthy slave that truly stands still. Arm2 holding a posture
    (traj_omega = 0) with a 12-bit slave encoder, Coulomb friction 3 N m in the plant (it sticks inside one count)
    and the controller's masses and inertias +20 % (scenarios/arm2_model_error.toml): q_s stays bitwise still for
    seconds, many windows of stuck_timeout end, and none finds the torque unbalanced (stuck_torque 5 N m covers
    the friction, the model margin the 20 %)."""
    res = 2 * np.pi / 4096
    params = {"m1": 2.16, "m2": 1.32, "I1": 0.156, "I2": 0.066}
    plant = {"encoder_resolution[1]": res, "encoder_resolution[2]": res,
             "Bf1[1]": 3.0, "Bf1[2]": 3.0, "w1[1]": 100.0, "w1[2]": 100.0}
    rec, messages = loop(tmp_path, "Arm2", 6.0, params=params, master_params={"traj_omega": 0.0},
                         plant_params=plant)
    still = np.all(rec["q_s"][1:] == rec["q_s"][:-1], axis=1)
    longest = max(len(run) for run in "".join("1" if x else "0" for x in still).split("0")) * H
    assert longest > 5 * _timeout("Arm2")
    assert not rec["safe"].any() and not any("stuck" in m for m in messages)
    print(f"Arm2 held posture: q_s still for {longest:.3f} s at a stretch, no safe mode")


@pytest.mark.parametrize("family", FAMILIES)
def test_healthy_loop_is_bit_identical_without_limit_and_monitor(family, tmp_path):
    guarded, messages = loop(tmp_path / "a", family, 6.0)
    n = fmus.joints(f"{family}SlaveController")
    off = dict(NO_GUARD, **{f"tau_max[{j + 1}]": 1e300 for j in range(n)})
    free, _ = loop(tmp_path / "b", family, 6.0, params=off)
    for key in ("tau", "e", "e_hat", "q_s", "safe"):
        assert np.array_equal(guarded[key], free[key]), key
    assert not guarded["safe"].any() and not any("saturates" in m for m in messages)
    assert np.all(np.abs(guarded["tau"]).max(axis=0) < _limits(family))


SMALL_STOP = {"Arm2": 3.0, "Flex2": 10.0}
SMALL = {"Arm2": [100.0, 40.0], "Flex2": [40.0, 30.0]}   # below the scenarios' peak |tau| (arm2 251, 85; flex2 51, 37)


@pytest.mark.parametrize("family", sorted(SMALL))
def test_small_limit_stays_bounded_and_observer_error_decays(family, tmp_path):
    """With a limit below the scenarios' torque: bounded, finite estimates, no safe mode (the joints move).
    Arm2: after the last saturation, the estimation error e - e_hat decays at the rate of the unsaturated loop
    (the exponent of its envelope, fitted over the 0.5 s after the saturation ends)."""
    limit = SMALL[family]
    params = {f"tau_max[{j + 1}]": x for j, x in enumerate(limit)}
    stop = SMALL_STOP[family]
    sat, messages = loop(tmp_path / "sat", family, stop, params=params)
    free, _ = loop(tmp_path / "free", family, stop, params={f"tau_max[{j + 1}]": 0.0 for j in range(len(limit))})
    assert np.all(np.abs(sat["tau"]) <= np.asarray(limit))
    for key in ("tau", "e", "e_hat"):
        assert np.all(np.isfinite(sat[key])), key
    assert any("saturates" in m for m in messages) and not sat["safe"].any()
    assert np.abs(sat["e"]).max() < 10.0
    if family == "Flex2":
        # measured: a bounded limit cycle, not a recovery - from 3 s on joint 1 sits at its limit half of the time,
        # joint 2 three quarters, max |e| 2.6 rad, |e - e_hat| 0.16 and 0.62 rad (fmus/shared/torque_limit.md)
        return
    at = (np.abs(sat["tau"]) == np.asarray(limit)).any(axis=1)
    end = sat["time"][np.flatnonzero(at)[-1]]
    assert end < stop - 1.0

    def rate(rec):
        window = (rec["time"] > end) & (rec["time"] < end + 0.5)
        err = np.abs(rec["e"] - rec["e_hat"])[window].max(axis=1) + 1e-300
        t = rec["time"][window]
        # envelope: maxima over 20 ms blocks, log-linear fit
        blocks = len(t) // 40
        tb = np.array([t[i * 40] for i in range(blocks)])
        eb = np.array([err[i * 40:(i + 1) * 40].max() for i in range(blocks)])
        keep = eb > 1e-13
        return -np.polyfit(tb[keep], np.log(eb[keep]), 1)[0]
    r_sat, r_free = rate(sat), rate(free)
    print(f"{family}: saturation ends at {end:.3f} s; e - e_hat decays at {r_sat:.1f} 1/s (unsaturated {r_free:.1f})")
    assert r_sat > 0 and r_free > 0
    assert 0.5 < r_sat / r_free < 2.0
