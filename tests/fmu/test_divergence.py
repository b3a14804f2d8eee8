"""A divergence reported as a divergence (issue 25 item 3, fmus/shared/divergence.h).

A master or plant whose state becomes non-finite or whose joint speed leaves the documented bound 1e4 rad/s (m/s)
stops doStep with an error naming the variable, its value and the time, before the dynamics' secondary checks
(before this, a rigid arm driven to divergence was reported as `forward dynamics failed: mass matrix is not
symmetric positive definite`, measured on Arm2 with Kp = 1e9 and on Arm2SlavePlant under 1e9 N.m).

Driven to diverge two ways: every master and plant (hand-written FMI 2 and 3; generated robots when built) under an
absurd torque input of 1e9 on every joint (tau of a plant, tau_ext of a master), and the rigid masters with absurd
PID gains (Kp = 1e9, no torque limit)."""
from __future__ import annotations

import math
import re

import pytest
from fmpy.fmi1 import FMICallException

from .fmus import GENERATED_NAMES, NAMES, archive
from .loop import Fmu
from .test_any_step import CASES, IDS, RIGID_MASTERS, _table

DIVERGED = re.compile(r"doStep at t = (\S+): the solution diverged: (q|qd|theta|thetad)\[(\d+)\] = ([^\s,]+)")
BOUND = {"qd": 1.0e4, "thetad": 1.0e4, "q": 1.0e3, "theta": 1.0e3}   # speeds; positions of the flexible FMUs


def _diverge(name: str, fmi: int, tmp_path, values: dict) -> list[str]:
    f = Fmu(archive(name, fmi), "diverge", tmp_path)
    try:
        for key, value in values.items():
            f.set(key, value)
        f.enter_init(0.0)
        f.slave.exitInitializationMode()
        with pytest.raises(FMICallException):
            for n in range(2000):   # 1 s at 0.5 ms
                f.slave.doStep(currentCommunicationPoint=n * 5e-4, communicationStepSize=5e-4)
        return [m for status, m in f.messages if status >= 3]
    finally:
        f.slave.freeInstance()


def _assert_divergence_named(errors: list[str], joints: int) -> None:
    assert errors, "no error logged"
    assert not any("positive definite" in m for m in errors), errors
    match = DIVERGED.search(errors[0])
    assert match, errors
    t, var, joint, value = float(match[1]), match[2], int(match[3]), float(match[4])
    assert 0.0 <= t <= 1.0 and 1 <= joint <= joints
    assert not math.isfinite(value) or abs(value) > BOUND[var], errors[0]


@pytest.mark.parametrize("name,fmi", CASES, ids=IDS)
def test_an_absurd_torque_is_reported_as_a_divergence(name, fmi, tmp_path):
    joints = int(_table(name)["fmu"]["joints"])
    torque = "tau_ext" if name.endswith("MasterRobot") else "tau"
    _assert_divergence_named(_diverge(name, fmi, tmp_path, {f"{torque}[{j + 1}]": 1e9 for j in range(joints)}),
                             joints)


@pytest.mark.parametrize("name,fmi", RIGID_MASTERS, ids=[f"{n}-fmi{f}" for n, f in RIGID_MASTERS])
def test_absurd_gains_are_reported_as_a_divergence(name, fmi, tmp_path):
    """tau_max = 0 (no limit, the hand-written masters' default): a generated master saturates at its URDF effort
    limits and stays bounded under any gain."""
    joints = int(_table(name)["fmu"]["joints"])
    values = {f"{p}[{j + 1}]": v for p, v in (("Kp", 1e9), ("tau_max", 0.0)) for j in range(joints)}
    _assert_divergence_named(_diverge(name, fmi, tmp_path, values), joints)


