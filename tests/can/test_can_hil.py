"""`orchestrator hil`: separate real-time processes over udp_multicast, inside a network namespace
holding only loopback (skipped, with the reason, where it cannot be made). Nothing here asserts
speed: timing statistics are checked for existence and sanity, deadline misses are only reported."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator.can.errors import HilError
from orchestrator.can.hil import _wait_all, plan_nodes, prepare_hil
from orchestrator.cli import main
from orchestrator.execution import run_scenario
from orchestrator.scenario import load_scenario
from test_can_udp_namespace import SETUP, _namespace_problem

ROOT = Path(__file__).resolve().parents[2]
HIL = ROOT / "scenarios" / "flex1_hil.toml"
HANG_GUARD = 900          # s: only against a hang, far above any expected run time (also on a loaded machine)
# The nodes of a run that must succeed wait this long for each other at the start (the default, 10 s, is a user's
# choice; here a loaded machine may start a node's Python late): only against a hang, it never paces a run.
PEER_WAIT = "--peer-timeout 120"


def _need_namespace():
    problem = _namespace_problem()
    if problem:
        print(f"SKIP reason: {problem}")
        pytest.skip(problem)


def _in_namespace(command: str, timeout: float = HANG_GUARD) -> subprocess.CompletedProcess:
    only_loopback = 'test "$(ip -o link show | wc -l)" -eq 1'     # refuse to send if anything but lo exists
    script = f"{SETUP} && {only_loopback} && exec {command}"
    return subprocess.run(["unshare", "--net", "sh", "-c", script], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


def lockstep_reference(tmp_path, stop_time: float):
    """The same scenario in one process, lockstep over the virtual bus (no latency)."""
    scenario = load_scenario(HIL)
    scenario.write_plots = False
    scenario.stop_time = stop_time
    can = scenario.extra_sections["can"]
    can.update(interface="virtual", channel="hil-reference", mode="lockstep")
    can.pop("bus_options")
    result, memory, summary = run_scenario(scenario, tmp_path / "lockstep")
    assert result.completed, result.error
    return memory, summary


def read_csv(path: Path) -> dict[str, np.ndarray]:
    names = path.read_text(encoding="utf-8").splitlines()[0].split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(names)}


def scenario_copy(tmp_path: Path, text: str) -> Path:
    """A changed copy of a scenario in tmp_path (FMU paths made to point at the project's)."""
    path = tmp_path / "changed.toml"
    path.write_text(text.replace('fmu = "../fmus/', f'fmu = "{(ROOT / "fmus").as_posix()}/'), encoding="utf-8")
    return path


def _sane(stats: dict) -> None:
    values = [stats["p50_us"], stats["p99_us"], stats["max_us"]]
    assert all(math.isfinite(v) and v >= 0 for v in values), stats
    assert values[0] <= values[1] <= values[2], stats


def test_flex1_hil_2_s_at_2_khz_merges_and_tracks_the_lockstep_run(tmp_path):
    _need_namespace()
    output = tmp_path / "hil"
    stop = 2.0
    run = _in_namespace(f"{sys.executable} -m orchestrator hil {HIL} --stop-time {stop} --output {output} --no-plots "
                        f"{PEER_WAIT}")
    print(run.stdout)
    assert run.returncode == 0, run.stdout + run.stderr
    summary = json.loads((output / "summary.json").read_text())
    merged = read_csv(output / "results.csv")
    steps, recorded = 4000, 2000              # 0.5 ms steps, recorded every 1 ms
    assert summary["status"] == "completed" and len(merged["time"]) == recorded + 1
    np.testing.assert_allclose(merged["time"], 1e-3 * np.arange(recorded + 1), rtol=0, atol=1e-12)
    for column in ("master.q[1]", "slave.q[1]", "controller.tau[1]", "can.master_encoders.fault"):
        assert column in merged                           # both nodes' columns, merged by step
    memory, reference = lockstep_reference(tmp_path, stop)
    hil_joint, = summary["metrics"]["joints"]
    ref_joint, = reference["metrics"]["joints"]
    report = json.dumps({"hil": hil_joint, "lockstep": ref_joint, "timing": summary["hil"]}, indent=1)
    misses = max(node["timing"]["deadline_misses"] for node in summary["hil"]["nodes"]) / steps
    if misses <= 0.05:
        # stated factor: on time, the real-time run's error stays within 3x the lockstep run's
        assert hil_joint["rms_error_last_half"] <= 3 * ref_joint["rms_error_last_half"], report
        assert hil_joint["max_abs_error_last_half"] <= 3 * ref_joint["max_abs_error_last_half"], report
        assert np.max(np.abs(merged["slave.q[1]"] - memory["slave.q[1]"])) < 0.1     # rad
    else:       # a loaded machine: the timing is what it is (reported, not asserted; see make bench-hil)
        print(f"NOTE: {misses:.1%} deadline misses on this machine; tracking not compared\n{report}")
    for node in summary["hil"]["nodes"]:
        timing = node["timing"]
        assert node["status"] == "completed" and timing["points"] == steps + 1
        assert 0 <= timing["deadline_misses"] <= steps
        assert timing["missed_fraction"] == pytest.approx(timing["deadline_misses"] / steps)
        assert {"sched_fifo", "mlockall", "gc_frozen"} <= set(timing["realtime"])      # granted or not, said
        assert timing["hot_path"] == "native"                 # udp_multicast: can_node.c ran the node
        _sane(timing["work"])
        _sane(timing["period_jitter"])
        _sane(timing["wake_lateness"])
    for route in ("master_encoders", "slave_encoders"):
        latency = summary["hil"]["frame_latency"][route]
        _sane(latency)
        assert latency["delivered"] > (0.5 * steps if misses <= 0.05 else 0)
    assert "period jitter" in run.stdout and "frame latency" in run.stdout
    plot = output / summary["hil"]["timing_plot"]
    assert plot.name == "hil_timing.png" and plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_node_whose_peer_never_appears_gives_up_with_a_clear_message(tmp_path):
    _need_namespace()
    scenario = load_scenario(HIL)
    _, _, settings, nodes, table = prepare_hil(scenario, [])
    spec = {"scenario": str(HIL), "stop_time": 1.0, "step": settings.step, "overrides": [], "node": 2,
            "nodes": {str(k): list(v) for k, v in nodes.items()}, "can": table, "peer_timeout": 1.0,
            "output": str(tmp_path / "node2")}
    spec_path = tmp_path / "spec.json"
    spec_path.write_text(json.dumps(spec))
    run = _in_namespace(f"{sys.executable} -m orchestrator.can.hil {spec_path}")
    assert run.returncode != 0
    assert "no answer from peer node(s) [1] within 1 s" in run.stderr, run.stderr
    timing = json.loads((tmp_path / "node2" / "timing.json").read_text())
    assert timing["completed"] is False and "no answer" in timing["error"]


def test_the_parent_reaps_children_that_overrun_the_budget():
    children = [({"node": k}, subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]))
                for k in (1, 2)]
    with pytest.raises(HilError, match="did not finish"):
        _wait_all(children, budget=0.3)
    assert all(process.returncode is not None for _, process in children)


