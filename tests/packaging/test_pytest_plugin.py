"""The pytest plugin (pytest11 entry point) and the helpers of orchestrator.testing, against facts
computed here from the recorded arrays, the scenario's timing and the FMU parameters."""
from __future__ import annotations

import importlib.metadata
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from orchestrator.testing import (CanCorruption, CanDropout, CanFrame, InjectionError, assert_completed,
                                  assert_coordinated, assert_flag_never_raised, assert_flag_raised,
                                  assert_rms_error_below, assert_torque_below, assert_ultimate_error_below,
                                  in_loopback_namespace, simulate)
from tests.conftest import FLEX1_NAMES, fmu_path

STEP = 0.0005


@pytest.fixture(scope="module")
def flex1_run(tmp_path_factory):
    for name in FLEX1_NAMES:
        fmu_path(2, name)
    return simulate("flex1", {"controller.k0": 65}, stop_time=4.0, output_dir=tmp_path_factory.mktemp("flex1"))


def test_the_plugin_is_registered_through_the_pytest11_entry_point():
    points = [p for p in importlib.metadata.entry_points(group="pytest11") if p.name == "robosync"]
    assert [p.value for p in points] == ["orchestrator.pytest_plugin"]
    assert points[0].dist.name == "robosync"


def test_simulation_arrays_and_metrics_agree_with_the_summary(flex1_run):
    run = flex1_run
    assert_completed(run)
    assert run.time[0] == 0.0 and run.time[-1] == pytest.approx(4.0) and len(run.time) == 4001   # 1 ms recording
    e = run["controller.e[1]"]
    assert isinstance(e, np.ndarray) and e.shape == run.time.shape
    np.testing.assert_array_equal(e, run["slave.q[1]"] - run["master.q[1]"])          # e = q_s - q_m, connected
    joint, = run.joints
    assert joint.joint == 1 and joint.errors == ("controller.e[1]",)
    assert joint.max_abs_error == np.max(np.abs(e))
    late = run.time >= 2.0
    assert joint.max_abs_error_last_half == np.max(np.abs(e[late]))
    assert joint.rms_error_last_half == pytest.approx(np.sqrt(np.mean(e[late] ** 2)), rel=1e-12)
    assert joint.max_abs_torque == np.max(np.abs(run["controller.tau[1]"]))
    assert run.max_abs_error_after(3.0) == {1: np.max(np.abs(e[run.time >= 3.0]))}
    assert run.summary["status"] == "completed" and (run.output_dir / "summary.json").is_file()
    assert not (run.output_dir / "results.csv").exists()                  # write_files=False by default
    with pytest.raises(KeyError, match=r"'controller\.ee\[1\]' was not recorded \(close: controller\.e\[1\]"):
        run["controller.ee[1]"]


def test_assert_helpers_pass_and_fail_with_the_numbers(flex1_run):
    run = flex1_run
    e, t = np.abs(run["controller.e[1]"]), run.time
    late = float(np.max(e[t >= 2.0]))
    assert_coordinated(run, tolerance=late * 1.001)
    with pytest.raises(AssertionError) as failure:
        assert_coordinated(run, tolerance=late * 0.999)
    assert f"joint 1: max |e| for t >= 2 s = {late:.6g} > {late * 0.999:.6g}" in str(failure.value)

    final = float(np.max(e[t >= 3.6 - 1e-9]))                              # the last 10 % of 4 s
    assert_ultimate_error_below(run, final * 1.001)
    with pytest.raises(AssertionError, match=rf"max \|e\| for t >= 3\.6 s = {final:.6g} >"):
        assert_ultimate_error_below(run, final * 0.999)

    rms = run.joints[0].rms_error_last_half
    with pytest.raises(AssertionError, match=rf"RMS e over the last half = {rms:.6g} >"):
        assert_rms_error_below(run, rms * 0.999)
    assert_rms_error_below(run, rms * 1.001)
    torque = float(np.max(np.abs(run["controller.tau[1]"])))
    with pytest.raises(AssertionError, match=rf"max \|tau\| = {torque:.6g} >= {torque:.6g}"):
        assert_torque_below(run, torque)
    assert_torque_below(run, torque * 1.001)


