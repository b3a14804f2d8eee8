"""SSP export/import (ours and libcosim's reading of it) and FMI 2 + FMI 3 in one system."""
from __future__ import annotations

import zipfile
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from conftest import fmu_path
from orchestrator.execution import run_scenario
from orchestrator.ssp import SSD, SSV, export_ssp, load_ssp

SHORT = 2.0


def short(scenario, stop=SHORT):
    scenario.stop_time = stop
    scenario.record_interval = None
    return scenario


def test_exported_ssp_is_a_standard_archive(flex1, tmp_path):
    flex1.instances["controller"].parameters["k0"] = 70.0
    archive = export_ssp(flex1, tmp_path / "flex1.ssp")
    with zipfile.ZipFile(archive) as z:
        names = set(z.namelist())
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    assert {"SystemStructure.ssd", "resources/Flex1MasterRobot.fmu", "resources/Flex1SlavePlant.fmu",
            "resources/Flex1SlaveController.fmu"} <= names
    assert root.tag == f"{{{SSD}}}SystemStructureDescription" and root.get("version") == "1.0"
    components = {c.get("name"): c for c in root.iter(f"{{{SSD}}}Component")}
    assert set(components) == {"master", "slave", "controller"}
    assert components["slave"].get("source") == "resources/Flex1SlavePlant.fmu"
    connections = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
                   for c in root.iter(f"{{{SSD}}}Connection")}
    assert connections == {("master", "q[1]", "controller", "q_m[1]"), ("slave", "q[1]", "controller", "q_s[1]"),
                           ("controller", "tau[1]", "slave", "tau[1]")}
    k0 = [p for p in components["controller"].iter(f"{{{SSV}}}Parameter") if p.get("name") == "k0"]
    assert k0 and k0[0].find(f"{{{SSV}}}Real").get("value") == "70.0"


def test_running_the_ssp_gives_the_same_results_as_the_toml(flex1, tmp_path):
    flex1.instances["controller"].parameters["k0"] = 70.0     # a binding that matters
    short(flex1)
    _, from_toml, _ = run_scenario(flex1, tmp_path / "toml")
    archive = export_ssp(flex1, tmp_path / "flex1.ssp")
    scenario = load_ssp(archive)
    scenario.write_plots = False
    _, from_ssp, summary = run_scenario(scenario, tmp_path / "ssp")
    assert from_ssp.names == from_toml.names
    for name in from_toml.names:
        np.testing.assert_array_equal(from_ssp[name], from_toml[name], err_msg=name)
    assert summary["scenario"]["name"] == "flex1" and summary["step"] == 5e-4


def test_libcosim_loads_and_steps_our_export(flex1, tmp_path):
    """libcosim's fixed-step algorithm steps all slaves, then transfers (our Jacobi): compare with it.
    (Gauss-Seidel differs from Jacobi by ~1e-4 in slave.q at t = 2 s, so 1e-9 tells the orders apart.)"""
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    log_output_level(CosimLogLevel.ERROR)
    archive = export_ssp(flex1, tmp_path / "flex1.ssp")
    execution = CosimExecution.from_ssp_file(str(archive))
    assert execution.num_slaves() == 3
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    steps = int(round(SHORT / 5e-4))
    assert execution.step(steps)
    assert execution.status().current_time == pytest.approx(SHORT * 1e9)
    values = {}
    for instance, variable in (("slave", "q[1]"), ("master", "q[1]"), ("controller", "e[1]")):
        index = execution.slave_index_from_instance_name(instance)
        reference = next(v.reference for v in execution.slave_variables(index) if v.name.decode() == variable)
        values[f"{instance}.{variable}"] = observer.last_real_values(index, [reference])[0]
    flex1.algorithm = "jacobi"
    _, ours, _ = run_scenario(short(flex1), tmp_path / "jacobi")
    # measured agreement ~1e-12: libcosim's transfer order is exactly our Jacobi
    for name, value in values.items():
        assert value == pytest.approx(ours[name][-1], abs=1e-9), name


@pytest.mark.parametrize("versions", [(3, 2, 3), (3, 3, 3)])
def test_fmi2_and_fmi3_mixed_in_one_system(flex1, tmp_path, versions):
    """The same C code built as FMI 2 and FMI 3: any mix must give the all-FMI-2 trajectory."""
    _, fmi2_only, _ = run_scenario(short(flex1), tmp_path / "fmi2")
    from orchestrator.scenario import load_scenario
    mixed = short(load_scenario(flex1.file))
    mixed.write_csv = mixed.write_plots = False
    for (instance, name), version in zip((("master", "Flex1MasterRobot"), ("slave", "Flex1SlavePlant"),
                                          ("controller", "Flex1SlaveController")), versions):
        mixed.instances[instance].fmu = fmu_path(version, name)
    _, result, summary = run_scenario(mixed, tmp_path / "mixed")
    assert [f["fmi_version"][0] for f in summary["fmus"]] == [str(v) for v in versions]
    for name in fmi2_only.names:
        np.testing.assert_allclose(result[name], fmi2_only[name], rtol=0, atol=1e-12, err_msg=name)