@pytest.mark.parametrize("name", ["Flex1SlavePlant", "Flex2SlavePlant"])
def test_a_link_wound_up_is_reported_at_the_position_bound(name, tmp_path):
    """The flexible FMUs bound |q|, |theta| by 1e3 rad (divergence.h, issue 24: the n = 1 closed form stays finite
    at any angle). A constant 500 N m on every rotor spins the links up against gravity and the rotor damping B: the
    speed settles near tau / B (100 .. 250 rad/s), far below its bound 1e4 rad/s, while the angle passes 1e3 rad, and
    doStep fails naming the variable."""
    joints = int(_table(name)["fmu"]["joints"])
    f = Fmu(archive(name, 2), "wind", tmp_path)
    try:
        for j in range(joints):
            f.set(f"tau[{j + 1}]", 500.0)
        f.enter_init(0.0)
        f.slave.exitInitializationMode()
        with pytest.raises(FMICallException):
            for n in range(3000):   # 30 s at 10 ms
                f.slave.doStep(currentCommunicationPoint=n * 0.01, communicationStepSize=0.01)
        errors = [m for status, m in f.messages if status >= 3]
    finally:
        f.slave.freeInstance()
    match = DIVERGED.search(errors[0])
    assert match and match[2] in ("q", "theta") and abs(float(match[4])) > BOUND[match[2]], errors
    assert "turns this far" in errors[0]


# The rigid slave controllers defer their outputs after a step (MODEL_DEFERRED_OUTPUTS, src_c/fmi/instance.c): doStep
# checks the observer state (4), (6) against the plant's bounds, and a non-finite output is the error of the call that
# computes it.
def _start(name: str, variable: str) -> list[float]:
    return next(v["start"] for v in _table(name)["variable"] if v["name"] == variable)


RIGID_CONTROLLERS = [(n, fmi) for n in sorted(set(NAMES) | GENERATED_NAMES) if n.endswith("SlaveController")
                     and any(v["name"] == "Lp1" for v in _table(n)["variable"]) for fmi in (2, 3) if archive(n, fmi).exists()]
OBSERVER_DIVERGED = re.compile(r"doStep at t = (\S+): the solution diverged: (e_hat|ed_hat|qs_hat|qsd_hat)\[(\d+)\] "
                               r"= ([^\s,]+)")


@pytest.mark.parametrize("name,fmi", RIGID_CONTROLLERS, ids=[f"{n}-fmi{f}" for n, f in RIGID_CONTROLLERS])
def test_absurd_controller_gains_are_reported_by_dostep_from_the_observers(name, fmi, tmp_path):
    """Kp = 1e9 on every joint against a held error e = 0.1 rad (no torque limit): q^sd' of (6) gains about
    M_s^-1 Kp e per second, far past any robot's speed within the first steps. doStep fails naming the estimate and
    its value beyond the estimates' bound 1e8 (divergence.h) or not finite."""
    joints = int(_table(name)["fmu"]["joints"])
    values = {f"{p}[{j + 1}]": v for p, v in (("Kp", 1e9), ("tau_max", 0.0)) for j in range(joints)}
    values["q_s[1]"] = _start(name, "q_m")[0] + 0.1
    errors = _diverge(name, fmi, tmp_path, values)
    assert errors, "no error logged"
    match = OBSERVER_DIVERGED.search(errors[0])
    assert match, errors
    assert 0.0 < float(match[1]) <= 1.0 and 1 <= int(match[3]) <= joints
    value = float(match[4])
    assert not math.isfinite(value) or (match[2] in ("ed_hat", "qsd_hat") and abs(value) > 1.0e8), errors[0]


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_non_finite_output_is_the_error_of_the_get_that_computes_it(fmi, tmp_path):
    """Finite inputs q_s = 1.5e308, q_m = -1.5e308 (accepted: no range) give e = q_s - q_m = 3e308, beyond the
    largest double (1.8e308): the outputs computed from them at the next read are not finite. The read fails and
    names the output; the instance is then in the error state and refuses doStep."""
    f = Fmu(archive("Arm2SlaveController", fmi), "overflow", tmp_path)
    try:
        f.enter_init(0.0)
        f.slave.exitInitializationMode()
        f.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=5e-4)
        f.set("q_s[1]", 1.5e308)
        f.set("q_m[1]", -1.5e308)
        with pytest.raises(FMICallException):
            f.get("e[1]")
        errors = [m for status, m in f.messages if status >= 3]
        assert errors and re.search(r"Get(Real|Float64): the solution diverged: output \w+\[\d\] is not finite "
                                    r"at t = 0.0005", errors[0]), errors
        with pytest.raises(FMICallException):
            f.slave.doStep(currentCommunicationPoint=5e-4, communicationStepSize=5e-4)
    finally:
        f.slave.freeInstance()