def test_a_failed_run_is_reported_by_assert_completed(tmp_path):
    unstable = {"controller.k0": 120.0, "controller.tau_max[1]": 0.0}   # past the k0 limit, no torque limit
    run = simulate("flex1", unstable, stop_time=20.0, output_dir=tmp_path)
    assert not run.completed and run.summary["status"] == "failed"
    with pytest.raises(AssertionError, match=r"the run stopped at t = [0-9.]+ s \(step \d+ of 40000\)"):
        assert_completed(run)


def test_can_events_in_a_lockstep_run(tmp_path):
    """flex1_can: one frame per 0.5 ms step, timeout 5 ms. Dropout of 20 ms from 0.2 s, 3 corrupted frames
    from 0.4 s, one spoofed frame at 0.45 s: the counters and the flag follow from that arithmetic."""
    events = [CanDropout("master_encoders", 0.2, 0.22), CanCorruption("slave_encoders", 0.4, 0.4015),
              CanFrame("slave_encoders", 0.45, counts=(1234,))]
    run = simulate("flex1_can", stop_time=0.5, output_dir=tmp_path, can_events=events)
    master = run.channel("master_encoders")["receiver"]
    slave = run.channel("slave_encoders")
    assert master["missing"] == 40 and master["timeouts"] == 1 and master["crc_errors"] == 0
    assert slave["receiver"]["crc_errors"] == 3 and slave["receiver"]["missing"] == 3
    assert slave["receiver"]["duplicates"] == 1 and slave["receiver"]["timeouts"] == 0
    assert slave["injected_by_test"] == {"frames": 1, "corrupted": 3}
    assert run.intervals("controller.sensor_fault") == [(pytest.approx(0.205), pytest.approx(0.22))]
    assert assert_flag_raised(run, "can.master_encoders.fault") == pytest.approx(0.205)
    assert_flag_never_raised(run, "can.slave_encoders.fault")
    at = run.time.searchsorted(0.45 - 1e-9)
    resolution = 9.587379924285257e-05
    assert run["controller.q_s[1]"][at] == pytest.approx(1234 * resolution, rel=1e-12)
    with pytest.raises(AssertionError, match=r"can.master_encoders.fault was not raised in \[0.3, 0.5\] s "
                                             r"\(raised at: 0.205 s"):
        assert_flag_raised(run, "can.master_encoders.fault", between=(0.3, 0.5))


def test_a_run_without_events_is_unchanged_by_the_injection_machinery(tmp_path):
    plain = simulate("flex1_can", stop_time=0.3, output_dir=tmp_path / "a")
    late = simulate("flex1_can", stop_time=0.3, output_dir=tmp_path / "b",
                    can_events=[CanDropout("master_encoders", 10.0, 11.0)])       # after the end
    for name in plain.signals:
        np.testing.assert_array_equal(plain[name], late[name], err_msg=name)


@pytest.mark.parametrize("scenario, event, message", [
    ("flex1_can", CanDropout("no_such_route", 0.1, 0.2), "names route 'no_such_route', the [can] section has "
                                                         "master_encoders, slave_encoders"),
    ("flex1", CanDropout("master_encoders", 0.1, 0.2), "CAN events need a scenario with a [can] section"),
    ("flex1_can", CanDropout("master_encoders", 0.2, 0.1), "end 0.1 must be after start 0.2"),
    ("flex1_can", CanFrame("master_encoders", 0.1), "give counts or data (one of them)"),
    ("flex1_can", "drop master_encoders", "must be a CanDropout, CanCorruption or CanFrame, got 'drop master"),
])
def test_bad_events_are_clear_errors(tmp_path, scenario, event, message):
    with pytest.raises(InjectionError) as error:
        simulate(scenario, stop_time=0.1, output_dir=tmp_path, can_events=[event])
    assert message in str(error.value)


