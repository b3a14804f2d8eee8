"""The slave's encoder goes silent for good: the controller's safe behaviour (flex1_can)."""
import math

import numpy as np
import pytest
from fmpy import read_model_description

from orchestrator.testing import CanDropout, assert_completed, assert_flag_raised

FAULT_AT, TIMEOUT, STEP = 1.0, 0.005, 0.0005


def parameter(description, name):
    return float(next(v.start for v in description.modelVariables if v.name == name))


@pytest.fixture(scope="module")
def controller_description(robosync_fmus_dir):
    return read_model_description(str(robosync_fmus_dir / "fmi2" / "Flex1SlaveController.fmu"))


def test_safe_behaviour_freezes_the_observers_and_ramps_to_the_holding_torque(robosync_simulate,
                                                                           controller_description):
    run = robosync_simulate("flex1_can", stop_time=1.5, can_events=[CanDropout("slave_encoders", FAULT_AT, 99.0)])
    assert_completed(run)
    raised = assert_flag_raised(run, "controller.safe_mode", between=(FAULT_AT, FAULT_AT + 2 * TIMEOUT))
    assert raised == pytest.approx(FAULT_AT + TIMEOUT, abs=STEP + 1e-9)
    t, tau, q_hat = run.time, run["controller.tau[1]"], run["controller.q_hat[1]"]
    during = t >= raised
    assert np.all(run["controller.safe_mode"][during] == 1)
    assert np.ptp(q_hat[during]) == 0.0                         # observers frozen

    m, g0, length = (parameter(controller_description, n) for n in ("m", "g0", "l"))
    ramp = parameter(controller_description, "fault_ramp_time")
    holding = 0.5 * m * g0 * length * math.sin(q_hat[during][0])   # static torque that holds the link at q_hat
    assert tau[t >= raised + ramp + STEP] == pytest.approx(holding, rel=1e-12)
    last_valid = tau[t < raised][-1]
    ramping = during & (t <= raised + ramp)
    expected = last_valid + (holding - last_valid) * np.clip((t[ramping] - raised + STEP) / ramp, 0, 1)
    assert np.max(np.abs(tau[ramping] - expected)) < 0.02 * abs(holding - last_valid)
