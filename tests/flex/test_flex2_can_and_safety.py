"""flex2 over CAN (both joints' counts in one classic 8-byte frame per robot) and the Flex2 controller's
sensor_fault safe behaviour."""
from __future__ import annotations

import pathlib
import tempfile

import numpy as np
import pytest

from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario
from tests.fmu import fmus
from tests.fmu.loop import Fmu
from tests.reference import flex2_monolithic as ref

SCENARIOS = fmus.ROOT / "scenarios"


def quiet(scenario, stop):
    scenario.stop_time, scenario.record_interval = stop, None
    scenario.write_csv = scenario.write_plots = False
    return scenario


def test_flex2_over_classic_can_equals_the_direct_connection_bit_for_bit(tmp_path):
    over_can = quiet(load_scenario(SCENARIOS / "flex2_can.toml"), 1.0)
    direct = quiet(load_scenario(SCENARIOS / "flex2.toml"), 1.0)
    direct.record = [r for r in over_can.record if r not in ("controller.sensor_fault", "controller.safe_mode")]
    resolution = 2 * np.pi / 65536
    settings = [f"{x}.encoder_resolution[{j}]={resolution!r}" for x in ("master", "slave") for j in (1, 2)]
    result, can_run, summary = run_scenario(over_can, tmp_path / "can")
    assert result.completed, result.error
    result, direct_run, _ = run_scenario(direct, tmp_path / "direct", settings)
    assert result.completed, result.error
    for j in (1, 2):
        for name in (f"controller.q_m[{j}]", f"controller.q_s[{j}]", f"controller.tau[{j}]", f"slave.q[{j}]"):
            assert np.array_equal(can_run[name], direct_run[name]), name
        assert len(np.unique(can_run[f"controller.q_m[{j}]"])) > 10
    routes = {c["route"]: c for c in summary["channels"] if c.get("kind") == "can"}
    assert set(routes) == {"master_encoders", "slave_encoders"}
    assert all(not r["fd"] and r["receiver"]["delivered"] == 2001 for r in routes.values())


@pytest.mark.parametrize("fmi", [2, 3])
def test_sensor_fault_freezes_the_observers_and_ramps_to_the_holding_torque(fmi):
    """sensor_fault: observers held, tau ramps linearly from its last valid value to g(q^) (the torque that
    holds the links at rest at q^; g from the sympy closed form of the reference) over fault_ramp_time = 0.1 s;
    the law resumes when the fault clears."""
    h = 5e-4
    with tempfile.TemporaryDirectory() as tmp:
        f = Fmu(fmus.archive("Flex2SlaveController", fmi), "c", pathlib.Path(tmp))
        f.enter_init()
        for j, (qm, qs) in enumerate(((0.5, 0.3), (0.8, 1.0)), start=1):
            f.set(f"q_m[{j}]", qm)
            f.set(f"q_s[{j}]", qs)
        f.slave.exitInitializationMode()
        for k in range(20):
            last = [f.get(f"tau[{j}]") for j in (1, 2)]   # the torque applied over the last valid step
            f.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        q_hat = [f.get(f"q_hat[{j}]") for j in (1, 2)]
        f.set("sensor_fault", True)
        assert [f.get(f"tau[{j}]") for j in (1, 2)] == pytest.approx(last, abs=1e-12)
        for k in range(20, 240):
            f.slave.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
            s = min((k - 19) * h / 0.1, 1.0)
            hold = ref.dynamics(ref.SLAVE)[2](*q_hat)
            for j in (1, 2):
                assert f.get(f"tau[{j}]") == pytest.approx(last[j - 1] + (hold[j - 1] - last[j - 1]) * s, abs=1e-9)
                assert f.get(f"q_hat[{j}]") == q_hat[j - 1]
        assert f.get("safe_mode")
        assert [f.get(f"tau[{j}]") for j in (1, 2)] == pytest.approx(hold, abs=1e-9)
        f.set("sensor_fault", False)
        f.slave.doStep(currentCommunicationPoint=240 * h, communicationStepSize=h)
        assert f.get(f"q_hat[1]") != q_hat[0] and not f.get("safe_mode")
        f.free()
