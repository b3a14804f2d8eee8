"""The generated Panda (7 joints, scenarios/panda.toml: master = the URDF's robot, slave = the same with link
masses and inertias x 1.15, gains proposed by `orchestrator robot build`) coordinates under the rigid controller
(2), (4), (6), (8), and doubling the slave's Kp on every joint reduces the ultimate error (paper's claim).
20 s at 2 kHz; ultimate = max |e| over the last half (10...20 s)."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from tests.robot.conftest import run_generated

ROOT = Path(__file__).resolve().parents[2]
JOINTS = 7


def run(out: Path, overrides=()):
    memory, summary = run_generated("Panda", "panda", out, overrides)
    return memory, [j["max_abs_error_last_half"] for j in summary["metrics"]["joints"]]


def slave_kp() -> list[float]:
    table = tomllib.loads((ROOT / "build" / "robots" / "Panda" / "PandaSlaveController" / "variables.toml").read_text())
    return next(v["start"] for v in table["variable"] if v["name"] == "Kp")


def test_panda_coordinates_and_doubling_kp_reduces_the_ultimate_error(tmp_path):
    """Coordinated: every joint's ultimate max |e| is at most 5 % of the master's range of motion over the same
    half and does not grow (max |e| over 15...20 s <= 1.1 x that over 10...15 s; the trajectory's period is 5 s).
    Kp doubled: every joint's ultimate max |e| below the base value, the worst joint's below 0.95 x and their median
    below 0.8 x. Measured (gains designed along the trajectory, issue 25): max |e| 1.64, 0.885, 2.05, 0.079, 2.82,
    2.80, 1.41 mrad (tune predicted 1.73, 0.80, 2.14, 0.14, 3.73, 2.89, 1.31); ratios 0.47, 0.42, 0.48, 0.96, 0.50,
    0.46, 0.56 (joints 1..7): joint 4's error, 0.05 % of its amplitude, is no longer the loop's but the
    observers' share (Lp1, Lp2 unchanged)."""
    memory, base = run(tmp_path / "base")
    t = memory.time
    for i in range(1, JOINTS + 1):
        e = np.abs(memory[f"controller.e[{i}]"])
        assert np.all(np.isfinite(e))
        motion = np.ptp(memory[f"master.q[{i}]"][t >= 10.0])
        assert base[i - 1] <= 0.05 * motion, (i, base[i - 1], motion)
        assert e[t >= 15.0].max() <= 1.1 * e[(t >= 10.0) & (t < 15.0)].max(), i
    doubled = [f"controller.Kp[{i + 1}]={2 * kp!r}" for i, kp in enumerate(slave_kp())]
    _, high = run(tmp_path / "doubled", doubled)
    print("Panda ultimate max |e| [rad]:", [f"{x:.3g}" for x in base], "Kp doubled:", [f"{x:.3g}" for x in high],
          "ratio:", [f"{h / b:.2f}" for h, b in zip(high, base)])
    ratios = [h / b for h, b in zip(high, base)]
    worst = int(np.argmax(base))
    assert all(r < 1.0 for r in ratios) and ratios[worst] < 0.95 and float(np.median(ratios)) < 0.8, \
        [f"{r:.2f}" for r in ratios]
