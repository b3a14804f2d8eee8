"""`orchestrator tune SCENARIO`: controllers found by FMU model name, FMU defaults merged with the scenario
and --set values, the rigid M(q) and g(q) checked against the plant FMUs themselves (accelerations from rest)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator.scenario import load_scenario
from orchestrator.tuning import (FlexGains, FlexReport, RigidReport, arm2_mass_matrix, cft4_gravity, cft4_mass_matrix,
                                 flex_k0_stability_limit, flex_ultimate_amplitude, merged_parameters, tune_scenario)

ROOT = Path(__file__).resolve().parents[2]
PAPER = FlexGains.from_parameters({})


def _fmu(name: str) -> Path:
    path = ROOT / "fmus" / "dist" / "fmi2" / f"{name}.fmu"
    if not path.is_file():
        pytest.fail(f"fmus/dist/fmi2/{name}.fmu is missing: run `make fmus` first")
    return path


def _tune(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator", "tune", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def test_flex1_tune_reads_defaults_overrides_and_the_master_amplitude():
    _fmu("Flex1SlaveController")
    scenario = load_scenario(ROOT / "scenarios" / "flex1.toml")
    [tuned] = tune_scenario(scenario, ["controller.k1=41", "master.q_d_amplitude=0.25"])
    assert tuned.instance == "controller" and isinstance(tuned.report, FlexReport)
    gains = FlexGains(k=(65.0, 41.0, 10.0, 4.0), gamma=(40.0, 700.0, 4000.0, 1000.0))
    assert tuned.report.gains == gains
    assert tuned.report.k0_limit == pytest.approx(flex_k0_stability_limit(gains), rel=1e-9)
    assert tuned.report.ultimate_amplitude == pytest.approx(flex_ultimate_amplitude(gains, amplitude=0.25), rel=1e-12)


def test_cli_tune_flex1_prints_the_limit_and_warns_beyond_it():
    done = _tune(ROOT / "scenarios" / "flex1.toml")
    assert done.returncode == 0, done.stderr
    assert f"k0 < {flex_k0_stability_limit(PAPER):.6g}" in done.stdout and "WARNING" not in done.stdout
    done = _tune(ROOT / "scenarios" / "flex1.toml", "--set", "controller.k0=90")
    assert done.returncode == 1 and "not Hurwitz" in done.stdout and "unstable gains in controller" in done.stderr


def test_cli_tune_fleet_checks_every_replica():
    done = _tune(ROOT / "scenarios" / "flex1.toml", "--slaves", "3", "--set", "controller2.k0=95")
    assert done.returncode == 1
    assert all(f"[controller{k}] Flex1SlaveController" in done.stdout for k in (1, 2, 3))
    assert "unstable gains in controller2\n" in done.stderr.replace(" (see WARNING lines)", "\n")


def test_cli_tune_bad_input():
    done = _tune(ROOT / "scenarios" / "nonexistent.toml")
    assert done.returncode == 2 and "scenario file not found" in done.stderr
    done = _tune(ROOT / "scenarios" / "flex1.toml", "--set", "robot.k0=1")
    assert done.returncode == 2 and "unknown instance 'robot'" in done.stderr


@pytest.mark.parametrize("scenario, n", [("arm2", 2), ("cft4", 4)])
def test_rigid_tune_of_the_shipped_scenarios_is_stable(scenario, n):
    _fmu(f"{scenario.capitalize()}SlaveController")
    [tuned] = tune_scenario(load_scenario(ROOT / "scenarios" / f"{scenario}.toml"))
    assert isinstance(tuned.report, RigidReport) and len(tuned.report.eigenvalues) == 6 * n
    assert tuned.stable and tuned.report.spectral_radius < 1
    assert sorted(set(tuned.report.joints)) == list(range(1, n + 1))


def test_cli_tune_rigid_warns_for_a_gain_too_high_for_the_step():
    done = _tune(ROOT / "scenarios" / "arm2.toml", "--set", "controller.Lp1=6000")
    assert done.returncode == 1 and "spectral radius" in done.stdout and "> 1" in done.stdout


def _accelerations_from_rest(fmu: Path, parameters: dict, torque: np.ndarray, h: float = 1e-3) -> np.ndarray:
    """2 (q(h) - q(0)) / h^2 of the plant FMU from rest under a constant torque: q'' (0) + O(h^2)."""
    import fmpy
    n = len(torque)
    start = {**parameters, **{f"tau[{i + 1}]": float(torque[i]) for i in range(n)}}
    result = fmpy.simulate_fmu(str(fmu), stop_time=h, step_size=h, output_interval=h, start_values=start,
                               output=[f"q[{i + 1}]" for i in range(n)])
    q = np.array([[row[f"q[{i + 1}]"] for i in range(n)] for row in (result[0], result[-1])])
    return 2 * (q[1] - q[0]) / h ** 2


@pytest.mark.parametrize("family, n, mass_matrix", [("Arm2", 2, arm2_mass_matrix), ("Cft4", 4, cft4_mass_matrix)])
def test_mass_matrix_is_the_plant_fmus(family, n, mass_matrix):
    """The plant FMU (its own C serial-chain dynamics) accelerates by M^-1 (tau - g) from rest: unit torque
    steps give the columns of M^-1. Friction and encoder quantization off; configuration away from zero."""
    from orchestrator.fmu import read_description
    plant = _fmu(f"{family}SlavePlant")
    description = read_description(plant)
    q0 = [0.05, 0.4, -0.7, 1.3][:n] if family == "Cft4" else [0.3, 0.9]
    off = {name: 0.0 for name in description.variables
           if name.split("[")[0] in ("Bv", "Bf1", "Bf2", "encoder_resolution")}
    parameters = {**off, **{f"q0[{i + 1}]": q0[i] for i in range(n)}}
    base = _accelerations_from_rest(plant, parameters, np.zeros(n))
    columns = [_accelerations_from_rest(plant, parameters, 10.0 * np.eye(n)[i]) - base for i in range(n)]
    inverse_fmu = np.array(columns).T / 10.0
    values = {v.name: float(v.start) for v in description.variables.values()
              if v.causality == "parameter" and isinstance(v.start, (int, float)) and not isinstance(v.start, bool)}
    ours = np.linalg.inv(mass_matrix(values, q0))
    np.testing.assert_allclose(inverse_fmu, ours, rtol=1e-4, atol=1e-4 * np.max(np.abs(ours)))
    if family == "Cft4":          # and gravity: q''(0) = -M^-1 g(q0) with no torque
        np.testing.assert_allclose(base, -ours @ cft4_gravity(values, q0), rtol=1e-4, atol=1e-4 * np.max(np.abs(base)))


def test_merged_parameters_prefer_the_scenario():
    from orchestrator.scenario import apply_overrides, build_system
    _fmu("Flex1SlaveController")
    scenario = load_scenario(ROOT / "scenarios" / "flex1.toml")
    system, _ = build_system(apply_overrides(scenario, ["controller.k2=11"]))
    values = merged_parameters(system.instances["controller"])
    assert values["k2"] == 11 and values["k0"] == 65.0 and values["observer_held_torque"] is False
