"""The command line, as a user runs it: bad input gives one line naming file/key/instance and reason."""
from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from conftest import FLEX1_NAMES, ROOT, fmu_path


def orchestrator(*args, cwd):
    return subprocess.run([sys.executable, "-m", "orchestrator", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def scenario_text(stop_time=0.5, connections=None, extra=""):
    master, slave, controller = (fmu_path(2, n).as_posix() for n in FLEX1_NAMES)
    connections = connections or [("master.q", "controller.q_m"), ("slave.q", "controller.q_s"),
                                  ("controller.tau", "slave.tau")]
    links = "".join(f'[[connections]]\nfrom = "{a}"\nto = "{b}"\n' for a, b in connections)
    return (f'name = "cli"\n[algorithm]\nstep = 0.0005\nstop_time = {stop_time}\n'
            f'[instances.master]\nfmu = "{master}"\n[instances.slave]\nfmu = "{slave}"\n'
            f'[instances.controller]\nfmu = "{controller}"\n{links}{extra}')


def one_error_line(proc):
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("orchestrator: error: ")
    return lines[0]


@pytest.fixture
def write(tmp_path):
    def write(text, name="s.toml"):
        (tmp_path / name).write_text(text)
        return tmp_path / name
    return write


def test_run_writes_results_summary_and_plots(tmp_path, write):
    path = write(scenario_text(stop_time=1.0))
    proc = orchestrator("run", path, "--set", "controller.k0=70", "--output", "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "results: out/results.csv" in proc.stdout and "plot:" in proc.stdout
    with open(tmp_path / "out" / "results.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0][0] == "time" and "controller.e[1]" in rows[0] and "master.q[1]" in rows[0]
    assert len(rows) == 1 + 2001 and float(rows[-1][0]) == pytest.approx(1.0)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["steps"] == 2000
    assert [f["name"] for f in summary["fmus"]] == list(FLEX1_NAMES)
    assert all(f["guid"].startswith("{") and f["fmi_version"] == "2.0" for f in summary["fmus"])
    joint = summary["metrics"]["joints"][0]
    assert {"max_abs_error", "max_abs_error_last_half", "rms_error_last_half", "max_abs_torque"} <= set(joint)
    for png in ("positions.png", "error.png", "torque.png", "estimation_errors.png"):
        assert (tmp_path / "out" / png).read_bytes()[:4] == b"\x89PNG"
    assert not list((tmp_path / "out").glob("*.tmp"))


def test_default_results_dir_is_results_scenario_name(tmp_path, write):
    path = write(scenario_text(stop_time=0.01))
    proc = orchestrator("run", path, "--no-plots", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "results" / "cli" / "results.csv").is_file()


def test_broken_toml_names_file_and_line(tmp_path, write):
    path = write(scenario_text().replace("stop_time = 0.5", "stop_time = = 0.5"))
    proc = orchestrator("run", path, cwd=tmp_path)
    assert proc.returncode == 2
    assert f"{path}:4: TOML syntax error" in one_error_line(proc)


def test_unknown_key(tmp_path, write):
    path = write(scenario_text(extra="[recording]\nvariabels = []\n"))
    proc = orchestrator("run", path, cwd=tmp_path)
    assert proc.returncode == 2
    line = one_error_line(proc)
    assert str(path) in line and "recording.variabels: unknown key (did you mean 'variables'?)" in line


def test_missing_fmu_file(tmp_path, write):
    path = write(scenario_text().replace("Flex1SlavePlant.fmu", "NoSuchPlant.fmu"))
    proc = orchestrator("run", path, cwd=tmp_path)
    assert proc.returncode == 4
    line = one_error_line(proc)
    assert f"{path}: instances.slave.fmu" in line and "not found" in line and "NoSuchPlant.fmu" in line


def test_wrong_variable_name(tmp_path, write):
    path = write(scenario_text(connections=[("master.qq", "controller.q_m"), ("slave.q", "controller.q_s"),
                                            ("controller.tau", "slave.tau")]))
    proc = orchestrator("validate", path, cwd=tmp_path)
    assert proc.returncode == 3
    line = one_error_line(proc)
    assert "connections[0]" in line and "unknown variable 'qq' of instance 'master'" in line


def test_type_mismatch(tmp_path, write):
    path = write(scenario_text(connections=[("master.count", "controller.q_m"), ("slave.q", "controller.q_s"),
                                            ("controller.tau", "slave.tau")]))
    proc = orchestrator("run", path, cwd=tmp_path)
    assert proc.returncode == 3
    line = one_error_line(proc)
    assert "connections[0]" in line and "type mismatch: 'master.count[1]' is int, 'controller.q_m[1]' is real" in line


def test_type_mismatch_in_an_override(tmp_path, write):
    proc = orchestrator("run", write(scenario_text()), "--set", "controller.observer_held_torque=1.5", cwd=tmp_path)
    assert proc.returncode == 3
    assert one_error_line(proc) == ("orchestrator: error: --set controller.observer_held_torque=1.5: type mismatch: "
                                    "'observer_held_torque' is a Boolean, got 1.5")


def test_fmu_error_mid_run_keeps_the_partial_results(tmp_path, write):
    """k0 = 1e5 is far beyond the stability limit (without the controller's torque limit, which would saturate the
    torque instead): the loop diverges and the slave plant reports it (fmus/shared/divergence.h)."""
    path = write(scenario_text(stop_time=5.0))
    out = tmp_path / "out"
    assert orchestrator("run", path, "--output", out, "--no-plots", cwd=tmp_path).returncode == 0
    assert (out / "results.csv").is_file()             # a previous complete run ...
    proc = orchestrator("run", path, "--output", out, "--set", "controller.k0=1e5", "--set", "controller.tau_max[1]=0",
                        "--quiet", cwd=tmp_path)
    assert proc.returncode == 4
    line = one_error_line(proc)              # --quiet: the FMU's own messages only in fmu.log
    assert "instance 'slave'" in line and "fmi2DoStep returned error" in line and "diverged" in line and "at t=" in line
    assert not (out / "results.csv").exists()          # ... is not left looking like this run's result
    assert not list(out.glob("*.tmp"))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["results_csv"] == "results.partial.csv"
    stopped = summary["stopped_at"]
    assert 0 < stopped["time"] < 5.0 and "fmi2DoStep" in stopped["reason"]
    with open(out / "results.partial.csv") as f:
        rows = list(csv.reader(f))
    assert len(rows) - 1 == stopped["step"] + 1        # rows 0..step, flushed before the failure
    assert float(rows[-1][0]) == pytest.approx(stopped["time"])


def test_ssp_round_trip_on_the_command_line(tmp_path, write):
    path = write(scenario_text(stop_time=0.5))
    assert orchestrator("run", path, "--output", "toml", "--no-plots", cwd=tmp_path).returncode == 0
    proc = orchestrator("export-ssp", path, "cli.ssp", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    proc = orchestrator("run", "cli.ssp", "--output", "ssp", "--no-plots", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "ssp" / "results.csv").read_bytes() == (tmp_path / "toml" / "results.csv").read_bytes()


def test_info_lists_variables_and_feedthrough(tmp_path):
    proc = orchestrator("info", fmu_path(3, "Flex1SlaveController"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "FMI 3.0" in proc.stdout and "tau[1]: real [N.m]" in proc.stdout
    assert "direct feedthrough from q_m[1], q_s[1]" in proc.stdout


def test_shipped_scenario_validates(tmp_path):
    for name in FLEX1_NAMES:
        fmu_path(2, name)
    proc = orchestrator("validate", ROOT / "scenarios" / "flex1.toml", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "OK (3 instances, 3 connections, gauss-seidel, step 0.0005 s, stop 30 s)" in proc.stdout
