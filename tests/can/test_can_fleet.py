"""[can] with [fleet] (scenarios/flex1_can_fleet.toml, N = 4): the master frame broadcast once to every slave
controller, per-slave routes (frame id = base + id_stride * (k - 1)), faults per route and per slave.
Independent facts: the slaves of a fleet are independent systems, so each slave of the fleet must equal, bit for
bit, a one-slave flex1_can run with that slave's parameters and faults (which coordinates as flex1 does); the
counters come from the documented draws (numpy default_rng(seed), six per frame). `orchestrator hil --lockstep`
of the fleet (five processes) is bit-identical to `orchestrator run`."""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario
from test_can_hil import PEER_WAIT, _in_namespace, _need_namespace, read_csv

ROOT = Path(__file__).resolve().parents[2]
STOP = 0.5
SAMPLES = int(round(STOP / 0.0005)) + 1
COLUMNS = ("slave.q[1]", "controller.q_m[1]", "controller.q_s[1]", "controller.e[1]", "controller.tau[1]",
           "controller.sensor_fault")


@pytest.fixture(autouse=True)
def fmus():
    for name in ("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController"):
        if not (ROOT / "fmus" / "dist" / "fmi2" / f"{name}.fmu").is_file():
            pytest.fail(f"fmus/dist/fmi2/{name}.fmu is missing: run `make fmus` first")


def scenario_text(name: str) -> str:
    return (ROOT / "scenarios" / name).read_text(encoding="utf-8").replace(
        'fmu = "../fmus/', f'fmu = "{(ROOT / "fmus").as_posix()}/')


def run_text(tmp_path: Path, text: str, label: str, overrides=()):
    path = tmp_path / f"{label}.toml"
    path.write_text(text, encoding="utf-8")
    scenario = load_scenario(path)
    scenario.stop_time, scenario.record_interval = STOP, None
    scenario.write_csv = scenario.write_plots = False
    result, memory, summary = run_scenario(scenario, tmp_path / label, list(overrides))
    assert result.completed, result.error
    return memory, summary


def single(tmp_path, label, overrides=(), master_keys="", slave_keys=""):
    """flex1_can (one slave) with the given overrides and route keys."""
    text = scenario_text("flex1_can.toml")
    text = text.replace('name = "master_encoders"', f'name = "master_encoders"\n{master_keys}', 1)
    text = text.replace('name = "slave_encoders"', f'name = "slave_encoders"\n{slave_keys}', 1)
    return run_text(tmp_path, text, label, overrides)[0]


def assert_slave_equals(fleet, k: int, alone) -> None:
    for column in COLUMNS:
        name = column.replace("slave.", f"slave{k}.").replace("controller.", f"controller{k}.")
        assert np.array_equal(fleet[name], alone[column]), (k, column)


def test_each_slave_of_the_fleet_is_its_own_flex1_can_run_and_the_counters_are_exact(tmp_path):
    fleet, summary = run_text(tmp_path, scenario_text("flex1_can_fleet.toml"), "fleet")
    # slave 1 as flex1_can; 2 and 4 with their replica parameters; 3 with its receive-side drop (same draws
    # as a sender-side drop on a one-slave route); 4 with one sample of latency on its own encoder frames
    assert_slave_equals(fleet, 1, single(tmp_path, "s1"))
    assert_slave_equals(fleet, 2, single(tmp_path, "s2", ["slave.q0[1]=0.8", "slave.theta0[1]=0.81"]))
    assert_slave_equals(fleet, 3, single(tmp_path, "s3", master_keys="drop = 0.05\nseed = 33"))
    assert_slave_equals(fleet, 4, single(tmp_path, "s4", ["controller.k0=75.0"], slave_keys="latency = 0.0005"))
    routes = {c["route"]: c for c in summary["channels"] if c.get("kind") == "can"}
    assert sorted(routes) == [f"{r}{k}" for r in ("master_encoders", "slave_encoders") for k in range(1, 5)]
    assert [routes[f"master_encoders{k}"]["frame_id"] for k in range(1, 5)] == [0x101] * 4
    assert [routes[f"slave_encoders{k}"]["frame_id"] for k in range(1, 5)] == [0x102, 0x112, 0x122, 0x132]
    assert [routes[f"master_encoders{k}"].get("slave") for k in range(1, 5)] == [1, 2, 3, 4]
    assert routes["master_encoders1"]["sender"]["samples"] == SAMPLES                 # sent once per sample
    assert all("sender" not in routes[f"master_encoders{k}"] for k in (2, 3, 4))
    dropped = np.random.default_rng(33).random((SAMPLES, 6))[:, 0] < 0.05
    rx3 = routes["master_encoders3"]["receiver"]
    assert rx3["injected"]["dropped"] == int(dropped.sum()) > 0
    assert rx3["delivered"] == SAMPLES - int(dropped.sum())
    assert rx3["missing"] == int(dropped[:max(np.flatnonzero(~dropped))].sum())
    for k in (1, 2, 4):
        assert routes[f"master_encoders{k}"]["receiver"]["delivered"] == SAMPLES
    rx4 = routes["slave_encoders4"]["receiver"]
    assert rx4["delivered"] == SAMPLES - 1 and rx4["age_max"] == rx4["age_p50"] == pytest.approx(0.0005, abs=1e-12)
    assert routes["slave_encoders4"]["sender"]["in_flight"] == 1
    assert [s["slave"] for s in summary["metrics"]["slaves"]] == ["slave1", "slave2", "slave3", "slave4"]


def test_per_slave_tables_are_checked(tmp_path, capsys):
    from orchestrator.cli import main
    text = scenario_text("flex1_can_fleet.toml")
    for old, new, message in (("[can.route.slave.3]", "[can.route.slave.7]", "no slave 7 (slaves 1..4)"),
                              ("drop = 0.05\nseed = 33", "colour = 1", "not a per-slave key"),
                              ("id_stride = 0x10", "id_stride = 0", "must be a positive integer")):
        path = tmp_path / "bad.toml"
        path.write_text(text.replace(old, new, 1), encoding="utf-8")
        assert main(["validate", str(path)]) != 0
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, err


def test_fleet_hil_lockstep_is_bit_identical_to_run(tmp_path):
    _need_namespace()
    text = scenario_text("flex1_can_fleet.toml")
    text = text.replace('interface = "virtual"\nchannel = "flex1_can_fleet"',
                        'interface = "udp_multicast"\nchannel = "239.74.163.4"\nbus_options = { hop_limit = 0 }')
    path = tmp_path / "fleet_udp.toml"
    path.write_text(text, encoding="utf-8")
    orchestrator = f"{sys.executable} -m orchestrator"
    hil, run = tmp_path / "hil", tmp_path / "run"
    done = _in_namespace(f"sh -c '{orchestrator} hil --lockstep {path} --stop-time 0.25 --no-plots --output {hil} "
                         f"{PEER_WAIT} --barrier-timeout 120 && "
                         f"{orchestrator} run {path} --stop-time 0.25 --no-plots --no-progress --output {run}'")
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads((hil / "summary.json").read_text())
    assert len(summary["hil"]["nodes"]) == 5                    # master | slave k + controller k
    merged, alone = read_csv(hil / "results.csv"), read_csv(run / "results.csv")
    assert list(merged) == list(alone) and len(alone["time"]) == 251
    for name in alone:
        assert np.array_equal(merged[name], alone[name]), name
    assert any(re.match(r"can\.master_encoders3\.fault", n) for n in merged)
