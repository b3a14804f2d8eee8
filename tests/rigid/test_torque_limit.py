"""The rigid slave controllers' optional actuator limit tau_max: the Tables 3/5 start of cft4 asks for tens of kN."""
import numpy as np

from tests.rigid.helpers import run

LIMIT = (2000.0, 500.0, 300.0, 300.0)   # N, N m, N m, N m


def torques(memory, joints=4):
    return np.column_stack([memory[f"controller.tau[{i + 1}]"] for i in range(joints)])


def test_cft4_torque_is_clamped_only_when_a_limit_is_set(tmp_path):
    free, _ = run("cft4", tmp_path / "free", stop_time=0.05)
    overrides = [f"controller.tau_max[{i + 1}]={x}" for i, x in enumerate(LIMIT)]
    limited, _ = run("cft4", tmp_path / "limited", overrides, stop_time=0.05)
    peak_free = np.abs(torques(free)).max(axis=0)
    peak_limited = np.abs(torques(limited)).max(axis=0)
    assert np.all(peak_free > LIMIT)                       # the unlimited start exceeds every limit
    assert np.all(peak_limited <= np.array(LIMIT))         # and the limited one never does
    assert np.any(np.isclose(peak_limited, LIMIT))         # the limit is actually reached
