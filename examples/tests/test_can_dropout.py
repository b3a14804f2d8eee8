"""The master's encoder frames over the virtual CAN bus (flex1_can, lockstep) drop out, break, are spoofed.

flex1_can: frames every communication step (0.5 ms), receive timeout 5 ms (10 frames), the fault flag
goes to the slave controller's sensor_fault input, which switches it to its safe behaviour.
"""
import numpy as np
import pytest

from orchestrator.testing import (CanCorruption, CanDropout, CanFrame, assert_completed, assert_flag_never_raised,
                                  assert_flag_raised)

STEP, TIMEOUT = 0.0005, 0.005
RESOLUTION = 9.587379924285257e-05         # rad per count: the 16-bit encoders of flex1_can


def test_a_dropout_shorter_than_the_timeout_raises_nothing(robosync_simulate):
    run = robosync_simulate("flex1_can", stop_time=2.0, can_events=[CanDropout("master_encoders", 1.0, 1.003)])
    assert_completed(run)
    assert_flag_never_raised(run, "controller.safe_mode")
    receiver = run.channel("master_encoders")["receiver"]
    assert receiver["missing"] == round(0.003 / STEP) and receiver["timeouts"] == 0


def test_a_long_dropout_switches_to_safe_mode_until_frames_return(robosync_simulate):
    start, end = 1.0, 1.2
    run = robosync_simulate("flex1_can", stop_time=2.0, can_events=[CanDropout("master_encoders", start, end)])
    raised = assert_flag_raised(run, "controller.safe_mode", between=(start, end))
    assert raised == pytest.approx(start + TIMEOUT, abs=STEP + 1e-9)
    assert run.intervals("controller.sensor_fault") == [(raised, pytest.approx(end, abs=1e-9))]
    receiver = run.channel("master_encoders")["receiver"]
    assert receiver["missing"] == round((end - start) / STEP) and receiver["timeouts"] == 1
    assert run.channel("slave_encoders")["receiver"]["timeouts"] == 0


def test_corrupted_frames_are_caught_by_the_crc_and_never_delivered(robosync_simulate):
    start, end = 1.0, 1.002                  # 4 frames, shorter than the timeout
    run = robosync_simulate("flex1_can", stop_time=1.5, can_events=[CanCorruption("master_encoders", start, end)])
    receiver = run.channel("master_encoders")["receiver"]
    assert receiver["crc_errors"] == 4 and receiver["missing"] == 4
    assert receiver["delivered"] == receiver["received"] - 4
    assert_flag_never_raised(run, "controller.safe_mode")


def test_a_spoofed_frame_reaches_the_controller_and_the_genuine_one_is_a_duplicate(robosync_simulate):
    counts = 10_000
    run = robosync_simulate("flex1_can", stop_time=1.5, can_events=[CanFrame("master_encoders", 1.0, counts=(counts,))])
    at = run.time.searchsorted(1.0)
    assert run["controller.q_m[1]"][at] == pytest.approx(counts * RESOLUTION, rel=1e-12)
    assert run["controller.q_m[1]"][at + 1] == pytest.approx(run["master.q[1]"][at + 1], abs=RESOLUTION)
    assert run.channel("master_encoders")["receiver"]["duplicates"] == 1
    assert_completed(run)


def test_without_faults_the_can_loop_equals_the_direct_connection(robosync_simulate):
    """The same 16-bit encoders on direct connections (flex1) give the same run, sample for sample."""
    over_can = robosync_simulate("flex1_can", stop_time=2.0)
    direct = robosync_simulate("flex1", {"master.encoder_resolution[1]": RESOLUTION,
                                         "slave.encoder_resolution[1]": RESOLUTION}, stop_time=2.0)
    assert_flag_never_raised(over_can, "controller.safe_mode")
    for name in ("controller.e[1]", "controller.tau[1]", "slave.q[1]"):
        np.testing.assert_array_equal(over_can[name], direct[name], err_msg=name)