def test_in_loopback_namespace_inside_unshare():
    if shutil.which("unshare") is None:
        pytest.skip("unshare (util-linux) is not installed")
    code = "from orchestrator.testing import in_loopback_namespace as f; print(f())"
    proc = subprocess.run(["unshare", "--net", sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    if proc.returncode != 0:
        pytest.skip(f"cannot create a network namespace here: {proc.stderr.strip()}")
    assert proc.stdout.strip() == "True"


def test_fixtures_and_markers_in_a_users_test_file(tmp_path):
    (tmp_path / "test_user.py").write_text(textwrap.dedent('''
        import pytest
        from orchestrator.testing import assert_completed

        def test_simulate_writes_into_tmp_path(robosync_simulate, tmp_path, robosync_fmus_dir, robosync_scenarios_dir):
            first = robosync_simulate("flex1", stop_time=0.01)
            second = robosync_simulate("flex1", ["controller.k0=70"], stop_time=0.01)
            assert_completed(first)
            assert first.output_dir == tmp_path / "run1" and second.output_dir == tmp_path / "run2"
            assert (robosync_fmus_dir / "fmi3" / "Flex1SlavePlant.fmu").is_file()
            assert (robosync_scenarios_dir / "flex1.toml").is_file()

        @pytest.mark.robosync_netns
        def test_needs_a_namespace():
            pass
    '''))
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", "test_user.py"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert "1 passed" in proc.stdout, proc.stdout + proc.stderr
    if in_loopback_namespace():
        assert "2 passed" in proc.stdout
    else:
        assert "1 skipped" in proc.stdout and "needs a loopback-only network namespace" in proc.stdout
    assert not list(tmp_path.glob("results*"))
    markers = subprocess.run([sys.executable, "-m", "pytest", "--markers", "-p", "no:cacheprovider"],
                             cwd=tmp_path, capture_output=True, text=True, timeout=120).stdout
    assert "@pytest.mark.robosync_netns:" in markers and "@pytest.mark.robosync_native:" in markers


def test_a_frame_that_does_not_fit_the_route_fails_the_run_with_a_message(tmp_path):
    run = simulate("flex1_can", stop_time=0.1, output_dir=tmp_path,
                   can_events=[CanFrame("master_encoders", 0.05, counts=(1, 2))])        # one joint per frame
    assert not run.completed and run.summary["status"] == "failed"
    assert run.result.time_reached == pytest.approx(0.05)
    assert "2 counts for 1 joints" in str(run.result.error)
    with pytest.raises(AssertionError, match="the run stopped at t = 0.05 s"):
        assert_completed(run)


def test_fleet_metrics_are_the_worst_slave(tmp_path):
    run = simulate("flex1_fleet", stop_time=0.5, output_dir=tmp_path)
    joint, = run.joints
    slaves = run.summary["metrics"]["slaves"]
    assert joint.errors == tuple(f"controller{k}.e[1]" for k in range(1, len(slaves) + 1)) and len(slaves) > 1
    late = run.time >= 0.4
    worst = max(float(np.max(np.abs(run[name][late]))) for name in joint.errors)
    assert run.max_abs_error_after(0.4) == {1: worst}
    assert joint.max_abs_error == max(float(np.max(np.abs(run[name]))) for name in joint.errors)
    with pytest.raises(AssertionError, match=rf"max \|e\| for t >= 0.4 s = {worst:.6g} >"):
        assert_coordinated(run, tolerance=worst * 0.999, after=0.4)


def test_overrides_as_a_mapping_with_numpy_values_equal_the_command_line_form(tmp_path):
    as_mapping = simulate("flex1", {"controller.k0": np.float64(60.0), "master.q_d_amplitude": np.int64(0)},
                          stop_time=0.5, output_dir=tmp_path / "a")
    as_text = simulate("flex1", ["controller.k0=60.0", "master.q_d_amplitude=0"], stop_time=0.5,
                       output_dir=tmp_path / "b")
    default = simulate("flex1", stop_time=0.5, output_dir=tmp_path / "c")
    np.testing.assert_array_equal(as_mapping["controller.tau[1]"], as_text["controller.tau[1]"])
    assert not np.array_equal(as_mapping["controller.tau[1]"], default["controller.tau[1]"])
