"""The same FMUs in importers other than fmpy (ecospy: FMI 2 and 3; libcosimpy: FMI 2) give fmpy's outputs."""
import pathlib
import tempfile

import numpy as np
import pytest
from fmpy import read_model_description

from tests.fmu import fmus
from tests.fmu.loop import Fmu

H = 5e-4
STEPS = 2000   # 1 s


def input_values(name: str) -> dict[str, float]:
    """Constant inputs (fmus.open_loop_inputs) and the parameters set before initialization."""
    return {**fmus.open_loop_parameters(name), **fmus.open_loop_inputs(name)}


def outputs(name: str) -> list[str]:
    return [s for v in fmus.variables(name, "output") if v.get("type", "Float64") == "Float64"
            for s in fmus.scalar_names(name, v)]


def fmpy_reference(name: str, fmi: int, path: pathlib.Path | None = None) -> dict[str, float]:
    """Outputs after 1 s of constant inputs, stepped by fmpy (the archive in fmus/dist unless `path` is given)."""
    with tempfile.TemporaryDirectory() as tmp:
        f = Fmu(path or fmus.archive(name, fmi), "ref", pathlib.Path(tmp))
        for key, value in input_values(name).items():
            f.set(key, value)
        f.enter_init()
        f.slave.exitInitializationMode()
        for k in range(STEPS):
            f.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        result = {n: f.get(n) for n in outputs(name)}
        f.free()
    return result


def ecos_name(name: str, fmi: int, scalar: str) -> str:
    """ecos names FMI 3 arrays by their base name (one element here)."""
    return scalar.split("[")[0] if fmi == 3 else scalar


def single_element_arrays(name: str) -> bool:
    return fmus.joints(name) == 1


@pytest.mark.parametrize("name,fmi", fmus.ARCHIVES, ids=fmus.ARCHIVE_IDS)
def test_ecospy_gives_the_same_outputs_as_fmpy(name, fmi):
    if fmi == 3 and not single_element_arrays(name):
        pytest.skip("ecospy exposes FMI 3 arrays by base name only; checked on the 1-joint FMUs")
    from ecospy import EcosSimulation, EcosSimulationStructure
    structure = EcosSimulationStructure()
    structure.add_model("fmu", str(fmus.archive(name, fmi)))
    sim = EcosSimulation(structure=structure, step_size=H)
    try:
        for key, value in input_values(name).items():
            sim.set_real(f"fmu::{ecos_name(name, fmi, key)}", value)
        sim.init()
        for key, value in input_values(name).items():   # inputs again after init (ecos applies them per step)
            sim.set_real(f"fmu::{ecos_name(name, fmi, key)}", value)
        sim.step(STEPS)
        got = {n: sim.get_real(f"fmu::{ecos_name(name, fmi, n)}") for n in outputs(name)}
    finally:
        sim.terminate()
        sim.free()
    expected = fmpy_reference(name, fmi)
    assert got == expected


@pytest.mark.parametrize("name", fmus.NAMES)
def test_libcosimpy_gives_the_same_outputs_as_fmpy(name):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.ERROR)
    path = fmus.archive(name, 2)
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    execution = CosimExecution.from_step_size(step_size=int(round(H * 1e9)))
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name="fmu"))
    for key, value in input_values(name).items():
        execution.real_initial_value(index, vr[key], value)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    execution.step(STEPS)
    names = outputs(name)
    values = observer.last_real_values(index, [vr[n] for n in names])
    got = dict(zip(names, values))
    expected = fmpy_reference(name, 2)
    assert got.keys() == expected.keys()
    # libcosim's states agree with fmpy's to the last bit or one ulp (ecos's are identical); feedthrough estimates
    # such as qmdd_hat of (8) are differences of terms as large as the FMU's largest outputs, so the tolerance is
    # round-off relative to that scale
    scale = 1.0 + max(abs(x) for x in expected.values())
    # the torque of a stiff feedback-linearizing master (Cft4Flex: belts of 2e5 N/m, tracking gains (s + 10)^4)
    # sums terms about 1e3 times larger than itself, so one ulp of time or state shows at 1e-12 of those terms
    amplification = 1e3 if name.startswith("Cft4Flex") else 1.0
    for key in names:
        assert got[key] == pytest.approx(expected[key], rel=1e-12, abs=1e-12 * scale * amplification), key