def test_the_nodes_are_the_groups_linked_by_direct_connections():
    scenario = load_scenario(HIL)
    system, *_ = prepare_hil(scenario, [])
    assert plan_nodes(system) == {1: ("master",), 2: ("slave", "controller")}


@pytest.mark.parametrize("change,message", [
    ({"interface": "virtual"}, "can.interface"),
    ({"mode": "lockstep"}, "can.mode"),
])
def test_hil_refuses_a_bus_it_cannot_pace_or_share(tmp_path, capsys, change, message):
    text = HIL.read_text(encoding="utf-8")
    for key, value in change.items():
        text = text.replace({"interface": 'interface = "udp_multicast"', "mode": 'mode = "realtime"'}[key],
                            f'{key} = "{value}"')
    assert main(["hil", str(scenario_copy(tmp_path, text)), "--output", str(tmp_path / "out")]) != 0
    assert message in capsys.readouterr().err


def test_hil_refuses_a_system_that_cannot_be_split(tmp_path, capsys):
    text = HIL.read_text(encoding="utf-8").replace(
        '[[connections]]\nfrom = "controller.tau"',
        '[[connections]]\nfrom = "controller.tau"\nto = "master.tau_ext"\n\n[[connections]]\nfrom = "controller.tau"')
    assert main(["hil", str(scenario_copy(tmp_path, text)), "--output", str(tmp_path / "out")]) != 0
    err = capsys.readouterr().err
    assert "nothing travels only over the bus" in err, err


