"""Bad input on the command line and in scenario files: one exact line, a non-zero exit, no traceback.

Most cases call `orchestrator.cli.main` in this process (an uncaught exception would fail the test);
a few run the real command to check that no traceback reaches stderr.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from conftest import FLEX1_NAMES, ROOT, fmu_path
from orchestrator import cli
from orchestrator.scenario import apply_dotted_overrides, load_scenario


def scenario_text(stop_time="0.05", step="0.0005", extra=""):
    master, slave, controller = (fmu_path(2, n).as_posix() for n in FLEX1_NAMES)
    return (f'name = "msg"\n[algorithm]\nstep = {step}\nstop_time = {stop_time}\n'
            f'[instances.master]\nfmu = "{master}"\n[instances.slave]\nfmu = "{slave}"\n'
            f'[instances.controller]\nfmu = "{controller}"\n'
            '[[connections]]\nfrom = "master.q"\nto = "controller.q_m"\n'
            '[[connections]]\nfrom = "slave.q"\nto = "controller.q_s"\n'
            '[[connections]]\nfrom = "controller.tau"\nto = "slave.tau"\n' + extra)


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(scenario_text())
    return path


def error_of(capsys, *argv):
    """(exit status, the single stderr line) of `orchestrator argv...`."""
    try:
        status = cli.main([str(a) for a in argv])
    except SystemExit as e:          # argparse
        status = e.code
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip() and not line.startswith("orchestrator: note:")]
    assert len(lines) == 1, err
    assert status != 0 and "Traceback" not in err
    return status, lines[0]


# ---------------------------------------------------------------- time options and their bounds

@pytest.mark.parametrize("option, value, message", [
    ("--step", "0", "--step: must be a positive finite number, got 0.0"),
    ("--step", "-1", "--step: must be a positive finite number, got -1.0"),
    ("--step", "nan", "--step: must be a positive finite number, got nan"),
    ("--stop-time", "-1", "--stop-time: must be after start_time (0.0), got -1.0"),
    ("--stop-time", "inf", "--stop-time: must be a finite number, got inf"),
    ("--stop-time", "1e300", "--stop-time: stop_time - start_time = 1e+300 s is more than 1e+09 communication "
                             "steps of 0.0005 s (the maximum number of steps of a run)"),
    ("--step", "1e-300", "--step: stop_time - start_time = 0.05 s is more than 1e+09 communication steps of "
                         "1e-300 s (the maximum number of steps of a run)"),
    ("--step", "0.0007", "--step: stop_time - start_time = 0.05 s is not a whole number of communication steps "
                         "of 0.0007 s"),
    ("--slaves", "100000", "--slaves: N: must be an integer from 1 to 1000, got 100000"),
    ("--step", "abc", "orchestrator run: argument --step: invalid float value: 'abc' (see 'orchestrator run --help')"),
])
def test_time_options(capsys, tmp_path, scenario, option, value, message):
    status, line = error_of(capsys, "run", scenario, option, value, "--output", tmp_path / "out")
    assert line == f"orchestrator: error: {message}"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("replace, key, message", [
    (("stop_time = 0.05", "stop_time = inf"), "algorithm.stop_time", "must be a finite number, got inf"),
    (("stop_time = 0.05", "stop_time = 0.05\nstart_time = -inf"), "algorithm.start_time",
     "must be a finite number, got -inf"),
    (("stop_time = 0.05", "stop_tme = 0.05"), "algorithm.stop_tme", "unknown key (did you mean 'stop_time'?)"),
    (('[instances.slave]\nfmu =', '[instances.slave]\nfmuu ='), "instances.slave.fmuu",
     "unknown key (did you mean 'fmu'?)"),
    (('from = "slave.q"', 'form = "slave.q"'), "connections[1].form", "unknown key (did you mean 'from'?)"),
    (("[algorithm]", "[algoritm]"), "algoritm", "unknown key (did you mean 'algorithm'?)"),
])
def test_scenario_file_values_and_misspelled_required_keys(capsys, tmp_path, replace, key, message):
    path = tmp_path / "s.toml"
    path.write_text(scenario_text().replace(*replace))
    status, line = error_of(capsys, "validate", path)
    assert status == 2 and line == f"orchestrator: error: {path}: {key}: {message}"


def test_huge_spans_in_the_file_are_bounded_not_a_traceback(capsys, tmp_path):
    for stop, step, count in (("1e300", "0.0005", "1e+300"), ("0.05", "1e-300", "0.05")):
        path = tmp_path / "s.toml"
        path.write_text(scenario_text(stop_time=stop, step=step))
        status, line = error_of(capsys, "run", path, "--output", tmp_path / "out")
        assert status == 3 and line == (f"orchestrator: error: {path}: algorithm.stop_time: stop_time - start_time = "
                                        f"{count} s is more than 1e+09 communication steps of {float(step):g} s "
                                        f"(the maximum number of steps of a run)")


# ---------------------------------------------------------------- --set: instances, variables, dotted paths

@pytest.mark.parametrize("override, status, message", [
    ("contoller.k0=1", 2, "unknown instance 'contoller' (did you mean 'controller'?)"),
    ("controller.kk0=1", 3, "'controller' (Flex1SlaveController) has no variable 'kk0' (did you mean 'k0'?)"),
    ("controller.k0=abc", 3, "type mismatch: 'k0' is a Real, got 'abc'"),
    ("controller.k0=nan", 2, "must be a finite number, a boolean, a string or an array of them, got nan"),
    ("slave.n_substeps=4294967306", 3,
     "4294967306 is outside the range of 'n_substeps' (a 32-bit Integer: -2147483648..2147483647)"),
    ("slave.n_substeps=0", 3, "0 is outside the declared range of 'n_substeps' (1..100000)"),
    ("algorithm.step=0", 2, "algorithm.step: must be a positive finite number, got 0.0"),
    ("algorithm.stpe=0.001", 2, "algorithm.stpe: unknown key (did you mean 'step'?)"),
    ("recording.interval=0.0007", 3, "recording.interval: 0.0007 s is not a multiple of the step 0.0005 s"),
    ("algorithm.kind=jacobbi", 2, "algorithm.kind: must be one of gauss-seidel, jacobi, got 'jacobbi'"),
    ("k0=1", 2, "expected INSTANCE.VARIABLE=VALUE or a dotted scenario key SECTION.KEY=VALUE "
                "(e.g. algorithm.step=0.001)"),
])
def test_set_errors_name_the_option(capsys, scenario, override, status, message):
    got, line = error_of(capsys, "validate", scenario, "--set", override)
    assert (got, line) == (status, f"orchestrator: error: --set {override}: {message}")


def test_unknown_variables_in_connections_and_recording_suggest_a_name(capsys, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(scenario_text().replace('from = "master.q"', 'from = "master.qq"'))
    _, line = error_of(capsys, "validate", path)
    assert line == (f"orchestrator: error: {path}: connections[0]: unknown variable 'qq' of instance 'master' "
                    f"(Flex1MasterRobot) (did you mean 'q'?)")
    path.write_text(scenario_text(extra='[recording]\nvariables = ["slave.thetta"]\n'))
    _, line = error_of(capsys, "validate", path)
    assert line == (f"orchestrator: error: {path}: recording.variables: unknown variable 'slave.thetta' "
                    f"(did you mean 'slave.theta'?)")


def test_dotted_paths_reach_algorithm_recording_and_can_values(capsys, scenario):
    assert cli.main(["validate", str(scenario), "--set", "algorithm.step=0.001", "--set", "algorithm.kind=jacobi",
                     "--set", "algorithm.stop_time=2"]) == 0
    assert "OK (3 instances, 3 connections, jacobi, step 0.001 s, stop 2 s)" in capsys.readouterr().out
    loaded = load_scenario(scenario, ["recording.interval=0.002", "instances.slave.parameters.M=0.4",
                                      "controller.k0=60"])
    assert loaded.record_interval == 0.002
    assert loaded.instances["slave"].parameters["M"] == 0.4 and loaded.instances["controller"].parameters["k0"] == 60
    can = ROOT / "scenarios" / "flex1_can.toml"
    loaded = load_scenario(can, ["can.route.master_encoders.drop=0.25", "can.route[1].latency=0.001"])
    routes = loaded.extra_sections["can"]["route"]
    assert routes[0]["drop"] == 0.25 and routes[1]["latency"] == 0.001 and "drop" not in routes[1]


def test_dotted_can_values_are_validated_like_the_file(capsys):
    can = ROOT / "scenarios" / "flex1_can.toml"
    for name in FLEX1_NAMES:
        fmu_path(2, name)
    _, line = error_of(capsys, "validate", can, "--set", "can.route.master_encoders.drop=7")
    assert line == ("orchestrator: error: --set can.route.master_encoders.drop=7: can.route[0].drop: "
                    "must be a probability in [0, 1]")
    _, line = error_of(capsys, "validate", can, "--set", "can.route.master_encoder.drop=0.1")
    assert line == ("orchestrator: error: --set can.route.master_encoder.drop=0.1: no element named "
                    "'master_encoder' in can.route (did you mean 'master_encoders'?)")


def test_apply_dotted_overrides_leaves_the_raw_dict_alone():
    raw = {"algorithm": {"stop_time": 1.0}, "instances": {"c": {"fmu": "x.fmu"}}}
    data, origins = apply_dotted_overrides(raw, ["algorithm.step=0.01", "c.k0=5"])
    assert raw == {"algorithm": {"stop_time": 1.0}, "instances": {"c": {"fmu": "x.fmu"}}}
    assert data["algorithm"] == {"stop_time": 1.0, "step": 0.01}
    assert data["instances"]["c"]["parameters"] == {"k0": 5}
    assert origins["algorithm.step"].origin == "--set algorithm.step=0.01"


# ---------------------------------------------------------------- the top-level handler

def test_an_unexpected_error_is_one_line_with_a_pointer_to_debug(capsys, monkeypatch, scenario):
    def broken(args):
        raise RuntimeError("something\nunexpected")
    monkeypatch.setitem(cli.COMMANDS, "validate", broken)
    status, line = error_of(capsys, "validate", scenario)
    assert status == cli.INTERNAL_ERROR_EXIT
    assert line == ("orchestrator: error: internal error: RuntimeError: something unexpected "
                    "(run again with --debug (or ORCHESTRATOR_DEBUG=1) for the Python traceback)")
    with pytest.raises(RuntimeError):
        cli.main(["validate", str(scenario), "--debug"])


def test_no_traceback_from_the_real_command(tmp_path, scenario):
    for argv in (["run", scenario, "--step", "0"], ["run", scenario, "--stop-time", "1e300"],
                 ["run", scenario, "--output", "x" * 300], ["validate", scenario, "--set", "contoller.k0=1"]):
        done = subprocess.run([sys.executable, "-m", "orchestrator", *map(str, argv)], cwd=tmp_path,
                              capture_output=True, text=True, timeout=120)
        assert done.returncode != 0 and "Traceback" not in done.stderr
        assert done.stderr.startswith("orchestrator: error: ") and len(done.stderr.splitlines()) == 1, done.stderr


# ---------------------------------------------------------------- output paths and earlier results

def test_bad_output_paths(capsys, tmp_path, scenario):
    a_file = tmp_path / "a_file"
    a_file.write_text("mine")
    long_name = tmp_path / ("x" * 300)
    cases = [(a_file, "is a file, not a directory"),
             (a_file / "sub", "cannot create it: a part of the path is a file, not a directory"),
             (long_name, "cannot create it: the name is too long for the file system")]
    for path, reason in cases:
        status, line = error_of(capsys, "run", scenario, "--output", path)
        assert (status, line) == (6, f"orchestrator: error: results directory {path}: {reason}")
    assert a_file.read_text() == "mine"
    status, line = error_of(capsys, "export-ssp", scenario, a_file / "x.ssp")
    assert line == f"orchestrator: error: {a_file / 'x.ssp'}: cannot write the SSP archive: a part of the path " \
                   f"is a file, not a directory"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_read_only_output_directory(capsys, tmp_path, scenario):
    read_only = tmp_path / "ro"
    read_only.mkdir()
    read_only.chmod(0o555)
    try:
        status, line = error_of(capsys, "run", scenario, "--output", read_only / "out")
        assert line == f"orchestrator: error: results directory {read_only / 'out'}: cannot create it: " \
                       f"permission denied (not writable)"
    finally:
        read_only.chmod(0o755)


def test_missing_parents_are_created(capsys, tmp_path, scenario):
    out = tmp_path / "new" / "parent" / "out"
    assert cli.main(["run", str(scenario), "--output", str(out), "--no-plots", "--no-progress"]) == 0
    assert (out / "results.csv").is_file() and (out / "summary.json").is_file()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]


def test_someone_elses_files_are_left_alone(capsys, tmp_path, scenario):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "results.csv").write_text("my own table")
    status, line = error_of(capsys, "run", scenario, "--output", out)
    assert (status, line) == (6, f"orchestrator: error: results directory {out}: holds 'results.csv', which the "
                                 f"previous run did not write: not overwriting it (move it or choose another "
                                 f"directory)")
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt", "results.csv"]
    (out / "results.csv").unlink()
    assert cli.main(["run", str(scenario), "--output", str(out), "--no-plots", "--no-progress"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["fmu.log", "notes.txt", "results.csv", "summary.json"]
    assert (out / "notes.txt").read_text() == "mine"


def test_a_users_file_of_a_result_name_is_never_overwritten(capsys, tmp_path, scenario):
    out = tmp_path / "out"
    assert cli.main(["run", str(scenario), "--output", str(out), "--no-plots", "--no-progress"]) == 0
    (out / "results.partial.csv").write_text("mine")
    (out / "notes.txt").write_text("mine too")
    status, line = error_of(capsys, "run", scenario, "--output", out, "--set", "slave.M=-1")
    assert (status, line) == (6, f"orchestrator: error: results directory {out}: holds 'results.partial.csv', which "
                                 f"the previous run did not write: not overwriting it (move it or choose another "
                                 f"directory)")
    assert (out / "results.partial.csv").read_text() == "mine"
    assert json.loads((out / "summary.json").read_text())["status"] == "completed"


def test_a_run_failing_before_the_first_step_writes_a_failure_summary(capsys, tmp_path, scenario):
    """The plant refuses M = -1 when it is set (initialization): the run fails at step 0. The earlier run's
    files are replaced by this run's (summary says failed), the user's own file is kept."""
    out = tmp_path / "out"
    assert cli.main(["run", str(scenario), "--output", str(out), "--no-progress"]) == 0
    earlier = json.loads((out / "summary.json").read_text())
    assert earlier["status"] == "completed" and "positions.png" in earlier["files"]
    (out / "notes.txt").write_text("mine")
    capsys.readouterr()
    status, line = error_of(capsys, "run", scenario, "--output", out, "--set", "slave.M=-1", "--quiet")
    assert status == 4 and line == ("orchestrator: error: instance 'slave': fmi2SetReal returned error (3): "
                                    "fmi2SetReal: M = -1 rejected: it must be > 0")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["steps_done"] == 0
    assert summary["stopped_at"]["step"] == 0 and "M = -1 rejected" in summary["stopped_at"]["reason"]
    assert sorted(p.name for p in out.iterdir()) == ["fmu.log", "notes.txt", "summary.json"]
    assert (out / "notes.txt").read_text() == "mine"
    assert summary["fmu_messages"] == {"slave": {"error": 1}}
    assert (out / "fmu.log").read_text().startswith("[slave] error: fmi2SetReal: M = -1 rejected: it must be > 0")


def test_a_validation_error_leaves_the_earlier_results_whole(capsys, tmp_path, scenario):
    out = tmp_path / "out"
    assert cli.main(["run", str(scenario), "--output", str(out), "--no-plots", "--no-progress"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    error_of(capsys, "run", scenario, "--output", out, "--set", "controller.k0=abc")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


# ---------------------------------------------------------------- FMU messages

K0_WARNING = ("[controller] warning: k0..k3, gamma1..gamma4: lambda(s) of (39) is not Hurwitz (k0=-5, k1=40, k2=10, "
              "k3=4, gamma1=40, gamma2=700, gamma3=4000, gamma4=1000): the synchronization error will not stay bounded")


@pytest.mark.parametrize("quiet", [False, True])
def test_the_fmus_warning_is_printed_counted_and_logged(tmp_path, scenario, quiet):
    """k0 = -5: lambda(s) of (39) has a root in the right half plane (its constant coefficient is k0 < 0,
    so not every coefficient is positive); the controller FMU says so in a warning."""
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(scenario), "--set", "controller.k0=-5",
                           "--output", str(out), "--no-plots", *(["--quiet"] if quiet else [])],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines() == ([] if quiet else [K0_WARNING])
    assert json.loads((out / "summary.json").read_text())["fmu_messages"] == {"controller": {"warning": 1}}
    assert (out / "fmu.log").read_text().splitlines() == [K0_WARNING + "  (logStatusWarning)"]
