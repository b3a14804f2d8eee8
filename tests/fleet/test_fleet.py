"""One master, N slaves (`[fleet]`, `--slaves N`): expansion rules, errors, and the N = 16 loop.

Independent facts used: the expansion rules written out by hand below; the §7 linear prediction of the
ultimate amplitude (orchestrator.tuning, itself tested against (30) and the sampled FMU); and a plain
one-slave run of the same FMUs, which every replica of the fleet must reproduce exactly (the replicas share
nothing but the master's measured position).
"""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from orchestrator.errors import ScenarioError
from orchestrator.execution import run_scenario
from orchestrator.scenario import apply_overrides, build_system, load_scenario
from orchestrator.tuning import FlexGains, flex_ultimate_amplitude

N = 16
PAPER = FlexGains.from_parameters({})


def fleet_parameters(k: int) -> list[str]:
    """Replica k: its own initial position and its own k0 (all inside the stable range k0 < 85.5)."""
    q0 = 0.3 + 0.06 * k
    return [f"slave{k}.q0={q0}", f"slave{k}.theta0={q0 + 0.01}", f"controller{k}.k0={49 + k}"]


# ---------------------------------------------------------------- expansion (no FMU stepped)

def test_replicas_connections_fan_out_and_recording(flex1):
    flex1.fleet.slaves = 3
    flex1 = apply_overrides(flex1, [])
    assert list(flex1.instances) == ["master", "slave1", "slave2", "slave3",
                                     "controller1", "controller2", "controller3"]
    pairs = [(c.source, c.destination) for c in flex1.connections]
    expected = [("master.q", f"controller{k}.q_m") for k in (1, 2, 3)] + \
               [(f"slave{k}.q", f"controller{k}.q_s") for k in (1, 2, 3)] + \
               [(f"controller{k}.tau", f"slave{k}.tau") for k in (1, 2, 3)]
    assert sorted(pairs) == sorted(expected)
    assert "master.q" in flex1.record and "master.q[2]" not in flex1.record
    assert [r for r in flex1.record if r.endswith(".e")] == ["controller1.e", "controller2.e", "controller3.e"]
    system, problems = build_system(flex1)
    assert problems == []
    assert len(system.connections) == 9
    # parameters copied to every replica
    assert all(flex1.instances[f"controller{k}"].parameters["observer_held_torque"] is False for k in (1, 2, 3))


def test_replica_override_wins_over_base_override_in_any_order(flex1):
    flex1.fleet.slaves = 3
    flex1 = apply_overrides(flex1, ["controller2.k0=70", "controller.k0=60", "slave.M=0.45"])
    assert [flex1.instances[f"controller{k}"].parameters["k0"] for k in (1, 2, 3)] == [60, 70, 60]
    assert all(flex1.instances[f"slave{k}"].parameters["M"] == 0.45 for k in (1, 2, 3))


def test_fleet_table_per_replica_parameters(fleet_path):
    scenario = load_scenario(fleet_path)
    assert scenario.fleet.slaves == N
    scenario = apply_overrides(scenario, [])
    assert scenario.instances["slave2"].parameters["q0[1]"] == 0.8
    assert "q0[1]" not in scenario.instances["slave1"].parameters
    assert scenario.instances["controller4"].parameters["k0"] == 75.0
    assert "k0" not in scenario.instances["controller5"].parameters


def test_one_slave_leaves_the_scenario_as_written(flex1):
    names, connections = list(flex1.instances), [(c.source, c.destination) for c in flex1.connections]
    flex1 = apply_overrides(flex1, ["controller.k0=70"])
    assert list(flex1.instances) == names
    assert [(c.source, c.destination) for c in flex1.connections] == connections


def _write(tmp_path, flex1_path, extra: str, replace: tuple[str, str] | None = None):
    text = flex1_path.read_text()
    text = text.replace('fmu = "../fmus/', f'fmu = "{flex1_path.parent.parent.as_posix()}/fmus/')
    if replace:
        text = text.replace(*replace)
    path = tmp_path / "s.toml"
    path.write_text(text + "\n" + extra)
    return path


@pytest.mark.parametrize("extra, key, reason", [
    ("[fleet]\nslaves = 0\n", "fleet.slaves", "integer from 1 to 1000"),
    ("[fleet]\nslave = 3\n", "fleet.slave", "unknown key"),
    ("[fleet]\nslaves = 2\nreplicate = [\"robot\"]\n", "fleet.replicate", "no instance 'robot'"),
    ("[fleet]\nslaves = 2\n[fleet.parameters.controller3]\nk0 = 70\n", "fleet.parameters.controller3",
     "no such replica with 2 slaves"),
    ("[fleet]\n[fleet.parameters.controller1]\nk0 = 70\n", "fleet.parameters.controller1", "more than one slave"),
    ("[fleet]\nslaves = 2\n[fleet.parameters.controller1]\nk0 = \"high\"\n", "fleet.parameters.controller1.k0",
     "must be a number"),
])
def test_bad_fleet_tables_are_named(tmp_path, flex1_path, extra, key, reason):
    path = _write(tmp_path, flex1_path, extra)
    with pytest.raises(ScenarioError) as info:
        apply_overrides(load_scenario(path), [])
    assert info.value.key == key and reason in info.value.reason and str(path) in str(info.value)


