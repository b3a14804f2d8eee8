"""The FMI 3 build with scalar variables (fmus/dist/fmi3-scalar, `make fmus-scalar`) for importers without FMI 3
array support: the flex1, arm2, cft4 and generated panda loops through the orchestrator give the FMI 2 results. The numerics are the
same C code behind another adapter, so the tolerance is 0 (bit-identical) over 2 s of every recorded signal."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description

from ..fmu.fmus import NAMES, ROOT   # hand-written and the suite's generated robot (Panda, `make robots`)

SCALAR = ROOT / "fmus" / "dist" / "fmi3-scalar"


def _run(name: str, version: str, tmp_path):
    from orchestrator.execution import run_scenario
    from orchestrator.scenario import load_scenario
    scenario = load_scenario(ROOT / "scenarios" / f"{name}.toml")
    scenario.write_csv = scenario.write_plots = False
    scenario.record_interval, scenario.stop_time = None, 2.0
    for spec in scenario.instances.values():
        path = ROOT / "fmus" / "dist" / version / spec.fmu.name
        if not path.is_file():
            pytest.fail(f"{path.relative_to(ROOT)} is missing: run `make fmus fmus-scalar`")
        spec.fmu = path
    result, memory, summary = run_scenario(scenario, tmp_path / version, [])
    assert result.completed, result.error
    assert {f["fmi_version"][0] for f in summary["fmus"]} == {version[3]}, summary["fmus"]
    return memory


def test_scalar_archives_validate_and_declare_scalars_only():
    from fmpy.validation import validate_fmu
    for name in NAMES:
        assert validate_fmu(str(SCALAR / f"{name}.fmu")) == [], name
        md = read_model_description(str(SCALAR / f"{name}.fmu"))
        assert md.fmiVersion.startswith("3")
        assert all(not v.dimensions for v in md.modelVariables), name
        vector = [v.name for v in md.modelVariables if v.name.endswith("[1]")]
        assert vector, name


@pytest.mark.parametrize("name", ["flex1", "arm2", "cft4", "panda"])
def test_scalar_fmi3_loop_equals_fmi2(name, tmp_path):
    fmi2 = _run(name, "fmi2", tmp_path)
    scalar = _run(name, "fmi3-scalar", tmp_path)
    columns = [c for c in fmi2.as_dict() if c != "time"]
    assert len(columns) > 5 and len(fmi2.time) > 3000
    np.testing.assert_array_equal(scalar.time, fmi2.time)
    for column in columns:
        np.testing.assert_array_equal(scalar[column], fmi2[column], err_msg=column)


@pytest.mark.parametrize("name", [n for n in NAMES if not n.startswith("Flex1")])
def test_ecospy_reads_every_element_of_the_scalar_fmi3_build(name):
    """ecospy addresses FMI 3 arrays by their base name only, so the multi-joint FMUs' elements are out of its
    reach in the array build; the scalar build gives it q[1], q[2], ... and fmpy's FMI 2 outputs, bit for bit."""
    from ecospy import EcosSimulation, EcosSimulationStructure
    from tests.fmu.test_other_importers import H, STEPS, fmpy_reference, input_values, outputs
    structure = EcosSimulationStructure()
    structure.add_model("fmu", str(SCALAR / f"{name}.fmu"))
    sim = EcosSimulation(structure=structure, step_size=H)
    try:
        for _ in range(2):   # before init and again after (ecos applies them per step)
            for key, value in input_values(name).items():
                sim.set_real(f"fmu::{key}", value)
            if _ == 0:
                sim.init()
        sim.step(STEPS)
        got = {n: sim.get_real(f"fmu::{n}") for n in outputs(name)}
    finally:
        sim.terminate()
        sim.free()
    assert got == fmpy_reference(name, 2)
