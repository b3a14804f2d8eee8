"""Claims of seed "rigid_master_slave_coordination" on the shipped scenarios arm2 and cft4 (0...20 s, 2 kHz):
bounded coordination errors after the transient, and a larger slave Kp gives a smaller ultimate error."""
from __future__ import annotations

import numpy as np
import pytest

from tests.rigid.helpers import FAMILIES, run, ultimate, window_max

ARM2_KP = (400.0, 400.0)                       # robots.md
CFT4_KP = (10000.0, 8000.0, 8000.0, 8000.0)    # Table 3
SLAVE_KP = {"arm2": ARM2_KP, "cft4": CFT4_KP}


def assert_coordinated(memory, joints: int) -> None:
    """Bounded coordination error after the transient, per joint:
    - no growth: max |e| over 15...20 s at most 1.1 x that over 5...10 s. The windows are 10 s apart, one
      period of the slowest coordinate of either trajectory (arm2: 2.5 s; cft4: 2.5 s and 10 s for q1),
      so a periodic steady state gives 1 (measured 0.97...1.0); a slowly diverging loop fails;
    - small: max |e| over the last half at most 5 % of the master's range of motion on that joint over the
      same half (measured 0.4...1.9 %, model errors included); a slave that lost the master is at ~50 %."""
    t = memory.time
    for i in range(1, joints + 1):
        error = f"controller.e[{i}]"
        assert np.all(np.isfinite(memory[error]))
        early, late = window_max(memory, error, 5.0, 10.0), window_max(memory, error, 15.0, 20.0)
        assert late <= 1.1 * early, (error, early, late)
        motion = np.ptp(memory[f"master.q[{i}]"][t >= 10.0])
        assert window_max(memory, error, 10.0, 20.0) <= 0.05 * motion, (error, motion)


@pytest.mark.parametrize("family", ["arm2", "cft4"])
def test_shipped_scenario_coordinates(family, tmp_path):
    memory, _ = run(family, tmp_path)
    assert_coordinated(memory, FAMILIES[family])


# The theory's setting for cft4: the slave plant without the friction the controller does not model,
# ideal encoders on both robots (the master's own friction only shapes q_m(t) and stays).
CFT4_THEORY = ([f"slave.{k}[{i}]=0" for k in ("Bv", "Bf1", "Bf2") for i in range(1, 5)]
               + [f"{x}.encoder_resolution[{i}]=0" for x in ("master", "slave") for i in range(1, 5)])


@pytest.mark.parametrize("family, setting", [("arm2", ()), ("cft4", ()), ("cft4", tuple(CFT4_THEORY))],
                         ids=["arm2", "cft4", "cft4-frictionless-ideal-encoders"])
def test_doubling_the_slave_kp_reduces_the_ultimate_error(family, setting, tmp_path):
    """Paper: "errors decrease as Kp increases". Two full runs, the slave controller's Kp doubled on every
    joint; every joint's max |e| and RMS of e over the last half must drop below 0.8 x (a clear decrease,
    not noise). Measured ratios about 0.43...0.56 (close to 1/2, i.e. roughly 1/Kp) in every case,
    friction and quantization included: no joint is an exception."""
    base_max, base_rms = ultimate(run(family, tmp_path / "base", setting)[1])
    doubled = [f"controller.Kp[{i + 1}]={2 * kp}" for i, kp in enumerate(SLAVE_KP[family])]
    high_memory, high_summary = run(family, tmp_path / "doubled", [*setting, *doubled])
    high_max, high_rms = ultimate(high_summary)
    for joint in range(FAMILIES[family]):
        assert high_max[joint] < 0.8 * base_max[joint], (joint + 1, base_max, high_max)
        assert high_rms[joint] < 0.8 * base_rms[joint], (joint + 1, base_rms, high_rms)
    assert_coordinated(high_memory, FAMILIES[family])