@pytest.mark.parametrize("origin", [0.25, 12_345.678901, 3 * 4294.967296 + 0.5])
def test_the_start_instant_survives_the_32_bit_wrap(origin):
    from orchestrator.can.realtime import WRAP_MASK, _unwrap_instant
    wrapped = int(round(origin * 1e6)) & WRAP_MASK
    for now in (origin - 0.2, origin - 30.0, origin + 0.1):   # received before or (late) after the instant
        assert abs(_unwrap_instant(wrapped, now) - origin) < 1e-6


def test_native_hil_nodes_log_their_frames_as_tx_and_rx(tmp_path):
    """The C hot path keeps the log: each node's own frames as transmitted, the other node's as received."""
    import can
    _need_namespace()
    text = HIL.read_text(encoding="utf-8").replace('mode = "realtime"', 'mode = "realtime"\nlog = "bus.asc"')
    output = tmp_path / "hil"
    run = _in_namespace(f"{sys.executable} -m orchestrator hil {scenario_copy(tmp_path, text)} --stop-time 0.5 "
                        f"--output {output} --no-plots {PEER_WAIT}")
    assert run.returncode == 0, run.stdout + run.stderr
    summary = json.loads((output / "summary.json").read_text())
    assert all(node["timing"]["hot_path"] == "native" for node in summary["hil"]["nodes"])
    logs = {k: list(can.LogReader(str(next((output / "nodes").rglob(f"bus.node{k}.asc"))))) for k in (1, 2)}
    bus = {c["node"]: c["bus"] for c in summary["channels"] if c.get("kind") == "can"}
    master_tx = [m for m in logs[1] if m.arbitration_id == 0x101]
    assert master_tx and len(master_tx) == len(logs[1]) == bus[1]["sent"] and not any(m.is_rx for m in logs[1])
    slave_tx = [m for m in logs[2] if not m.is_rx]
    master_rx = [m for m in logs[2] if m.is_rx]
    assert {m.arbitration_id for m in slave_tx} == {0x102} and len(slave_tx) == bus[2]["sent"]
    assert {m.arbitration_id for m in master_rx} == {0x101} and 0 < len(master_rx) <= len(master_tx)
    misses = max(node["timing"]["deadline_misses"] for node in summary["hil"]["nodes"]) / 1000
    if misses <= 0.05:      # on time (a loaded machine delays nodes and so loses frames: reported, not asserted)
        assert len(master_rx) > 0.9 * len(master_tx)
    else:
        print(f"NOTE: {misses:.1%} deadline misses; {len(master_rx)} of {len(master_tx)} frames received")
    sent = [bytes(m.data) for m in master_tx]
    assert all(bytes(m.data) in sent for m in master_rx)                 # what node 1 sent, as it sent it
    assert bus[1]["log_lost"] == bus[2]["log_lost"] == 0


def test_the_python_hot_path_stays_as_the_fallback(tmp_path):
    """ROBOSYNC_HIL_HOT_PATH=python (as any bus other than udp_multicast would): the nodes run their routes in
    Python, say so, and still deliver."""
    _need_namespace()
    output = tmp_path / "hil"
    run = _in_namespace(f"env ROBOSYNC_HIL_HOT_PATH=python {sys.executable} -m orchestrator hil {HIL} "
                        f"--stop-time 0.5 --output {output} --no-plots {PEER_WAIT}")
    assert run.returncode == 0, run.stdout + run.stderr
    summary = json.loads((output / "summary.json").read_text())
    for node in summary["hil"]["nodes"]:
        assert node["timing"]["hot_path"] == "python: ROBOSYNC_HIL_HOT_PATH=python"
        assert node["timing"]["points"] == 1001
    assert summary["hil"]["frame_latency"]["master_encoders"]["delivered"] > 0
