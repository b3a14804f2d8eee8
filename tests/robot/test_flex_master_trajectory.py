"""The generated flexible master (PandaFlex) follows the harmonic trajectory of the rigid generated masters,
q_d,j = traj_offset_j + sum_k traj_a<k>_j sin(k w t), checked against the URDF limits at initialization.

Tracking: under (9)-(12) the link error e = q - q_d of the continuous-time master obeys (15) exactly,
e'''' + k3m e''' + k2m e'' + k1m e' + k0m e = 0. The master starts at rest at q_d(0) = offset with the springs holding
gravity (q''(0) = q'''(0) = 0), so e(0) = 0, e'(0) = -q_d'(0), e''(0) = -q_d''(0) = 0, e'''(0) = -q_d'''(0), all from
the harmonic series; scipy integrates that linear ODE independently. The FMU's q - q_ref agrees to 1e-8 rad over 4 s
(measured 2.2e-10), which fails if any derivative up to q_d'''' of a harmonic were wrong."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.integrate import solve_ivp

from tests.robot.conftest import refused_at_initialization

ROOT = Path(__file__).resolve().parents[2]
MASTER = ROOT / "fmus" / "dist" / "fmi2" / "PandaFlexMasterRobot.fmu"
TABLE = ROOT / "build" / "robots" / "PandaFlex" / "PandaFlexMasterRobot" / "variables.toml"


def starts() -> dict:
    if not MASTER.is_file() or not TABLE.is_file():
        pytest.fail("the PandaFlex FMUs are missing: run `make robots`")
    return {v["name"]: v.get("start") for v in tomllib.loads(TABLE.read_text())["variable"]}


def refused(start_values: dict) -> list[str]:
    return refused_at_initialization(MASTER, start_values)


def test_flexible_master_has_the_rigid_masters_trajectory_parameters():
    rigid = {v["name"] for v in tomllib.loads((TABLE.parents[1].parent / "Panda" / "PandaMasterRobot" /
                                               "variables.toml").read_text())["variable"]}
    flexible = set(starts())
    for name in ("traj_offset", "traj_a1", "traj_a2", "traj_a3", "traj_omega", "q_min", "q_max", "qd_max"):
        assert name in rigid and name in flexible, name
    assert not {"q_d_offset", "q_d_amplitude", "q_d_omega"} & flexible


def test_flexible_master_refuses_a_trajectory_outside_the_limits():
    start = starts()
    # joint 4 of the Panda in [-3.0718, -0.0698], offset -1.5708: a1 + |a2| = 1.55 + 0.1 leaves the range
    assert start["q_min"][3] == -3.0718 and start["traj_offset"][3] == pytest.approx(-1.5708)
    messages = refused({"traj_a1[4]": 1.55, "traj_a2[4]": 0.1})
    assert any("trajectory of joint 4 leaves the joint limits" in m for m in messages), messages
    # velocity: joint 7's a3 sin(3 w t) at w = 2 pi 0.2 gives 3 w |a3| = 3.77 * 1.0 > 2.61 rad/s (URDF)
    assert start["qd_max"][6] == pytest.approx(2.61)
    messages = refused({"traj_a3[7]": 1.0})
    assert any("trajectory of joint 7 leaves the joint limits" in m for m in messages), messages
    ok = simulate_fmu(str(MASTER), stop_time=0.01, step_size=0.001, start_values={"traj_a1[4]": 1.4})
    assert len(ok["time"]) > 1


def test_flexible_master_tracks_the_harmonic_series_by_15():
    start = starts()
    w = start["traj_omega"]
    k = [1.0, 3.0, 6.0, 3.0]
    assert [start[f"k{i}m"] for i in range(4)] == k
    harmonics = {2: (0.05, -0.03), 5: (0.1, 0.0)}
    values = {}
    for j, (a2, a3) in harmonics.items():
        values[f"traj_a2[{j}]"], values[f"traj_a3[{j}]"] = a2, a3
    out = simulate_fmu(str(MASTER), stop_time=4.0, step_size=0.001, start_values=values, output_interval=0.001,
                       output=[f"{v}[{j}]" for j in harmonics for v in ("q", "q_ref")])
    t = out["time"]
    for j, (a2, a3) in harmonics.items():
        a = [start["traj_a1"][j - 1], a2, a3]
        ref = start["traj_offset"][j - 1] + sum(ak * np.sin((i + 1) * w * t) for i, ak in enumerate(a))
        assert np.allclose(out[f"q_ref[{j}]"], ref, rtol=0, atol=1e-12)
        e0 = [0.0, -sum(ak * (i + 1) * w for i, ak in enumerate(a)), 0.0,
              sum(ak * ((i + 1) * w) ** 3 for i, ak in enumerate(a))]
        sol = solve_ivp(lambda _, x: [x[1], x[2], x[3], -k[3] * x[3] - k[2] * x[2] - k[1] * x[1] - k[0] * x[0]],
                        (0.0, t[-1]), e0, t_eval=t, rtol=1e-12, atol=1e-14, method="DOP853")
        e = out[f"q[{j}]"] - out[f"q_ref[{j}]"]
        assert np.abs(e).max() > 0.1                      # a real transient, followed exactly
        assert np.abs(e - sol.y[0]).max() < 1e-8, (j, np.abs(e - sol.y[0]).max())
