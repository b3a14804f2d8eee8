"""`orchestrator tune --propose` on the generated robots: proposed rigid gains (2), (4), (6) whose sampled
linearized loop is stable at the scenario's step (spectral radius < 1), the same gains the scenario skeleton's
FMUs carry, and still stable when the step is ten times longer (the proposal backs off)."""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from orchestrator.cli import main
from orchestrator.scenario import load_scenario
from orchestrator.tuning import tune_scenario

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("robot", ["Panda", "UR5"])
def test_proposed_gains_are_stable_and_used_by_the_skeleton(robot):
    scenario = load_scenario(ROOT / "scenarios" / f"{robot.lower()}.toml")
    [tuned] = tune_scenario(scenario, propose=True)
    assert tuned.stable and tuned.report.spectral_radius < 1.0
    table = tomllib.loads((ROOT / "build" / "robots" / robot / f"{robot}SlaveController" / "variables.toml")
                          .read_text())
    starts = {v["name"]: v.get("start") for v in table["variable"]}
    for k in ("Kp", "Kd", "Lp1", "Lp2"):
        assert np.allclose(getattr(tuned.report.gains, k), starts[k], rtol=1e-12), k
    [own] = tune_scenario(load_scenario(ROOT / "scenarios" / f"{robot.lower()}.toml"))
    assert own.stable


def test_proposal_backs_off_at_a_long_step(capsys):
    scenario = load_scenario(ROOT / "scenarios" / "panda.toml")
    scenario.step = 0.005
    [own] = tune_scenario(scenario)
    assert not own.stable                   # the 2 kHz gains are unstable at 200 Hz
    scenario = load_scenario(ROOT / "scenarios" / "panda.toml")
    scenario.step = 0.005
    [proposed] = tune_scenario(scenario, propose=True)
    assert proposed.stable and proposed.report.spectral_radius < 1.0
    assert main(["tune", str(ROOT / "scenarios" / "panda.toml"), "--propose"]) == 0
    assert "--set controller.Kp[7]=" in capsys.readouterr().out


def test_tune_checks_the_generated_flexible_controller():
    """§7 checks for the elastic Panda: lambda(s) Hurwitz with the §8 gains, the predicted amplitude taken for
    the joint with the largest a w^4 (0.2 rad at 2 pi 0.2 rad/s)."""
    from orchestrator.tuning import FlexGains, flex_ultimate_amplitude
    [tuned] = tune_scenario(load_scenario(ROOT / "scenarios" / "panda_flex.toml"))
    assert tuned.stable and tuned.report.hurwitz
    expected = flex_ultimate_amplitude(FlexGains.from_parameters({}), 0.2, 2 * np.pi * 0.2)
    assert tuned.report.ultimate_amplitude == pytest.approx(expected, rel=1e-12)   # the largest over the joints
    assert f"{expected:.6g}" in tuned.format()
