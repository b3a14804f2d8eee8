"""The shipped CAN scenarios and the [can] section's integration: CAN FD on cft4, bus logs read
back with python-can and decoded with cantools from the written DBC, clear errors for bad input."""
from __future__ import annotations

import json
from pathlib import Path

import can
import cantools
import numpy as np
import pytest

from orchestrator.cli import main
from orchestrator.execution import prepare, run_scenario
from orchestrator.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"


def need(*fmus: str) -> None:
    for name in fmus:
        path = ROOT / "fmus" / "dist" / "fmi2" / f"{name}.fmu"
        if not path.is_file():
            pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make fmus` first")


def quiet(scenario, stop):
    scenario.stop_time, scenario.record_interval = stop, None
    scenario.write_csv = scenario.write_plots = False
    return scenario


def changed(tmp_path: Path, name: str, old: str, new: str) -> Path:
    """A copy of a shipped scenario with one text change (FMU paths pointed at the project's)."""
    text = (SCENARIOS / name).read_text(encoding="utf-8")
    assert old in text, old
    text = text.replace(old, new).replace('fmu = "../fmus/', f'fmu = "{(ROOT / "fmus").as_posix()}/')
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_cft4_over_can_fd_equals_the_direct_connection_bit_for_bit(tmp_path):
    need("Cft4MasterRobot", "Cft4SlavePlant", "Cft4SlaveController")
    over_can = quiet(load_scenario(SCENARIOS / "cft4_can.toml"), 1.0)
    direct = quiet(load_scenario(SCENARIOS / "cft4.toml"), 1.0)
    direct.record = [r for r in over_can.record if r not in ("controller.sensor_fault", "controller.safe_mode")]
    result, fd_run, summary = run_scenario(over_can, tmp_path / "can")
    assert result.completed, result.error
    result, direct_run, _ = run_scenario(direct, tmp_path / "direct")
    assert result.completed, result.error
    for j in range(1, 5):
        for name in (f"controller.q_m[{j}]", f"controller.q_s[{j}]", f"controller.tau[{j}]", f"slave.q[{j}]"):
            assert np.array_equal(fd_run[name], direct_run[name]), name
        assert len(np.unique(fd_run[f"controller.q_m[{j}]"])) > 10
    routes = {c["route"]: c for c in summary["channels"] if c.get("kind") == "can"}
    assert set(routes) == {"master_encoders", "slave_encoders"}
    assert all(r["fd"] and r["receiver"]["delivered"] == 2001 for r in routes.values())


def test_the_routes_replace_the_direct_connections_of_their_destinations():
    need("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController")
    system, _, _ = prepare(load_scenario(SCENARIOS / "flex1_can.toml"))
    assert [(c.source, c.destination) for c in system.connections] == [("controller.tau[1]", "slave.tau[1]")]
    drivers = system.drivers()
    assert drivers["controller.q_m[1]"] == "master.count[1]" and "controller.sensor_fault" in drivers


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_bus_log_in_the_output_directory_decodes_to_the_master_positions(tmp_path, suffix):
    need("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController")
    path = changed(tmp_path, "flex1_can.toml", 'log = ""', f'log = "bus{suffix}"')
    scenario = quiet(load_scenario(path), 0.05)
    result, memory, _ = run_scenario(scenario, tmp_path / "out")
    assert result.completed, result.error
    log, dbc = tmp_path / "out" / f"bus{suffix}", tmp_path / "out" / "bus.dbc"
    assert log.is_file() and dbc.is_file()
    database = cantools.database.load_file(str(dbc))
    master = database.get_message_by_frame_id(0x101)
    frames = [m for m in can.LogReader(str(log)) if m.arbitration_id == 0x101]
    assert len(frames) == len(memory.time)
    decoded = np.array([master.decode(bytes(m.data))["Joint1"] for m in frames])
    np.testing.assert_allclose(decoded, memory["master.q[1]"], rtol=1e-15, atol=0)


@pytest.mark.parametrize("old,new,key,reason", [
    ('encoder_resolution = [9.587379924285257e-05]\n\n[instances.slave]', 'encoder_resolution = [0.0]\n\n'
     '[instances.slave]', "can.route[0].scale", "master.encoder_resolution[1] is 0.0"),
    ('# scale left out: master.encoder_resolution[1]', 'scale = [0.001]', "can.route[0].scale",
     "differs from master.encoder_resolution[1]"),
    ('destinations = ["controller.q_m"]', 'destinations = ["controller.q_x"]', "can.route[0].destinations",
     "unknown variable"),
    ('mode = "lockstep"', 'mode = "lockstep"\ncolour = "red"', "can.colour", "unknown key"),
    ('frame_id = 0x102', 'frame_id = 0x101', "can.route[1].frame_id", "already used"),
])
def test_bad_can_sections_are_named_by_file_key_and_reason(tmp_path, capsys, old, new, key, reason):
    need("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController")
    path = changed(tmp_path, "flex1_can.toml", old, new)
    assert main(["validate", str(path)]) == 3
    err = capsys.readouterr().err
    assert str(path) in err and key in err and reason in err, err


def test_validate_opens_no_bus_and_run_reports_an_unopenable_interface(tmp_path, capsys):
    need("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController")
    path = changed(tmp_path, "flex1_can.toml", 'interface = "virtual"', 'interface = "nosuchinterface"')
    assert main(["validate", str(path)]) == 0
    capsys.readouterr()
    assert main(["run", str(path), "--output", str(tmp_path / "out"), "--no-plots", "--no-progress",
                 "--stop-time", "0.01"]) != 0
    assert "cannot open CAN interface 'nosuchinterface'" in capsys.readouterr().err
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["stopped_at"]["step"] == 0


def test_fmi3_fmus_over_can_get_counts_and_the_boolean_fault_flag(tmp_path):
    for name in ("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController"):
        if not (ROOT / "fmus" / "dist" / "fmi3" / f"{name}.fmu").is_file():
            pytest.fail(f"fmus/dist/fmi3/{name}.fmu is missing: run `make fmus` first")
    path = changed(tmp_path, "flex1_can.toml", 'timeout = 0.005               # 10 frames',
                   'silent = [[0.1, 0.2]]\ntimeout = 0.005               # 10 frames')
    path.write_text(path.read_text(encoding="utf-8").replace("/dist/fmi2/", "/dist/fmi3/"), encoding="utf-8")
    scenario = quiet(load_scenario(path), 0.3)
    result, memory, _ = run_scenario(scenario, tmp_path / "out")
    assert result.completed, result.error
    assert all(i.description.fmi_version == 3 for i in prepare(load_scenario(path))[0].instances.values())
    resolution, = scenario.instances["master"].parameters["encoder_resolution"]
    outside = (memory.time < 0.1) | (memory.time >= 0.2)
    assert np.array_equal(memory["controller.q_m[1]"][memory.time < 0.1],
                          memory["master.count[1]"][memory.time < 0.1] * resolution)
    flag = memory["controller.sensor_fault"]
    assert np.all(flag[outside] == 0) and np.all(flag[(memory.time > 0.106) & (memory.time < 0.2)] == 1)
    assert np.array_equal(memory["controller.safe_mode"], flag)
