"""The public functions taking a Scenario never change it (issue 21 item 6): each called twice on the same object,
first with overrides and then without, leaves the object equal to a deep snapshot taken before, and the second
call gives what a freshly loaded scenario gives (it does not carry the first call's overrides)."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from orchestrator.scenario import load_scenario

OVERRIDES = ["controller.k0=70", "slave.M=0.45"]


@pytest.fixture(params=[1, 2], ids=["one-slave", "fleet-of-2"])
def scenario(request, flex1_scenario_path):
    """flex1 for 0.05 s, no files; with 2 slaves the fleet is expanded by the functions, never in this object."""
    s = load_scenario(flex1_scenario_path)
    s.write_csv, s.write_plots, s.stop_time = False, False, 0.05
    s.fleet.slaves = request.param
    return s


def fresh(scenario):
    """The same scenario loaded again from its file, with the same caller changes."""
    s = load_scenario(scenario.file)
    s.write_csv, s.write_plots, s.stop_time, s.fleet.slaves = False, False, 0.05, scenario.fleet.slaves
    return s


def controllers(system) -> list:
    return [i for name, i in system.instances.items() if name.startswith("controller")]


def test_apply_overrides_and_expand_fleet(scenario):
    from orchestrator.fleet import expand_fleet
    from orchestrator.scenario import apply_overrides
    snapshot = copy.deepcopy(scenario)
    first = apply_overrides(scenario, OVERRIDES)
    assert scenario == snapshot
    second = apply_overrides(scenario, [])
    assert scenario == snapshot
    expanded = expand_fleet(scenario)
    assert scenario == snapshot and list(scenario.instances) == ["master", "slave", "controller"]
    suffixes = [""] if scenario.fleet.slaves == 1 else ["1", "2"]
    assert list(expanded.instances) == ["master", *(f"slave{k}" for k in suffixes),
                                        *(f"controller{k}" for k in suffixes)]
    assert [first.instances[f"controller{k}"].parameters["k0"] for k in suffixes] == [70] * len(suffixes)
    file_k0 = scenario.raw["instances"]["controller"]["parameters"].get("k0")
    assert [second.instances[f"controller{k}"].parameters.get("k0") for k in suffixes] == [file_k0] * len(suffixes)
    assert second == apply_overrides(fresh(scenario), [])


def test_build_system_and_prepare(scenario):
    from orchestrator.execution import prepare
    from orchestrator.scenario import build_system
    snapshot = copy.deepcopy(scenario)
    step = scenario.step
    scenario.step = None                       # build_system fills in the FMUs' default step: on its own copy
    snapshot.step = None
    system, problems = build_system(scenario)
    assert problems == [] and scenario == snapshot
    scenario.step = snapshot.step = step
    first, _, _ = prepare(scenario, OVERRIDES)
    assert scenario == snapshot
    second, _, _ = prepare(scenario, [])
    assert scenario == snapshot
    assert {c.parameters.get("k0") for c in controllers(first)} == {70}
    again, _, _ = prepare(fresh(scenario), [])
    assert [c.parameters for c in controllers(second)] == [c.parameters for c in controllers(again)]
    assert all(c.parameters.get("k0") != 70 for c in controllers(second))


def test_run_scenario(scenario, tmp_path):
    from orchestrator.execution import run_scenario
    snapshot = copy.deepcopy(scenario)
    runs = []
    for i, overrides in enumerate([OVERRIDES, []]):
        result, memory, _ = run_scenario(scenario, tmp_path / f"run{i}", overrides, plots=False)
        assert result.completed, result.error
        assert scenario == snapshot, f"run {i} changed the scenario"
        runs.append(memory.as_dict())
    result, memory, _ = run_scenario(fresh(scenario), tmp_path / "fresh", [], plots=False)
    assert result.completed
    reference = memory.as_dict()
    assert runs[1].keys() == reference.keys()
    for name in reference:                      # the second run is the fresh one, bit for bit ...
        np.testing.assert_array_equal(np.asarray(runs[1][name]), np.asarray(reference[name]), err_msg=name)
    taus = [n for n in reference if ".tau" in n and n.startswith("controller")]
    assert taus and any(not np.array_equal(runs[0][n], reference[n]) for n in taus)   # ... the first is not


def test_simulate(scenario, tmp_path):
    from orchestrator.testing import simulate
    snapshot = copy.deepcopy(scenario)
    first = simulate(scenario, {"controller.k0": 70}, stop_time=0.02, output_dir=tmp_path / "a")
    assert scenario == snapshot
    second = simulate(scenario, None, output_dir=tmp_path / "b")
    assert scenario == snapshot
    assert first.summary["stop_time"] == 0.02 and second.summary["stop_time"] == 0.05


def test_tune_scenario(scenario):
    from orchestrator.tuning import tune_scenario
    snapshot = copy.deepcopy(scenario)
    first = tune_scenario(scenario, ["controller.k0=70"])
    assert scenario == snapshot
    second = tune_scenario(scenario, [])
    assert scenario == snapshot
    again = tune_scenario(fresh(scenario), [])
    assert [t.format() for t in second] == [t.format() for t in again] != [t.format() for t in first]


def test_export_ssp(scenario, tmp_path):
    from orchestrator.ssp import export_ssp
    snapshot = copy.deepcopy(scenario)
    export_ssp(scenario, tmp_path / "s.ssp")
    assert scenario == snapshot
