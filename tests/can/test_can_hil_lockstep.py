"""`orchestrator hil --lockstep`: the hil node processes over udp_multicast, each point advanced when every frame
of it arrived (step markers on the bus); results bit-identical to `orchestrator run` of the same scenario file
in one process; a missing peer fails the run by the barrier timeout with a clear message. Inside a network
namespace holding only loopback (skipped, with the reason, where it cannot be made)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator.can.hil import prepare_hil
from orchestrator.scenario import load_scenario
from test_can_hil import PEER_WAIT, _in_namespace, _need_namespace, read_csv

ROOT = Path(__file__).resolve().parents[2]
ORCHESTRATOR = f"{sys.executable} -m orchestrator"
BARRIER_WAIT = 10.0     # s: the barrier timeout of the missing-marker test; a node late by this much is a hang


def need_fmus(*names: str) -> None:
    for name in names:
        if not (ROOT / "fmus" / "dist" / "fmi2" / f"{name}.fmu").is_file():
            pytest.fail(f"fmus/dist/fmi2/{name}.fmu is missing: run `make fmus` first")


def hil_and_run(tmp_path: Path, scenario: Path, stop: float, extra: str = "") -> tuple[dict, dict, dict]:
    hil, run = tmp_path / "hil", tmp_path / "run"
    command = (f"sh -c '{ORCHESTRATOR} hil --lockstep {scenario} --stop-time {stop} --no-plots --output {hil} {extra}"
               f" {PEER_WAIT} --barrier-timeout 120"
               f" && {ORCHESTRATOR} run {scenario} --stop-time {stop} --no-plots --no-progress --output {run} {extra}'")
    done = _in_namespace(command)
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads((hil / "summary.json").read_text())
    return read_csv(hil / "results.csv"), read_csv(run / "results.csv"), summary


def assert_identical(hil: dict, run: dict, steps: int) -> None:
    assert list(hil) == list(run)
    assert len(run["time"]) == steps + 1
    for name in run:
        assert np.array_equal(hil[name], run[name]), name


def test_flex1_hil_lockstep_is_bit_identical_to_run(tmp_path):
    _need_namespace()
    need_fmus("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController")
    hil, run, summary = hil_and_run(tmp_path, ROOT / "scenarios" / "flex1_hil.toml", 0.5)
    assert_identical(hil, run, int(round(0.5 / 0.0005 / 2)))          # recorded every 1 ms
    assert summary["status"] == "completed" and summary["hil"]["mode"] == "lockstep"
    assert len(np.unique(run["controller.q_m[1]"])) > 20 and set(run["controller.sensor_fault"]) == {0.0}
    routes = {c["route"]: c for c in summary["channels"] if c.get("kind") == "can" and "receiver" in c}
    assert {r["receiver"]["delivered"] for r in routes.values()} == {1001}


def test_cft4_fd_hil_lockstep_with_set_is_bit_identical_to_run(tmp_path):
    _need_namespace()
    need_fmus("Cft4MasterRobot", "Cft4SlavePlant", "Cft4SlaveController")
    hil, run, summary = hil_and_run(tmp_path, ROOT / "scenarios" / "cft4_hil.toml", 0.25, "--set controller.Kp[1]=20000")
    assert_identical(hil, run, 250)
    assert all(c["fd"] for c in summary["channels"] if c.get("kind") == "can")
    reference = hil_and_run(tmp_path / "default", ROOT / "scenarios" / "cft4_hil.toml", 0.25)[1]
    assert not np.array_equal(reference["controller.tau[1]"], run["controller.tau[1]"])   # --set reached the nodes


def test_a_missing_step_marker_fails_the_node_by_the_barrier_timeout(tmp_path):
    _need_namespace()
    need_fmus("Flex1MasterRobot", "Flex1SlavePlant", "Flex1SlaveController")
    path = ROOT / "scenarios" / "flex1_hil.toml"
    _, _, settings, nodes, table = prepare_hil(load_scenario(path), [], lockstep=True,
                                             barrier_timeout=BARRIER_WAIT)
    specs = []
    for node, stop in ((1, 0.05), (2, 1.0)):          # the master's node stops early: its markers end at step 100
        spec = {"scenario": str(path), "stop_time": stop, "step": settings.step, "overrides": [], "node": node,
                "nodes": {str(k): list(v) for k, v in nodes.items()}, "can": table, "peer_timeout": 10.0,
                "output": str(tmp_path / f"node{node}")}
        specs.append(tmp_path / f"spec{node}.json")
        specs[-1].write_text(json.dumps(spec))
    node = f"{sys.executable} -m orchestrator.can.hil"
    done = _in_namespace(f"sh -c '{node} {specs[0]} > {tmp_path}/n1.out 2>&1 & {node} {specs[1]}; status=$?; wait; "
                         f"exit $status'")
    assert done.returncode != 0
    message = f"node 2: lockstep barrier: no step marker of step 101 from node(s) [1] within {BARRIER_WAIT:g} s"
    assert message in done.stderr and "Traceback" not in done.stderr, done.stderr
    timing = json.loads((tmp_path / "node2" / "timing.json").read_text())
    assert timing["completed"] is False and "no step marker" in timing["error"]
    assert json.loads((tmp_path / "node2" / "summary.json").read_text())["status"] == "failed"