def test_connection_from_a_replica_to_the_master_is_refused(tmp_path, flex1_path):
    path = _write(tmp_path, flex1_path, "[fleet]\nslaves = 2\n",
                  replace=('from = "controller.tau"\nto = "slave.tau"', 'from = "controller.tau"\nto = "master.tau_ext"'))
    with pytest.raises(ScenarioError, match="one input cannot have 2 drivers") as info:
        apply_overrides(load_scenario(path), [])
    assert "connections[2]" in str(info.value)


def test_cli_rejects_bad_slave_count_and_loses_nothing(tmp_path, flex1_path):
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(flex1_path), "--slaves", "0",
                           "--output", str(out)], capture_output=True, text=True)
    assert done.returncode == 2
    assert "--slaves" in done.stderr and "integer from 1 to 1000" in done.stderr
    assert not out.exists()


# ---------------------------------------------------------------- the N = 16 loop

@pytest.fixture(scope="module")
def fleet16(tmp_path_factory, flex1_path):
    """flex1 with 16 slaves, each with its own initial position and k0 (30 s, the §8 run)."""
    scenario = load_scenario(flex1_path)
    scenario.write_csv = scenario.write_plots = False
    scenario.fleet.slaves = N
    scenario.record = ["master.q", "slave.q", "controller.e"]
    overrides = [o for k in range(1, N + 1) for o in fleet_parameters(k)]
    result, memory, summary = run_scenario(scenario, tmp_path_factory.mktemp("fleet16"), overrides)
    assert result.completed, result.error
    return memory, summary


def test_every_one_of_16_slaves_coordinates_with_the_master(fleet16):
    """After the transient (last third, t >= 20 s) every slave's max |e| lies within -5 % / +10 % of the §7
    linear prediction 0.5 |D(j)/lambda(j)| for its own k0 (the predictions spread by 17 % over k0 = 50..65,
    so a replica driven by another replica's gain would fall outside). Margin: the prediction ignores the
    2 kHz sampling and the remainder of the transient (slowest root of lambda(s): Re = -0.26); a slave that
    does not coordinate has |e| ~ 0.1 or grows."""
    memory, _ = fleet16
    late = memory.time >= 20.0
    for k in range(1, N + 1):
        predicted = flex_ultimate_amplitude(PAPER.with_k0(49.0 + k))
        late_error = np.max(np.abs(memory[f"controller{k}.e[1]"][late]))
        assert 0.95 * predicted < late_error < 1.10 * predicted, (k, late_error, predicted)


def test_summary_has_metrics_per_slave(fleet16):
    memory, summary = fleet16
    slaves = summary["metrics"]["slaves"]
    assert [s["slave"] for s in slaves] == [f"slave{k}" for k in range(1, N + 1)]
    for k, slave in enumerate(slaves, start=1):
        joint = slave["joints"][0]
        assert joint["error"] == f"controller{k}.e[1]"
        e = memory[f"controller{k}.e[1]"]
        assert joint["max_abs_error"] == np.max(np.abs(e))
    worst = summary["metrics"]["joints"][0]
    assert worst["max_abs_error"] == max(s["joints"][0]["max_abs_error"] for s in slaves)
    assert worst["over_slaves"] == N


@pytest.mark.parametrize("k", [1, N])
def test_a_replica_is_the_single_slave_run_exactly(fleet16, flex1, tmp_path, k):
    """Replica k of the fleet and a plain one-slave run with the same parameters give identical numbers:
    the replicas are independent (no shared state, nothing crosses between copies)."""
    memory, _ = fleet16
    flex1.record = ["master.q", "slave.q", "controller.e"]
    single_overrides = [o.replace(f"slave{k}.", "slave.").replace(f"controller{k}.", "controller.")
                        for o in fleet_parameters(k)]
    result, single, _ = run_scenario(flex1, tmp_path, single_overrides)
    assert result.completed, result.error
    np.testing.assert_array_equal(single["controller.e[1]"], memory[f"controller{k}.e[1]"])
    np.testing.assert_array_equal(single["slave.q[1]"], memory[f"slave{k}.q[1]"])
    np.testing.assert_array_equal(single["master.q[1]"], memory["master.q[1]"])


def test_cli_run_with_slaves_writes_per_slave_summary(tmp_path, fleet_path):
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(fleet_path), "--slaves", "4",
                           "--stop-time", "2", "--no-plots", "--no-progress", "--set", "controller3.k0=70",
                           "--output", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert [f["instance"] for f in summary["fmus"]] == \
        ["master", "slave1", "slave2", "slave3", "slave4", "controller1", "controller2", "controller3", "controller4"]
    assert len(summary["metrics"]["slaves"]) == 4
    header = (out / "results.csv").read_text().splitlines()[0].split(",")
    assert {f"controller{k}.e[1]" for k in range(1, 5)} <= set(header)
