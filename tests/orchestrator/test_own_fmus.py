"""The orchestrator on its own small test FMUs (tests/orchestrator/fmus/, built by `make test-fmus`), FMI 2.0
and 3.0: results against fmpy.simulate_fmu (another master driving the same FMU) and analytic facts."""
from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import fmpy
import numpy as np
import pytest

from conftest import ROOT
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario

STEP, STOP = 0.01, 1.0


def own_fmu(version: int, name: str):
    path = ROOT / "build" / "test_fmus" / f"fmi{version}" / f"{name}.fmu"
    if not path.is_file():
        pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make test-fmus` first")
    return path


def one_instance(tmp_path, version: int, name: str, instance: str, extra: str = "") -> "Path":
    path = tmp_path / f"{name}{version}.toml"
    path.write_text(f'name = "{name.lower()}{version}"\n[algorithm]\nstep = {STEP}\nstop_time = {STOP}\n'
                    f'[instances.{instance}]\nfmu = "{own_fmu(version, name).as_posix()}"\n{extra}')
    return path


def run(tmp_path, version, name, instance, extra=""):
    scenario = load_scenario(one_instance(tmp_path, version, name, instance, extra))
    scenario.write_plots = False
    result, memory, summary = run_scenario(scenario, tmp_path / f"out{version}")
    return result, memory, summary


def fmpy_reference(version: int, name: str, **kwargs):
    return fmpy.simulate_fmu(str(own_fmu(version, name)), stop_time=STOP, output_interval=STEP, **kwargs)


def assert_same_as_fmpy(memory, reference, instance: str, names: list[str]):
    """Same rows, same times, the same values. fmpy's step is the difference of its grid times
    ((n+1)*h - n*h, not always h bit for bit), ours is h: values agree to rounding (1e-12)."""
    assert memory.rows == len(reference)
    np.testing.assert_allclose(memory.time, reference["time"], rtol=0, atol=1e-12)
    for name in names:
        np.testing.assert_allclose(memory[f"{instance}.{name}"], reference[name], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("version", [2, 3])
def test_bouncing_ball_events_inside_do_step(tmp_path, version):
    result, memory, summary = run(tmp_path, version, "BouncingBall", "ball")
    assert result.completed and summary["status"] == "completed"
    assert_same_as_fmpy(memory, fmpy_reference(version, "BouncingBall"), "ball", ["h", "v", "bounces"])
    # analytic: first contact at sqrt(2 h0 / g), then a parabola with v+ = e g t1 (h0 = 1, g = 9.81, e = 0.7)
    t1 = math.sqrt(2 * 1.0 / 9.81)
    v_up = 0.7 * 9.81 * t1
    s = 1.0 - t1
    assert memory["ball.h"][-1] == pytest.approx(v_up * s - 0.5 * 9.81 * s * s, abs=1e-12)
    assert memory["ball.bounces"][np.searchsorted(memory.time, t1)] == 1 and memory["ball.bounces"][0] == 0


@pytest.mark.parametrize("version", [2, 3])
def test_termination_is_a_normal_end_like_fmpy(tmp_path, version):
    """t_end = 0.35: fmpy ends with a row at 0.35 (FMI 2: fmi2LastSuccessfulTime; FMI 3: the completed step)."""
    path = one_instance(tmp_path, version, "Terminator", "clock", '[plots]\npositions = ["clock.x"]\n')
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(path), "--output", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    message = "t_end = 0.35 reached: ending the simulation"
    assert done.stderr.splitlines() == [f"[clock] discard: {message}"]
    assert f"terminated: instance 'clock' ended the simulation at t=0.35 s: {message}" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "terminated" and summary["results_csv"] == "results.csv"
    assert summary["terminated"]["instance"] == "clock" and summary["terminated"]["message"] == message
    assert summary["terminated"]["time"] == pytest.approx(0.35, abs=1e-12) and summary["steps_done"] == 35
    assert "positions.png" in summary["plots"] and (out / "positions.png").is_file()
    with open(out / "results.csv") as f:
        rows = list(csv.reader(f))
    reference = fmpy_reference(version, "Terminator")
    assert rows[0] == ["time", "clock.x", "clock.steps"] and len(rows) - 1 == len(reference) == 36
    ours = np.array(rows[1:], dtype=float)
    np.testing.assert_allclose(ours[:, 0], reference["time"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours[:, 1], reference["x"], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(ours[:, 2], reference["steps"])
    assert ours[-1, 1] == pytest.approx(2.0 * 0.35)                  # x = rate * t_end


@pytest.mark.parametrize("version", [2, 3])
def test_termination_in_a_system_steps_the_others_to_the_same_point(tmp_path, version):
    """A second instance after the terminating one still steps at that point: every column ends at 0.35."""
    path = one_instance(tmp_path, version, "Terminator", "clock",
                        f'[instances.ball]\nfmu = "{own_fmu(version, "BouncingBall").as_posix()}"\n')
    scenario = load_scenario(path)
    scenario.write_plots = False
    result, memory, summary = run_scenario(scenario, tmp_path / "out")
    assert result.completed and result.terminated["instance"] == "clock"
    ball = fmpy.simulate_fmu(str(own_fmu(version, "BouncingBall")), stop_time=0.35, output_interval=STEP)
    np.testing.assert_allclose(memory["ball.h"], ball["h"], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("version", [2, 3])
def test_messages_at_every_level(tmp_path, version):
    path = one_instance(tmp_path, version, "Logger", "log")
    for verbose, info in ((False, 0), (True, 1 + 100)):       # info: at initialization and at every step
        out = tmp_path / f"out{verbose}"
        done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(path), "--output", str(out),
                               "--no-plots", *(["-v"] if verbose else [])], capture_output=True, text=True,
                              timeout=120)
        assert done.returncode == 0, done.stderr
        counts = json.loads((out / "summary.json").read_text())["fmu_messages"]["log"]
        expected = {"warning": 1, "discard": 1, "error": 1, "fatal": 1, **({"info": info} if info else {})}
        assert counts == expected
        lines = done.stderr.splitlines()
        assert "[log] warning: a warning" in lines and "[log] fatal: a fatal-level message (the call still " \
                                                       "succeeds)" in lines
        assert ("[log] info: step 100 to t=1" in lines) is verbose
        assert len(lines) == sum(expected.values())
        log = (out / "fmu.log").read_text().splitlines()
        assert len(log) == sum(expected.values()) and log[0].startswith("[log] ")
